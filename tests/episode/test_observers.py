"""The surrogate safety observer on synthetic traces: TET / TIT against their integrals,
and the decelerations the AV induces in a SUMO-driven follower."""
from __future__ import annotations

import math

import pytest

from sil_sumo.core.params import SurrogateParams
from sil_sumo.episode.observers import StepInput, SurrogateObserver, VehicleKinematics, lane_neighbours, per_km

L, W = 4.5, 1.8


def car(x: float, v: float, lane: int = 0, a: float = 0.0, vid: str = "", sumo: bool = True, y: float | None = None,
        heading: float = 0.0) -> VehicleKinematics:
    return VehicleKinematics(x, 3.5 * lane if y is None else y, heading, v, a, lane, L, W, vid, sumo)


def closing_trace(dt: float, closing_mps: float, gap0_m: float, steps: int, behind: bool = False):
    """The AV at 30 m/s and one vehicle in its lane closing in at ``closing_mps`` from ``gap0_m``."""
    for k in range(steps + 1):
        gap = gap0_m - closing_mps * k * dt
        if behind:   # a faster follower
            other = car(-(gap + L), 30.0 + closing_mps, vid="f")
        else:        # a slower leader
            other = car(gap + L, 30.0 - closing_mps, vid="l")
        yield StepInput(k * dt, dt, car(0.0, 30.0), (other,))


@pytest.mark.parametrize("behind", [False, True])
def test_tet_and_tit_approach_their_integrals(behind: bool) -> None:
    # TTC falls linearly (1 s per s) from 2 s to 0.2 s: below TTC* = 1.5 s for 1.3 s, and with
    # u = 1.5 - TTC rising from 0 to 1.3 the integral of u dt over it is 1.3^2 / 2 = 0.845 s^2.
    dt, closing = 0.001, 10.0
    obs = SurrogateObserver(SurrogateParams())
    for step in closing_trace(dt, closing, 20.0, int(1.8 / dt), behind):
        obs.observe(step)
    out = obs.finish(1000.0)
    assert out["tet_s"] == pytest.approx(1.3, abs=2 * dt)
    assert out["tit_s2"] == pytest.approx(1.3 ** 2 / 2, abs=2 * dt)
    assert out["tet_s_per_km"] == out["tet_s"]


def test_no_exposure_when_opening_or_other_lane() -> None:
    obs = SurrogateObserver()
    for k in range(100):
        t = 0.04 * k
        opening = car(5.0 + L + 2.0 * t, 32.0, vid="a")            # faster leader: gap opens
        beside = car(2.0 + L, 20.0, lane=1, vid="b")                  # slower but in the next lane
        obs.observe(StepInput(t, 0.04, car(0.0, 30.0), (opening, beside)))
    assert obs.finish(100.0)["tet_s"] == 0.0


def _lane_change_trace(follower_decels: dict[float, float], sumo: bool = True, av_accel: float = 0.0,
                       change_at_s: float | None = 1.0, dt: float = 0.04, until_s: float = 12.0):
    """The AV moves from lane 0 to lane 1 at ``change_at_s``; a follower in lane 1 brakes at the
    given (start time s -> deceleration m/s^2) for 0.5 s each."""
    steps = int(until_s / dt)
    for k in range(steps):
        t = k * dt
        lane = 1 if change_at_s is not None and t >= change_at_s else 0
        a_f = 0.0
        for start, d in follower_decels.items():
            if start <= t < start + 0.5:
                a_f = -d
        fol = car(-20.0, 28.0, lane=1, a=a_f, vid="f", sumo=sumo)
        changing = change_at_s is not None and change_at_s - 0.5 <= t < change_at_s + 1.5
        yield StepInput(t, dt, car(0.0, 30.0, lane=lane, a=av_accel), (fol,), True, changing)


def test_induced_braking_after_a_lane_change_counts_each_run_once() -> None:
    obs = SurrogateObserver(SurrogateParams())
    # 4 m/s^2 at 2 s (hard), 5 m/s^2 at 3.5 s (hard and severe), 6 m/s^2 at 9 s (beyond 5 s: not counted).
    for step in _lane_change_trace({2.0: 4.0, 3.5: 5.0, 9.0: 6.0}):
        obs.observe(step)
    out = obs.finish(2000.0)
    assert (out["induced_hard_brakes"], out["induced_severe_brakes"]) == (2, 1)
    assert out["induced_hard_brakes_per_km"] == 1.0
    assert out["max_induced_decel_mps2"] == 5.0


def test_replayed_follower_or_no_av_action_induces_nothing() -> None:
    for trace in (_lane_change_trace({2.0: 5.0}, sumo=False), _lane_change_trace({2.0: 5.0}, change_at_s=None)):
        obs = SurrogateObserver()
        for step in trace:
            obs.observe(step)
        assert obs.finish(1000.0)["induced_hard_brakes"] == 0


def test_an_av_brake_opens_the_window() -> None:
    # The follower is in lane 1, the AV stays in lane 0: it is not the AV's follower.
    obs = SurrogateObserver()
    for step in _lane_change_trace({2.0: 5.0}, change_at_s=None, av_accel=-2.0):
        obs.observe(step)
    assert obs.finish(1000.0)["induced_severe_brakes"] == 0
    # The same follower in the AV's lane: the AV's brake opened the window.
    obs = SurrogateObserver()
    for step in _lane_change_trace({2.0: 5.0}, change_at_s=None, av_accel=-2.0):
        obs.observe(StepInput(step.time_s, step.step_s, step.av, tuple(n._replace(lane=0) for n in step.neighbours)))
    assert obs.finish(1000.0)["induced_severe_brakes"] == 1


def test_lane_neighbours_and_directions() -> None:
    # Driving towards -x (heading pi): 'ahead' is towards -x.
    av = car(100.0, 30.0, heading=math.pi)
    lead, foll = car(80.0, 25.0, vid="ahead", heading=math.pi), car(120.0, 25.0, vid="behind", heading=math.pi)
    step = StepInput(0.0, 0.04, av, (lead, foll))
    (ld, gl), (fl, gf) = lane_neighbours(step, 100.0)
    assert (ld.vid, fl.vid) == ("ahead", "behind")
    assert gl == pytest.approx(20.0 - L) and gf == pytest.approx(20.0 - L)
    assert math.isnan(per_km(3, 0.0))


def test_cells_sum_over_the_measured_rows_only() -> None:
    from sil_sumo.experiments.report import OTHERS_ROWS, ROWS, table_rows
    from sil_sumo.metrics import aggregate, others_metrics

    base = dict(scenario="s", direction="l2r", mode="reactive", protocol="strict", policy="sil", status="ok",
                end_reason="track_length", collided=False, at_fault=False, time_s=60.0, lane_changes=0,
                track_length_m=2000.0)
    rows = [dict(base, seed=0, episode=0, distance_m=2000.0, tet_s=1.0, tit_s2=0.5, induced_hard_brakes=1,
                 induced_severe_brakes=0),
            dict(base, seed=0, episode=1, distance_m=1000.0, tet_s=2.0, tit_s2=0.1, induced_hard_brakes=2,
                 induced_severe_brakes=1),
            dict(base, seed=0, episode=2, distance_m=500.0, tet_s=None, tit_s2=None)]   # not measured
    m = others_metrics(rows)
    assert m["TET_per_km"] == pytest.approx(3.0 / 3.0) and m["TET_per_episode"] == pytest.approx(1.5)
    assert m["induced_hard_per_km"] == pytest.approx(1.0) and m["induced_severe_per_episode"] == 0.5
    assert "RSS_created_per_km" not in m
    (cell,) = aggregate(rows)
    assert cell["TIT_per_km"] == pytest.approx(0.2)
    shown = table_rows([cell])
    assert shown[:len(ROWS)] == ROWS
    assert {r[0] for r in shown[len(ROWS):]} == {r[0] for r in OTHERS_ROWS if not r[0].startswith("RSS")}
    assert table_rows([{"TET_per_km": math.nan}]) == ROWS
