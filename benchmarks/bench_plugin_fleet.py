"""Cost of many SIL vehicles: ``SILFleet`` driving a seeded share of a busy study,
against the same study with SUMO's models only, measured side by side in one process.

    python benchmarks/bench_plugin_fleet.py [--fraction 0.15] [--grid 10] [--period 0.15]
        [--step 0.5] [--until 600] [--warmup 200] [--sublane] [--reads subscriptions,getters,context]
        [--path per-vehicle,vectorised]

The study: a netgenerate grid (--grid x --grid junctions, 250 m blocks, 2 lanes each way,
traffic lights) with randomTrips demand every --period seconds. After --warmup s (both runs
the same), CPU time (``time.process_time``: SUMO runs in-process through libsumo) is taken
over the rest of the run; reported: SUMO's own ms per step, the SIL run's, the SIL
vehicle-steps, the mean number of SIL vehicles, the extra ms per SIL vehicle per step and the
part of it spent in ``SILFleet.step`` itself (``fleet_step_ms_per_sil_vehicle_step``), for
each way of reading SUMO (--reads): ``subscriptions`` (the fleet's default: variable
subscriptions of each vehicle's own values), ``getters`` (libsumo getters only), ``context``
(variable plus context subscriptions of the neighbours), and each way of running the fleet
(--path): ``vectorised`` (the default: the PI sub-steps of all SIL vehicles in one pass over
arrays, ``sil_sumo.plugin.substeps``) and ``per-vehicle`` (each controller's own ``step``, the
reference); one SIL run per (reads, path) after the SUMO run, all in one process.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.studies import grid_study
from sil_sumo.sim.session import import_libsumo

#: --reads -> SILFleet's (subscriptions, context).
READS = {"subscriptions": (True, False), "getters": (False, False), "context": (True, True)}
#: --path -> SILFleet's vectorised.
PATHS = {"vectorised": True, "per-vehicle": False}


def run(cfg: Path, sel: FleetSelection | None, warmup_s: float, until_s: float,
        extra: list[str], reads: str = "subscriptions", path: str = "vectorised") -> dict[str, float]:
    """One run; CPU seconds after the warm-up, steps, SIL vehicle-steps."""
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(cfg), "--no-step-log", "true", *extra])
    try:
        subscriptions, context = READS[reads]
        fleet = SILFleet(conn, sel, subscriptions=subscriptions, context=context,
                         vectorised=PATHS[path]) if sel is not None else None
        sim = conn.simulation
        steps = driven = 0
        vehicles = 0
        t0 = None
        fleet_cpu = 0.0
        clock = time.process_time
        while sim.getTime() < until_s:
            if t0 is None and sim.getTime() >= warmup_s:
                t0 = clock()
            conn.simulationStep()
            t_fleet = clock()
            n = len(fleet.step()) if fleet is not None else 0
            if t0 is not None:
                fleet_cpu += clock() - t_fleet
                steps += 1
                driven += n
                vehicles += sim.getMinExpectedNumber()
        cpu = clock() - (t0 or clock())
    finally:
        conn.close()
    return {"cpu_s": cpu, "fleet_cpu_s": fleet_cpu, "steps": steps, "sil_vehicle_steps": driven,
            "mean_vehicles": vehicles / max(steps, 1)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fraction", type=float, default=0.15)
    ap.add_argument("--grid", type=int, default=10)
    ap.add_argument("--period", type=float, default=0.15)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--until", type=float, default=600.0)
    ap.add_argument("--warmup", type=float, default=200.0)
    ap.add_argument("--sublane", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--reads", default="subscriptions", help="comma-separated: " + ",".join(READS))
    ap.add_argument("--path", default="vectorised", help="comma-separated: " + ",".join(PATHS))
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_plugin_fleet"))
    a = ap.parse_args()
    st = grid_study(a.work, seed=a.seed, step_length_s=a.step, trips_period_s=a.period,
                    end_s=a.until, grid_number=a.grid)
    extra = ["--lateral-resolution", "0.3"] if a.sublane else []
    for reads in a.reads.split(","):
        if reads not in READS:
            ap.error(f"--reads: {reads!r} is not one of {', '.join(READS)}")
    for path in a.path.split(","):
        if path not in PATHS:
            ap.error(f"--path: {path!r} is not one of {', '.join(PATHS)}")
    base = run(st.sumocfg, None, a.warmup, a.until, extra)
    per_step_sumo = 1000.0 * base["cpu_s"] / max(base["steps"], 1)
    for reads, path in ((r, p) for r in a.reads.split(",") for p in a.path.split(",")):
        sil = run(st.sumocfg, FleetSelection(fraction=a.fraction, seed=a.seed), a.warmup, a.until, extra, reads, path)
        per_step_sil = 1000.0 * sil["cpu_s"] / max(sil["steps"], 1)
        mean_sil = sil["sil_vehicle_steps"] / max(sil["steps"], 1)
        out = {"reads": reads, "path": path, "fraction": a.fraction, "grid": a.grid, "step_s": a.step,
               "sublane": a.sublane,
               "mean_vehicles": round(sil["mean_vehicles"], 1), "mean_sil_vehicles": round(mean_sil, 1),
               "sumo_ms_per_step": round(per_step_sumo, 3), "sil_run_ms_per_step": round(per_step_sil, 3),
               "ratio": round(per_step_sil / per_step_sumo, 2) if per_step_sumo else None,
               "extra_ms_per_sil_vehicle_step": round((per_step_sil - per_step_sumo) / max(mean_sil, 1e-9), 4),
               "fleet_step_ms_per_sil_vehicle_step":
                   round(1000.0 * sil["fleet_cpu_s"] / max(sil["sil_vehicle_steps"], 1), 4)}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
