"""``SILFleet(vectorised=True)`` (the perception and the PI sub-steps of all vehicles in one
pass over arrays: ``perceive_fleet``, ``sil_sumo.plugin.substeps``) drives exactly as each
controller's own ``step``: in real SUMO
studies at 0.5 s (13 sub-steps a step; and 1 s, 25), every ``ControlStep`` record, the commanded
speed and a_x unrounded, and each controller's PI state, step by step."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.studies import grid_study, interchange_study
from sil_sumo.plugin.substeps import _sq
from sil_sumo.sim.session import import_libsumo

pytestmark = pytest.mark.e2e


def _records(cfg: Path, until_s: float, extra: list[str], vectorised: bool) -> list[tuple[Any, ...]]:
    """(record, commanded speed, a_x, the controller's PI state) of every fleet step."""
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(cfg), "--no-step-log", "true", *extra])
    out: list[tuple[Any, ...]] = []
    try:
        fleet = SILFleet(conn, FleetSelection(fraction=0.3, seed=1), vectorised=vectorised)
        while conn.simulation.getTime() < until_s:
            conn.simulationStep()
            for st in fleet.step():
                ctl = fleet.controllers.get(st.vehicle_id)
                pi = (ctl.lon.v_ref, ctl.lon.integral, ctl.lon.prev_error, ctl.lon.accel) if ctl else ()
                accel = st.decision.accel_mps2 if st.decision is not None else math.nan
                out.append((st.as_dict(), st.speed_command_mps, accel, pi))
    finally:
        conn.close()
    return out


def _same(a: list[tuple[Any, ...]], b: list[tuple[Any, ...]]) -> bool:
    """Equal record by record; NaN equals NaN (a terminal step has no command)."""
    def norm(x: Any) -> Any:
        return "nan" if isinstance(x, float) and math.isnan(x) else x
    return len(a) == len(b) and all(tuple(map(norm, ra[1:3])) == tuple(map(norm, rb[1:3]))
                                    and ra[0] == rb[0] and ra[3] == rb[3] for ra, rb in zip(a, b, strict=True))


@pytest.mark.parametrize("study,step_s,extra", [("interchange", 0.5, []), ("grid", 0.5, []),
                                                 ("grid", 0.5, ["--lateral-resolution", "0.3"]),
                                                 ("grid", 1.0, ["--lateral-resolution", "0.3"])])
def test_the_vectorised_fleet_drives_as_the_per_vehicle_path_step_by_step(tmp_path: Path, study: str, step_s: float,
                                                                         extra: list[str]) -> None:
    if study == "interchange":
        cfg, until = interchange_study(tmp_path, step_length_s=step_s, end_s=120.0).sumocfg, 120.0
    else:
        cfg, until = grid_study(tmp_path, seed=1, step_length_s=step_s, trips_period_s=1.0, end_s=200.0,
                                grid_number=5).sumocfg, 200.0
    ref = _records(cfg, until, extra, vectorised=False)
    # A real test: many vehicle-steps, with sub-steps that brake, accelerate and stop at signals.
    driving = [r for r in ref if r[0]["status"] == "driving"]
    assert len(driving) > 2000 * 0.5 / step_s
    assert {r[0]["phase"] for r in driving} >= {"catch-up", "follow-up", "match"}
    assert min(r[2] for r in driving) < -0.5 and max(r[2] for r in driving) > 0.5
    if study == "grid":
        assert min(r[1] for r in driving) == 0.0
        assert any("signal" in r[0]["explanation"] for r in driving)
    assert _same(_records(cfg, until, extra, vectorised=True), ref)


def test_float_power_is_pythons_square() -> None:
    # Python's x ** 2 is C pow, which differs from x * x (numpy's **) in the last bit for some
    # values: the arrays use np.float_power, equal to Python's for every value here.
    x = np.random.default_rng(0).uniform(-60.0, 60.0, 200_000)
    python = np.array([v ** 2 for v in x.tolist()])
    assert np.array_equal(_sq(x), python)
    assert not np.array_equal(x * x, python)    # the trap the module avoids
