"""RSS through the ad-rss library: a safe distance computed by hand from RSS's
formula against what ad-rss says, and the observer's counts on synthetic traces."""
from __future__ import annotations

import math

import pytest

from sil_sumo.core.params import RSSParams
from sil_sumo.episode.observers import StepInput, VehicleKinematics
from sil_sumo.episode.rss import RSSJudge, RSSObserver

L, W, LANE = 4.5, 1.8, 3.5


def car(x: float, v: float, lane: int = 0, vid: str = "", y: float | None = None, heading: float = 0.0,
        a: float = 0.0) -> VehicleKinematics:
    return VehicleKinematics(x, LANE * lane if y is None else y, heading, v, a, lane, L, W, vid, True)


def hand_d_min(p: RSSParams, v_r: float, v_f: float) -> float:
    """RSS's safe longitudinal distance, same direction (Shalev-Shwartz et al. 2017, Def. 1):
    d_min = v_r rho + a rho^2 / 2 + (v_r + rho a)^2 / (2 b_min) - v_f^2 / (2 b_max)."""
    rho, a, b_min, b_max = p.ego_response_time_s, p.accel_max_mps2, p.brake_min_mps2, p.brake_max_mps2
    return v_r * rho + 0.5 * a * rho ** 2 + (v_r + rho * a) ** 2 / (2 * b_min) - v_f ** 2 / (2 * b_max)


@pytest.mark.parametrize("heading", [0.0, math.pi])
def test_safe_longitudinal_distance_matches_the_formula(heading: float) -> None:
    p = RSSParams()
    judge = RSSJudge(p)
    v_r, v_f = 30.0, 20.0
    d = hand_d_min(p, v_r, v_f)     # 30 + 1.75 + 33.5^2/8 - 400/16 = 147.03125 m
    sign = math.cos(heading)
    for margin, dangerous in ((0.05, False), (-0.05, True)):
        gap = d + margin
        av = car(0.0, v_r, heading=heading)
        lead = car(sign * (gap + L), v_f, vid="lead", heading=heading)
        verdict = judge.evaluate(av, [lead])
        (pair,) = verdict.pairs
        assert pair.lon_safe_distance_m == pytest.approx(d, abs=1e-6)
        assert pair.lon_distance_m == pytest.approx(gap, abs=1e-6)
        assert pair.dangerous is dangerous and pair.lon_safe is not dangerous
        assert verdict.safe is not dangerous
        if dangerous:   # the proper response: brake with at least b_min, at most b_max
            assert pair.lon_response == "BrakeMin"
            assert verdict.lon_range_mps2 == pytest.approx((-p.brake_max_mps2, -p.brake_min_mps2))


def test_lateral_sides_follow_the_direction_of_travel() -> None:
    judge = RSSJudge(RSSParams())
    for heading in (0.0, math.pi):
        sign = math.cos(heading)
        # A car alongside on the AV's left (+y when driving towards +x, -y towards -x), the AV
        # drifting towards it at 1 m/s: the left lateral distance is unsafe, the right one safe.
        av = car(0.0, 30.0, heading=heading + math.atan2(1.0, 30.0))
        left = car(sign * 2.0, 30.0, lane=1, y=sign * LANE, vid="n", heading=heading)
        (pair,) = judge.evaluate(av, [left]).pairs
        assert (pair.lat_left_safe, pair.lat_right_safe, pair.dangerous) == (False, True, True)
        assert pair.lat_left_response == "BrakeMin"


def _run(steps: list[StepInput]) -> RSSObserver:
    obs = RSSObserver(RSSParams())
    for s in steps:
        obs.observe(s)
    return obs


def test_lane_change_into_an_unsafe_gap_is_created_by_the_av() -> None:
    """The AV in lane 0 moves left towards a car 2 m ahead in lane 1: safe while it keeps its lane,
    dangerous from the step its lateral motion begins, and caused by it."""
    dt, steps = 0.04, []
    y, v_lat = 0.0, 0.0
    for k in range(40):
        t = k * dt
        if t >= 0.4:
            v_lat = 1.0
        y += v_lat * dt
        av = VehicleKinematics(0.0 + 30 * t, y, math.atan2(v_lat, 30.0), math.hypot(30.0, v_lat), 0.0, 0, L, W)
        other = car(2.0 + L + 30 * t, 30.0, lane=1, vid="n")
        steps.append(StepInput(t, dt, av, (other,), True, t >= 0.4))
    obs = _run(steps)
    out = obs.finish(1000.0)
    assert out["rss_created"] == 1 and out["rss_other_created"] == 0
    rec = obs.pair_record("n")
    assert rec["cause"] == "av" and rec["since_s"] == pytest.approx(0.4, abs=1e-9)
    # It keeps moving towards the car for longer than its response time: a violation.
    assert out["rss_violations"] > 0 and rec["violated"] and rec["components"] == ["left"]


def test_cut_in_is_created_by_the_other_and_the_av_is_not_responsible() -> None:
    """A car cuts in from lane 1 at 1 m/s lateral 10 m ahead; the AV brakes at 5 m/s^2."""
    dt, steps = 0.04, []
    y_o, v_av, x_av, x_o = LANE, 30.0, 0.0, 10.0 + L
    for k in range(60):
        t = k * dt
        moving = t >= 0.4
        y_o -= (1.0 if moving else 0.0) * dt
        lane_o = 1 if y_o > LANE / 2 else 0
        a = -5.0 if t >= 0.44 else 0.0
        v_av = max(v_av + a * dt, 0.0)
        x_av += v_av * dt
        x_o += 30.0 * dt
        other = VehicleKinematics(x_o, y_o, -math.atan2(1.0 if moving else 0.0, 30.0), 30.0, 0.0, lane_o, L, W, "c", True)
        steps.append(StepInput(t, dt, car(x_av, v_av, a=a), (other,), True, False))
    obs = _run(steps)
    out = obs.finish(1000.0)
    rec = obs.pair_record("c")
    assert out["rss_other_created"] == 1 and out["rss_created"] == 0
    assert rec["cause"] == "other" and not rec["violated"]
    assert out["rss_violations"] == 0


def test_not_braking_behind_a_close_leader_is_a_violation_after_the_response_time() -> None:
    p = RSSParams()
    dt = 0.04

    def trace(accel: float) -> list[StepInput]:
        out, v, x = [], 30.0, 0.0
        for k in range(100):
            t = k * dt
            a = accel if k else 0.0
            v = max(v + a * dt, 0.0)
            x += v * dt
            out.append(StepInput(t, dt, car(x, v, a=a), (car(60.0 + 25.0 * t, 25.0, vid="l"),)))
        return out

    keeps = _run(trace(0.0)).finish(1000.0)
    # dangerous from the first step; the violation counts once the response time has passed.
    first_due = math.ceil(p.ego_response_time_s / dt)
    assert keeps["rss_violations"] == 100 - 1 - first_due
    brakes = _run(trace(-p.brake_min_mps2 - 0.5)).finish(1000.0)
    assert brakes["rss_violations"] == 0
    assert keeps["rss_dangerous_steps"] > 0
