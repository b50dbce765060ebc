"""Where a ``SILFleet`` step's CPU time goes, per SIL vehicle-step: the grid study of
``bench_plugin_fleet.py`` with the fleet's parts wrapped in CPU-time counters.

    python benchmarks/profile_plugin_fleet.py [--grid 10] [--period 0.2] [--fraction 0.2]
        [--step 0.5] [--until 230] [--from 200] [--path vectorised]

Prints us per SIL vehicle-step (from --from s to --until s) and the share of ``SILFleet.step``
for: ``SILController.begin_step`` (sensing, perception, decision, lane action), inside it
``Sensor.read`` (with its lanes, limits-ahead, merge-foe and next-signal parts), ``perceive``
and ``SILPolicy.decide``; the PI sub-steps (``substeps.integrate`` for all vehicles with
--path vectorised, ``SILController._substeps`` per vehicle with --path per-vehicle); and
``SILController.finish_step`` (the caps and ``setSpeed``). The counters
(``time.process_time`` around each call, about a microsecond each) add their own cost: the
shares, not the absolute figures, are what it is for.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, Callable

import sil_sumo.plugin.controller as controller_module
import sil_sumo.plugin.fleet as fleet_module
from sil_sumo.plugin.controller import SILController
from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.sensing import Sensor
from sil_sumo.plugin.studies import grid_study
from sil_sumo.policies.sil import SILPolicy
from sil_sumo.sim.session import import_libsumo

#: CPU seconds per part (label -> seconds), counted while ``ON[0]``.
SPENT: dict[str, float] = {}
ON = [False]


def _timed(fn: Callable[..., Any], label: str) -> Callable[..., Any]:
    """``fn`` with its CPU time added to ``SPENT[label]``."""
    clock = time.process_time

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if not ON[0]:
            return fn(*args, **kwargs)
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            SPENT[label] = SPENT.get(label, 0.0) + clock() - t0
    return wrapper


def instrument() -> None:
    """Wrap the parts listed in the module docstring (for this process only)."""
    for owner, name, label in ((SILController, "begin_step", "begin_step"), (Sensor, "read", "begin.read"),
                               (Sensor, "lanes", "begin.read.lanes"),
                               (Sensor, "speed_ahead_mps", "begin.read.speed_ahead"),
                               (Sensor, "merge_foes", "begin.read.merge_foes"),
                               (Sensor, "next_signal", "begin.read.next_signal"),
                               (SILPolicy, "decide", "begin.decide"), (SILController, "_substeps", "substeps"),
                               (SILController, "finish_step", "finish_step")):
        setattr(owner, name, _timed(getattr(owner, name), label))
    controller_module.perceive = _timed(controller_module.perceive, "begin.perceive")  # type: ignore[assignment]
    fleet_module.integrate = _timed(fleet_module.integrate, "substeps")  # type: ignore[assignment]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", type=int, default=10)
    ap.add_argument("--period", type=float, default=0.2)
    ap.add_argument("--fraction", type=float, default=0.2)
    ap.add_argument("--step", type=float, default=0.5)
    ap.add_argument("--until", type=float, default=230.0)
    ap.add_argument("--from", dest="start", type=float, default=200.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--path", choices=("vectorised", "per-vehicle"), default="vectorised")
    ap.add_argument("--work", type=Path, default=Path("/tmp/profile_plugin_fleet"))
    a = ap.parse_args()
    st = grid_study(a.work, seed=a.seed, step_length_s=a.step, trips_period_s=a.period, end_s=a.until,
                    grid_number=a.grid)
    instrument()
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(st.sumocfg), "--no-step-log", "true"])
    driven, total = 0, 0.0
    try:
        fleet = SILFleet(conn, FleetSelection(fraction=a.fraction, seed=a.seed), vectorised=a.path == "vectorised")
        while conn.simulation.getTime() < a.until:
            conn.simulationStep()
            ON[0] = conn.simulation.getTime() >= a.start
            t0 = time.process_time()
            n = len(fleet.step())
            if ON[0]:
                driven += n
                total += time.process_time() - t0
    finally:
        conn.close()
    n = max(driven, 1)
    print(f"path {a.path}; SIL vehicle-steps {driven}; SILFleet.step {1e6 * total / n:.1f} us per vehicle-step")
    for label, spent in sorted(SPENT.items()):
        print(f"{label:24s} {1e6 * spent / n:8.1f} us  {100.0 * spent / max(total, 1e-12):5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
