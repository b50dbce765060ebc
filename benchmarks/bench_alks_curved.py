"""Benchmark: CPU per step of ALKS cases on a curved road, moveToXY free (keepRoute 2) against
matched on the route (keepRoute 3, what a curved carriageway uses), side by side in one process.

Each case runs alternately in both modes (``--repeats`` times each) with the same policy; prints
ms (CPU) per step of each mode, their ratio, and whether the rows are the same in every field
but the wall time (they must be: the mode changes only how SUMO finds the lane, docs/alks.md).

    python benchmarks/bench_alks_curved.py [--scenario 4.1_1 4.1_3] [--policy keep sil] [--duration-s 120]
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", nargs="+", default=["4.1_1", "4.1_3"], help="ALKS scenario keys (concrete file)")
    ap.add_argument("--policy", nargs="+", default=["keep", "sil"])
    ap.add_argument("--duration-s", type=float, default=120.0, help="simulated time of each case, s")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each mode per case")
    args = ap.parse_args()

    from sil_sumo.sim.road import Carriageway
    from sil_sumo.sim.session import KEEP_ROUTE_FREE
    from sil_sumo.suite.alks import case_at, load
    from sil_sumo.suite.runtime import run_case

    on_route = Carriageway.keep_route
    free = property(lambda self: KEEP_ROUTE_FREE)
    print("| case | policy | steps | free (2): ms/step | on route (3): ms/step | ratio | rows equal |")
    print("|---|---|---|---|---|---|---|")
    for key in args.scenario:
        case = replace(case_at(load(key), 0, 0), duration_s=args.duration_s)
        assert Carriageway.keep_route is on_route
        for pol in args.policy:
            run_case(case, pol)   # warm: the network read, the policy built, the imports
            cpu: dict[str, list[float]] = {"free": [], "route": []}
            rows: dict[str, dict] = {}
            for _ in range(args.repeats):
                for mode, prop in (("free", free), ("route", on_route)):
                    Carriageway.keep_route = prop   # type: ignore[method-assign]
                    try:
                        c0 = time.process_time()
                        res = run_case(case, pol)
                        cpu[mode].append((time.process_time() - c0) / res.steps * 1e3)
                    finally:
                        Carriageway.keep_route = on_route   # type: ignore[method-assign]
                    rows[mode] = {k: v for k, v in res.row().items() if k != "wall_s"}
            f, r = min(cpu["free"]), min(cpu["route"])
            print(f"| {key} (concrete, {args.duration_s:.0f} s) | {pol} | {res.steps} | {f:.3f} | {r:.3f} | "
                  f"{f / r:.2f} | {rows['free'] == rows['route']} |", flush=True)


if __name__ == "__main__":
    main()
