"""The paper's longitudinal policy equation (Eq. 'accelerations'): a_x for each phase.

Every policy (SIL, the references and the neural baselines) turns its phase into a_x here; the
controllers (``sil_sumo.sim.controllers``) then track it within the vehicle's limits.
"""
from __future__ import annotations

import math

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, MATCH
from sil_sumo.core.params import LongitudinalParams

#: Smallest distance used in the follow-up/brake denominators, m (the equations diverge at 0).
MIN_DISTANCE_M = 0.5


def phase_acceleration(phase: str, speed_mps: float, front_speed_mps: float,
                       front_gap_m: float, p: LongitudinalParams) -> float:
    """a_x of the paper's Eq. 'accelerations' for one phase, m/s^2 (unbounded).

    catch-up: (V_d - v) / dt; follow-up: (v_TV^2 - v^2) / (2 (D - C)); brake: -v^2 / (2 D);
    match (no phase rule fired): follow-up when D > C, else
    min((v_TV^2 - v^2) / (2 D), (2 (v_TV - v) - (C - D) / T) / T), T = gap_recovery_time_s:
    reach the leader's speed within the gap left and drop back to C, critically damped (the
    gap opens without overshoot and the speed returns to the leader's as D nears C); catch-up
    when nobody is ahead. D is the bumper gap to the front vehicle.
    """
    if phase == CATCH_UP:
        return (p.desired_speed_mps - speed_mps) / p.dt_s
    if phase == FOLLOW_UP:
        if not math.isfinite(front_speed_mps):
            return 0.0  # no vehicle ahead to follow
        return (front_speed_mps ** 2 - speed_mps ** 2) / (2.0 * max(front_gap_m - p.critical_distance_m, MIN_DISTANCE_M))
    if phase == BRAKE:
        return -(speed_mps ** 2) / (2.0 * max(front_gap_m, MIN_DISTANCE_M))
    if phase == MATCH:
        if not math.isfinite(front_speed_mps):
            return (p.desired_speed_mps - speed_mps) / p.dt_s   # nobody ahead: catch up
        if front_gap_m > p.critical_distance_m:
            return (front_speed_mps ** 2 - speed_mps ** 2) / (2.0 * (front_gap_m - p.critical_distance_m))
        t = p.gap_recovery_time_s
        # Critically damped: the gap error e = C - D obeys e'' + 2 e'/T + e/T^2 = 0 (no overshoot).
        recover = (2.0 * (front_speed_mps - speed_mps) - (p.critical_distance_m - front_gap_m) / t) / t
        return min((front_speed_mps ** 2 - speed_mps ** 2) / (2.0 * max(front_gap_m, MIN_DISTANCE_M)), recover)
    raise ValueError(f"unknown phase {phase!r}")
