"""The paper's acceleration phases and the AV's PI controllers (with their physical bounds)."""
import math

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, MATCH
from sil_sumo.core.params import LateralParams, LongitudinalParams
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
    # ... and drop back to C, critically damped: e = C - D, e'' + 2 e'/T + e/T^2 = 0.
    t = P.gap_recovery_time_s
    assert math.isclose(phase_acceleration(MATCH, v, v, 10.0, P), -5.0 / t ** 2)
    assert math.isclose(phase_acceleration(MATCH, v, v + 0.5, 10.0, P), (2 * 0.5 - 5.0 / t) / t)
    assert math.isclose(phase_acceleration(MATCH, v, v + 2.0, 10.0, P), (2 * 2.0 - 5.0 / t) / t)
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


def test_match_inside_c_drops_back_to_c_behind_a_leader_at_the_same_speed():
    """The paper's rules fire no phase for a leader at the AV's speed closer than C (h9 needs
    frontDist_isSafe, h10 a slower leader); the match filler opens the gap to C instead of
    holding it (ngsim_us101 hybrid s3/e98 held 0.45 s for 15 s): critically damped, never
    faster than the leader, back at the leader's speed as the gap nears C."""
    dt = 0.04
    for v0, vt, gap in ((19.0, 19.0, 8.5), (10.0, 10.0, 2.0), (19.0, 21.0, 5.0)):
        c = LongitudinalController(P)
        v = v0
        c.reset(v)
        first = phase_acceleration(MATCH, v, vt, gap, P)   # the strongest braking it asks for
        assert -P.max_decel_mps2 / 2 < first < 0.0
        gaps = [gap]
        for _ in range(int(12 / dt)):
            a = c.step(phase_acceleration(MATCH, v, vt, gap, P), v, dt)
            assert a >= 1.5 * first, "no harder than asked, but for the PI's overshoot"
            v += a * dt
            assert v <= vt + 0.05, "never faster than the leader while closer than C"
            gap += (vt - v) * dt
            gaps.append(gap)
        assert min(gaps) >= gaps[0] - 0.1 and max(gaps) <= P.critical_distance_m + 0.1, "no overshoot"
        assert gaps[-1] >= P.critical_distance_m - 0.5 and abs(v - vt) < 0.2


def test_unavoidable_gap_is_what_braking_at_the_limits_needs():
    """``unavoidable_gap_m`` against the AV's own controller braking from a = 0 (one step late):
    the relative distance covered until the speeds are equal."""
    from sil_sumo.core.decision import BRAKE
    from sil_sumo.episode.monitor import unavoidable_gap_m

    dt = 0.04
    for closing in (0.5, 2.0, 8.0, 16.4, 25.0):
        ctl = LongitudinalController(P)
        v, vt = 30.0, 30.0 - closing
        ctl.reset(v)
        covered = (v - vt) * dt            # the step before the command acts
        while v > vt:
            a = ctl.step(phase_acceleration(BRAKE, v, vt, 0.0, P), v, dt)
            covered += (v - vt) * dt + 0.5 * a * dt * dt
            v += a * dt
        assert math.isclose(covered, unavoidable_gap_m(closing, P, dt), rel_tol=0.08, abs_tol=0.1), closing
