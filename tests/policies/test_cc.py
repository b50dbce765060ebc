"""The R157 competent and careful driver (``cc``) on hand-computed cases, driven in SUMO.

Each case is run through the suite runtime (libsumo: perception, the controllers, the collision
monitor); the expectation comes from the regulation's timeline computed here by hand:
perception 0.4 s + reaction 0.75 s at the initial speed, braking rising to 0.774 g in 0.6 s.
"""
from __future__ import annotations

import pytest

from sil_sumo.core.params import KMH, CCParams
from sil_sumo.suite.case import Actor, Case, CaseEgo, LaneChangeAction, Maneuver, Road, SpeedAction, Start, Trigger
from sil_sumo.suite.roads import RoadSpec, build_road
from sil_sumo.suite.runtime import run_case

pytestmark = pytest.mark.e2e
P = CCParams()


def cc_stopping_distance_m(v: float) -> float:
    """Distance the CC driver covers from the risk onset to standstill, m (by hand: at v during
    perception + reaction, then the jerk ramp, then full braking)."""
    t_delay = P.perception_time_s + P.reaction_time_s
    b, ramp = P.max_decel_mps2, P.brake_ramp_s
    j = b / ramp
    d_ramp = v * ramp - j * ramp ** 3 / 6.0
    v_after = v - b * ramp / 2.0
    return v * t_delay + d_ramp + v_after ** 2 / (2.0 * b)


def _case(nets_dir, actors, v: float) -> Case:
    net, _ = build_road(RoadSpec())
    return Case("cc/0", "test", "cc", 0, (), Road(str(net)), CaseEgo(Start(lane=1, speed_mps=v, s_m=150.0), v),
                tuple(actors), duration_s=14.0)


def test_lead_braking_6_at_100_kmh_from_2_s_is_preventable(nets_dir) -> None:
    v, decel, thw = 100 * KMH, 6.0, 2.0
    gap0 = thw * v
    # By hand: the leader stops in v^2 / (2 a); the CC driver needs cc_stopping_distance_m(v).
    margin = gap0 + v * v / (2 * decel) - cc_stopping_distance_m(v)
    assert margin == pytest.approx(29.0, abs=1.5)          # 55.6 + 64.3 - 90.9 m
    lead = Actor("lead", Start(lane=1, speed_mps=v, ds_m=gap0 + 4.5), 4.5, 1.8, maneuvers=(
        Maneuver("brake", Trigger("time", 2.0), SpeedAction(target_mps=0.0, shape="linear", dimension="rate",
                                                            value=decel)),))
    row = run_case(_case(nets_dir, [lead], v), "cc")
    assert not row.collided and row.end_reason == "time_limit"
    assert 0.0 < row.min_gap_m <= margin + 2.0             # the simulated driver is no better than by hand


def test_cut_in_at_ttc_05_s_closing_20_kmh_is_not_preventable(nets_dir) -> None:
    v, closing, ttc, lat = 100 * KMH, 20 * KMH, 0.5, 1.5
    gap0 = ttc * closing                                   # 2.8 m when the cut-in starts
    # By hand: the CC driver perceives after the wandering distance plus 0.4 s and brakes 0.75 s
    # later; the cut-in car closes the gap in gap0 / closing = 0.5 s, long before.
    t_brake = P.wandering_m / lat + P.perception_time_s + P.reaction_time_s
    assert t_brake > gap0 / closing
    cut = Actor("cut", Start(lane=2, speed_mps=v - closing, ds_m=gap0 + 4.5 + closing * 2.0), 4.5, 1.8, maneuvers=(
        Maneuver("cut", Trigger("ttc", ttc), LaneChangeAction(-1, shape="sinusoidal", dimension="rate", value=lat)),))
    row = run_case(_case(nets_dir, [cut], v), "cc")
    assert row.collided and not row.at_fault
    assert row.extra["case"]["id"] == "cc/0"
