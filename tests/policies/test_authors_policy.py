"""``--policy authors``: the authors' loop's hand-written decision logic, on
hand-built scenes (perception of the paper protocol)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sil_sumo.core.decision import LK, LLC, RLC, EgoState
from sil_sumo.core.params import PaperProtocolParams
from sil_sumo.core.perception import Ego, Neighbours, perceive
from sil_sumo.core.scenario import load_scenario
from sil_sumo.episode.protocol import protocol_scenario
from sil_sumo.policies import make_policy

P = PaperProtocolParams()
SC = protocol_scenario(load_scenario("highd_25"), "paper")
C = SC.perception.safe_distance_m
L_AV, W_AV, L_TV = SC.av.length_m, SC.av.width_m, 4.5


def _decide(v_av: float, cars: list[tuple[float, int, float]], desired_mps: float | None = None):
    """Decision of the authors' policy for the AV in the middle of 3 lanes at ``v_av`` among
    ``cars`` = (bumper gap m, + ahead / - behind, relative lane, speed m/s)."""
    pol = make_policy("authors", SC)
    if desired_mps is not None:
        pol.lon = replace(pol.lon, desired_speed_mps=desired_mps)
    ds = [np.sign(g) * (abs(g) + (L_AV + L_TV) / 2) if g else 0.0 for g, _, _ in cars]
    nb = Neighbours(np.array(ds), np.array([3.5 * r for _, r, _ in cars]), np.array([r for _, r, _ in cars]),
                    np.array([v for _, _, v in cars]), np.full(len(cars), L_TV), np.full(len(cars), 1.9))
    perc = perceive(Ego(v_av, L_AV, W_AV, True, True), nb, SC.perception)
    ego = EgoState(v_av, 1, 3, False, 1, 1, 0.0, 0.0)
    return pol.decide(perc, ego)


def test_left_change_only_with_the_leader_closer_than_c_plus_5_px():
    margin = P.x_m(P.authors_change_margin_px)
    assert _decide(25.0, [(C + margin - 0.3, 0, 20.0)]).lane_action == LLC
    assert _decide(25.0, [(C + margin + 0.3, 0, 20.0)]).lane_action == LK
    assert _decide(25.0, []).lane_action == LK
    # Not when the left is unsafe: somebody alongside, or ahead / behind in it within C.
    for blocker in ((0.0, 1, 25.0), (C - 0.5, 1, 25.0), (-(C - 0.5), 1, 25.0)):
        assert _decide(32.0, [(C + margin - 0.3, 0, 20.0), blocker]).lane_action == LK


def test_right_change_only_when_slower_than_100_px_s():
    margin = P.x_m(P.authors_change_margin_px)
    left_blocked = (0.0, 1, 25.0)
    leader = (C + margin - 0.3, 0, 20.0)
    slow, fast = P.x_m(P.authors_right_below_px_s) - 0.5, P.x_m(P.authors_right_below_px_s) + 0.5
    assert _decide(slow, [leader, left_blocked]).lane_action == RLC
    assert _decide(fast, [leader, left_blocked]).lane_action == LK
    assert _decide(slow, [leader, left_blocked, (C - 1.0, -1, 20.0)]).lane_action == LK   # right unsafe


def test_speed_is_the_phase_law_clamped_to_20_120_px_s():
    dt = SC.longitudinal.dt_s
    vmax, vmin = P.x_m(P.authors_speed_max_px_s), P.x_m(P.authors_speed_min_px_s)
    d = _decide(30.0, [], desired_mps=50.0)            # catch-up to a V_d above 120 px/s
    assert 30.0 + d.accel_mps2 * dt == pytest.approx(vmax)
    d = _decide(30.0, [], desired_mps=33.0)            # catch-up within the range: reaches V_d
    assert 30.0 + d.accel_mps2 * dt == pytest.approx(33.0)
    d = _decide(7.0, [(1.0, 0, 0.0)])                  # brake hard behind a stopped car
    assert d.phase == "brake" and 7.0 + d.accel_mps2 * dt == pytest.approx(vmin)
