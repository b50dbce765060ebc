"""Where a ``SILFleet`` step's CPU time goes, per SIL vehicle-step: the grid study of
``bench_plugin_fleet.py`` with the fleet's parts wrapped in CPU-time counters.

    python benchmarks/profile_plugin_fleet.py [--grid 10] [--period 0.2] [--fraction 0.2]
        [--step 0.5] [--until 230] [--from 200] [--path vectorised]

Prints us per SIL vehicle-step (from --from s to --until s) and the share of ``SILFleet.step``
for: ``SILController.sense`` (inside it ``Sensor.read``, with its lanes, limits-ahead,
merge-foe and next-signal parts); the perception (``perceive_fleet`` for all vehicles with
--path vectorised, ``perceive`` per vehicle with --path per-vehicle); ``decide_step`` (inside
it ``SILPolicy.decide``; the lane action); the PI sub-steps (``substeps.integrate`` /
``SILController._substeps``); and ``finish_step`` (the caps and ``setSpeed``). The counters
(``time.process_time`` around each call, about a microsecond each) add their own cost: the
shares, not the absolute figures, are what it is for.

``--compare-substeps`` measures the sub-steps alone, both ways on the same inputs in the same
steps (robust to the machine's load, which moves whole runs by 10-30 %): each step the fleet's
pending steps are integrated by each controller's ``_substeps`` and by ``integrate``,
alternately first, from the same PI states; the speeds and states must agree exactly.
``--compare-perception`` does the same for the perception: ``perceive`` per vehicle against
``perceive_fleet``, on the same sensed steps, alternately first; every field must agree.
"""
from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Any, Callable

import sil_sumo.plugin.controller as controller_module
import sil_sumo.plugin.fleet as fleet_module
from sil_sumo.core.perception import identical, perceive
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
    for owner, name, label in ((SILController, "sense", "sense"), (Sensor, "read", "sense.read"),
                               (Sensor, "lanes", "sense.read.lanes"),
                               (Sensor, "speed_ahead_mps", "sense.read.speed_ahead"),
                               (Sensor, "merge_foes", "sense.read.merge_foes"),
                               (Sensor, "next_signal", "sense.read.next_signal"),
                               (SILController, "decide_step", "decide_step"),
                               (SILPolicy, "decide", "decide_step.decide"),
                               (SILController, "_substeps", "substeps"), (SILController, "finish_step", "finish_step")):
        setattr(owner, name, _timed(getattr(owner, name), label))
    controller_module.perceive = _timed(controller_module.perceive, "perceive")  # type: ignore[assignment]
    fleet_module.perceive_fleet = _timed(fleet_module.perceive_fleet, "perceive")  # type: ignore[assignment]
    fleet_module.integrate = _timed(fleet_module.integrate, "substeps")  # type: ignore[assignment]


class SubstepsComparison:
    """``--compare-substeps``: CPU seconds of the per-vehicle and the vectorised sub-steps on the
    same pending steps (``SILFleet.step``'s ``integrate`` replaced by ``__call__``)."""

    def __init__(self, integrate: Callable[..., Any]) -> None:
        self.integrate = integrate
        self.spent = {"per-vehicle": 0.0, "vectorised": 0.0}
        self.calls = 0

    def __call__(self, items: list) -> list[float]:
        clock = time.process_time
        start = [copy.copy(ctl.lon) for ctl, _ in items]

        def per_vehicle() -> list[float]:
            return [ctl._substeps(sub) for ctl, sub in items]

        results = {}
        order = (("per-vehicle", per_vehicle), ("vectorised", lambda: self.integrate(items)))
        for name, fn in order if self.calls % 2 == 0 else order[::-1]:
            for (ctl, _), lon in zip(items, start, strict=True):
                ctl.lon = copy.copy(lon)
            t0 = clock()
            speeds = fn()
            if ON[0]:
                self.spent[name] += clock() - t0
            results[name] = (speeds, [(c.lon.v_ref, c.lon.integral, c.lon.prev_error, c.lon.accel) for c, _ in items])
        self.calls += 1
        if results["per-vehicle"] != results["vectorised"]:
            raise SystemExit("the vectorised sub-steps differ from the per-vehicle ones")
        return results["vectorised"][0]


class PerceptionComparison:
    """``--compare-perception``: CPU seconds of ``perceive`` per vehicle and of ``perceive_fleet``
    on the same sensed steps (``SILFleet.step``'s ``perceive_fleet`` replaced by ``__call__``)."""

    def __init__(self, fleet: Callable[..., Any]) -> None:
        self.fleet = fleet
        self.spent = {"per-vehicle": 0.0, "vectorised": 0.0}
        self.calls = 0

    def __call__(self, egos: list, nbs: list, params: list) -> list:
        clock = time.process_time
        results = {}
        order = (("per-vehicle", lambda: [perceive(e, n, p) for e, n, p in zip(egos, nbs, params, strict=True)]),
                 ("vectorised", lambda: self.fleet(egos, nbs, params)))
        for name, fn in order if self.calls % 2 == 0 else order[::-1]:
            t0 = clock()
            results[name] = fn()
            if ON[0]:
                self.spent[name] += clock() - t0
        self.calls += 1
        if not all(identical(a, b) for a, b in zip(results["per-vehicle"], results["vectorised"], strict=True)):
            raise SystemExit("perceive_fleet differs from perceive")
        return results["vectorised"]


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
    ap.add_argument("--compare-substeps", action="store_true")
    ap.add_argument("--compare-perception", action="store_true")
    ap.add_argument("--work", type=Path, default=Path("/tmp/profile_plugin_fleet"))
    a = ap.parse_args()
    st = grid_study(a.work, seed=a.seed, step_length_s=a.step, trips_period_s=a.period, end_s=a.until,
                    grid_number=a.grid)
    comparison: SubstepsComparison | PerceptionComparison | None = None
    if a.compare_substeps:
        comparison = SubstepsComparison(fleet_module.integrate)
        fleet_module.integrate = comparison  # type: ignore[assignment]
        a.path = "vectorised"
    elif a.compare_perception:
        comparison = PerceptionComparison(fleet_module.perceive_fleet)
        fleet_module.perceive_fleet = comparison  # type: ignore[assignment]
        a.path = "vectorised"
    else:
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
    if comparison is not None:
        pv, vec = comparison.spent["per-vehicle"], comparison.spent["vectorised"]
        what = "sub-steps" if a.compare_substeps else "perception"
        print(f"{what} of {driven} SIL vehicle-steps, identical results: per-vehicle {1e6 * pv / n:.1f} us, "
              f"vectorised {1e6 * vec / n:.1f} us per vehicle-step (ratio {vec / max(pv, 1e-12):.2f})")
        return 0
    print(f"path {a.path}; SIL vehicle-steps {driven}; SILFleet.step {1e6 * total / n:.1f} us per vehicle-step")
    for label, spent in sorted(SPENT.items()):
        print(f"{label:24s} {1e6 * spent / n:8.1f} us  {100.0 * spent / max(total, 1e-12):5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
