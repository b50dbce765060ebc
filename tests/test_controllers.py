"""The paper's acceleration phases and the AV's PI controllers (with their physical bounds)."""
import math

from sil_sumo.core.params import LateralParams, LongitudinalParams
from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, MATCH
from sil_sumo.policies.longitudinal import phase_acceleration
from sil_sumo.sim.controllers import LateralController, LongitudinalController

P = LongitudinalParams()


def test_phase_equations():
    v, vt, D = 30.0, 25.0, 40.0
    assert math.isclose(phase_acceleration(CATCH_UP, v, vt, D, P), (P.desired_speed_mps - v) / P.dt_s)
    assert math.isclose(phase_acceleration(FOLLOW_UP, v, vt, D, P), (vt**2 - v**2) / (2 * (D - P.critical_distance_m)))
    assert math.isclose(phase_acceleration(BRAKE, v, vt, 10.0, P), -v**2 / (2 * 10.0))
    # match: follow-up beyond C; within C decelerate to the leader's speed, never accelerate.
    assert math.isclose(phase_acceleration(MATCH, v, vt, D, P), (vt**2 - v**2) / (2 * (D - P.critical_distance_m)))
    assert math.isclose(phase_acceleration(MATCH, v, vt, 10.0, P), (vt**2 - v**2) / (2 * 10.0))
    assert phase_acceleration(MATCH, v, v + 2.0, 10.0, P) == 0.0
    assert phase_acceleration(MATCH, v, float("nan"), 0.0, P) > 0   # nobody ahead: catch up
    # Degenerate distances stay finite.
    assert math.isfinite(phase_acceleration(FOLLOW_UP, v, vt, P.critical_distance_m, P))
    assert math.isfinite(phase_acceleration(BRAKE, v, vt, 0.0, P))


def test_catch_up_reaches_desired_speed_within_bounds():
    c = LongitudinalController(P)
    v, dt = 20.0, 0.04
    c.reset(v)
    prev = 0.0
    for _ in range(int(60 / dt)):
        a = c.step(phase_acceleration(CATCH_UP, v, 0, 0, P), v, dt)
        assert -P.max_decel_mps2 - 1e-9 <= a <= P.max_accel_mps2 + 1e-9
        assert abs(a - prev) <= P.max_jerk_mps3 * dt + 1e-9
        prev = a
        v += a * dt
    assert abs(v - P.desired_speed_mps) < 0.3


def test_follow_up_matches_leader_speed_before_the_gap_closes():
    c = LongitudinalController(P)
    v, vt, gap, dt = 32.0, 22.0, 80.0, 0.04
    c.reset(v)
    for _ in range(int(40 / dt)):
        phase = FOLLOW_UP if gap > P.critical_distance_m else BRAKE
        a = c.step(phase_acceleration(phase, v, vt, gap, P), v, dt)
        v += a * dt
        gap += (vt - v) * dt
        assert gap > 0, "the AV ran into its leader"
    assert abs(v - vt) < 1.0 and gap > 5.0


def test_lateral_controller_changes_lane_with_bounded_speed():
    p = LateralParams()
    c = LateralController(p)
    y, dt = 0.0, 0.04
    for _ in range(int(10 / dt)):
        v = c.step(3.75 - y, dt)
        assert abs(v) <= p.max_lateral_speed_mps + 1e-9
        y += v * dt
    assert abs(y - 3.75) < 0.05
