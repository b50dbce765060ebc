"""Replay engine through real libsumo: frame alignment, removal, release, foreign and removed vehicles."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from highd_small import write_small

from converters import highd
from converters.scenario_files import read_step_length, read_tracks
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.sim.replay import ReplayEngine, ReplaySchedule, check_replay
from sil_sumo.sim.session import DEFAULT_LANE_CHANGE_MODE, DEFAULT_SPEED_MODE, Session

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> ScenarioFiles:
    root = tmp_path_factory.mktemp("replay")
    write_small(root / "data", n=6, frames=100)
    return highd.convert(root / "data", 25, root / "highd_25")


def _session(files: ScenarioFiles) -> tuple[Session, ReplaySchedule]:
    step = read_step_length(files.sumocfg)
    sched = ReplaySchedule.from_tracks(read_tracks(files.tracks), step, files.routes)
    return Session(files.sumocfg, step, seed=0), sched


def test_schedule_arrays(scenario: ScenarioFiles) -> None:
    tracks = read_tracks(scenario.tracks)
    s = ReplaySchedule.from_tracks(tracks, 0.04)
    assert s.n_frames == tracks["frame"].max() + 2
    assert len(s.row_id) == len(tracks)
    for f in (1, 10, 50):
        assert sorted(s.ids_at(f)) == sorted(tracks.loc[tracks["frame"] == f, "vehicle_id"])
    vi = s.vehicle_ids.index("h25_3")
    sub = tracks[tracks["vehicle_id"] == "h25_3"]
    assert s.first_frame[vi] == sub["frame"].min() and s.last_frame[vi] == sub["frame"].max()


def test_alignment_and_track_end(scenario: ScenarioFiles) -> None:
    """After step k -> k+1 each vehicle of frame k+1 is at its recorded front position; ended
    tracks are gone; SUMO's own modes are off while replayed."""
    tracks = read_tracks(scenario.tracks).set_index(["vehicle_id", "frame"]).sort_index()
    session, sched = _session(scenario)
    try:
        conn = session.conn
        traffic = ReplayEngine(conn, sched)
        for step in range(sched.last_step + 1):
            traffic.advance(step)
            conn.simulationStep()
            frame = step + 1
            assert math.isclose(conn.simulation.getTime(), frame * sched.step_length_s, abs_tol=1e-9)
            ids = set(conn.vehicle.getIDList())
            assert ids == set(sched.ids_at(frame))
            for vid in ids:
                r = tracks.loc[(vid, frame)]
                x, y = conn.vehicle.getPosition(vid)
                assert abs(x - r["front_x_m"]) < 1e-3 and abs(y - r["front_y_m"]) < 1e-3
                assert conn.vehicle.getLaneIndex(vid) == r["lane_index"]
                assert abs(conn.vehicle.getSpeed(vid) - r["speed_mps"]) < 1e-3  # departSpeed has 3 decimals
                assert conn.vehicle.getSpeedMode(vid) == 0
        assert conn.vehicle.getIDList() == ()
    finally:
        session.close()


def test_release_foreign_and_removed(scenario: ScenarioFiles) -> None:
    session, sched = _session(scenario)
    try:
        conn = session.conn
        traffic = ReplayEngine(conn, sched)
        for step in range(30):
            traffic.advance(step)
            conn.simulationStep()
        # a foreign vehicle (the AV) and a vehicle removed by the caller
        conn.vehicle.add("av", "route_l2r", typeID="car_4.50x1.90", depart="now", departLane="0",
                         departPos="5", departSpeed="20")
        assert "h25_2" in conn.vehicle.getIDList()
        conn.vehicle.remove("h25_2")
        released = "h25_1"
        traffic.release(released)
        assert released in traffic.released and released not in traffic.active_ids()
        assert conn.vehicle.getSpeedMode(released) == DEFAULT_SPEED_MODE
        assert conn.vehicle.getLaneChangeMode(released) == DEFAULT_LANE_CHANGE_MODE
        for step in range(30, sched.last_step + 1):
            traffic.advance(step)
            conn.simulationStep()
            assert "av" in conn.vehicle.getIDList()
            assert "h25_2" not in conn.vehicle.getIDList()
        assert "h25_2" in traffic.gone
        # the released vehicle outlives its track, driven by SUMO with about its recorded speed
        assert released in conn.vehicle.getIDList()
        assert conn.vehicle.getSpeed(released) > 20.0
        assert set(traffic.active_ids()) == set()
    finally:
        session.close()


def test_check_replay_small(scenario: ScenarioFiles) -> None:
    fig = check_replay(scenario.root)
    assert fig["passed"], fig
    assert fig["max_position_error_m"] <= 0.05
    assert fig["lane_agreement"] == 1.0 and fig["presence_agreement"] == 1.0
    assert fig["vehicle_frames_checked"] == len(read_tracks(scenario.tracks))


def test_check_replay_detects_wrong_positions(scenario: ScenarioFiles, tmp_path: Path) -> None:
    """The check can fail: shift the recorded centres by 0.2 m and it must report the error."""
    import shutil

    bad = tmp_path / scenario.name
    shutil.copytree(scenario.root, bad)
    t = read_tracks(ScenarioFiles(bad).tracks)
    t["y_m"] = t["y_m"] + 0.2
    from converters.scenario_files import write_tracks

    write_tracks(t, ScenarioFiles(bad).tracks)
    fig = check_replay(bad)
    assert not fig["passed"]
    assert 0.19 < fig["max_position_error_m"] < 0.21
    assert json.loads(ScenarioFiles(bad).meta.read_text())["dataset"] == "highd"
    assert np.isclose(fig["p95_position_error_m"], 0.2, atol=0.01)


def test_start_mid_recording_with_begin(scenario: ScenarioFiles) -> None:
    """SUMO started with --begin t0 skips vehicles that departed earlier; ``_enter`` adds them
    from their route-file entry and the next advance places every vehicle of frame k0 + 1."""
    tracks = read_tracks(scenario.tracks).set_index(["vehicle_id", "frame"]).sort_index()
    step = read_step_length(scenario.sumocfg)
    sched = ReplaySchedule.from_tracks(read_tracks(scenario.tracks), step, scenario.routes)
    k0 = 40
    session = Session(scenario.sumocfg, step, seed=0, extra=("--begin", f"{k0 * step:.2f}"))
    try:
        conn = session.conn
        traffic = ReplayEngine(conn, sched)
        for vid in sched.ids_at(k0 + 1):
            if sched.first_frame[sched.vehicle_ids.index(vid)] <= k0:
                traffic._enter(vid)
        for k in range(k0, k0 + 20):
            traffic.advance(k)
            conn.simulationStep()
            assert math.isclose(conn.simulation.getTime(), (k + 1) * step, abs_tol=1e-9)
            assert set(conn.vehicle.getIDList()) == set(sched.ids_at(k + 1))
            for vid in conn.vehicle.getIDList():
                r = tracks.loc[(vid, k + 1)]
                x, y = conn.vehicle.getPosition(vid)
                assert abs(x - r["front_x_m"]) < 1e-3 and abs(y - r["front_y_m"]) < 1e-3
    finally:
        session.close()


def test_route_file_alone_inserts_at_first_frame(scenario: ScenarioFiles) -> None:
    """Without the engine (reactive mode), SUMO inserts each vehicle from the .rou.xml so that after
    ``first_frame`` steps it is at its recorded front position, lane and speed (depart = one step
    before the first frame)."""
    tracks = read_tracks(scenario.tracks)
    first = tracks.sort_values("frame").drop_duplicates("vehicle_id").set_index("vehicle_id")
    step = read_step_length(scenario.sumocfg)
    session = Session(scenario.sumocfg, step, seed=0)
    seen: dict[str, int] = {}
    try:
        conn = session.conn
        for k in range(1, int(first["frame"].max()) + 1):
            conn.simulationStep()
            for vid in conn.vehicle.getIDList():
                if vid in seen:
                    continue
                seen[vid] = k
                r = first.loc[vid]
                x, _ = conn.vehicle.getPosition(vid)
                assert abs(x - r["front_x_m"]) < 0.01
                assert conn.vehicle.getLaneIndex(vid) == r["lane_index"]
                assert abs(conn.vehicle.getSpeed(vid) - r["speed_mps"]) < 1e-3
    finally:
        session.close()
    assert seen == first["frame"].to_dict()


def test_skipped_steps_still_remove_ended_tracks(scenario: ScenarioFiles) -> None:
    """A caller that skips advance() for some steps still gets ended tracks removed."""
    session, sched = _session(scenario)
    try:
        conn = session.conn
        traffic = ReplayEngine(conn, sched)
        for step in range(0, 60):
            traffic.advance(step)
            conn.simulationStep()
        for _ in range(50):                       # 50 steps without the engine
            conn.simulationStep()
        k = 110
        traffic.advance(k)
        conn.simulationStep()
        assert set(conn.vehicle.getIDList()) == set(sched.ids_at(k + 1))
    finally:
        session.close()


def test_mid_recording_start_without_explicit_enter(scenario: ScenarioFiles) -> None:
    """advance() alone enters vehicles first seen mid-track (SUMO started with --begin)."""
    tracks = read_tracks(scenario.tracks).set_index(["vehicle_id", "frame"]).sort_index()
    step = read_step_length(scenario.sumocfg)
    sched = ReplaySchedule.from_tracks(read_tracks(scenario.tracks), step, scenario.routes)
    k0 = 50
    session = Session(scenario.sumocfg, step, seed=0, extra=("--begin", f"{k0 * step:.2f}"))
    try:
        conn = session.conn
        traffic = ReplayEngine(conn, sched)
        for k in range(k0, k0 + 5):
            traffic.advance(k)
            conn.simulationStep()
            assert set(conn.vehicle.getIDList()) == set(sched.ids_at(k + 1))
            for vid in conn.vehicle.getIDList():
                x, y = conn.vehicle.getPosition(vid)
                assert abs(x - tracks.loc[(vid, k + 1), "front_x_m"]) < 1e-3
                assert conn.vehicle.getSpeedMode(vid) == 0
        assert not traffic.gone
    finally:
        session.close()
