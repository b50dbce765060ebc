"""Low-level controllers of the AV (paper §3.3): thrust PID and lateral PID (decision -> motion).

Longitudinal: the policy's a_x (the paper's phase equation, ``policies.longitudinal``); the desired speed
v_d = v + a_x * dt is tracked by a PI(D) controller with the paper's gains (3, 1, 0), with a_x as
feed-forward (see ``LongitudinalController``). The output acceleration is bounded by max
accel/decel and a jerk limit.

Lateral: a PI(D) controller on the lateral position error to the target lane centre with the
paper's gains (4, 1, 0); as in the paper's own code its output is the lateral speed, bounded by
max_lateral_speed_mps and rate-limited by max_lateral_accel_mps2.
"""
from __future__ import annotations

import math

from sil_sumo.core.params import LateralParams, LongitudinalParams


class LongitudinalController:
    """Thrust controller: a_x as feed-forward plus a PI(D) on the speed reference; returns m/s^2.

    The phase's a_x is first bounded to what the vehicle can do; the desired speed then ramps as
    v_d = v_d,prev + a_x dt (the paper's v_d = v + a_x dt, accumulated so the reference is a
    feasible speed trajectory), and the PI(D) with the paper's gains (3, 1, 0) corrects the
    tracking error on top of the feed-forward a_x. The reference is kept within
    max_decel / kp of the measured speed (no wind-up while saturated). Output: bounded by the
    acceleration limits and a jerk limit.
    """

    def __init__(self, p: LongitudinalParams) -> None:
        self.p = p
        self.reset(0.0)

    def reset(self, speed_mps: float) -> None:
        self.v_ref = speed_mps
        self.integral = 0.0
        self.prev_error = 0.0
        self.accel = 0.0

    def reset_integral(self) -> None:
        """Forget the integral term only (the paper protocol's lap, point 4)."""
        self.integral = 0.0

    def step(self, a_x: float, speed_mps: float, dt_s: float) -> float:
        p = self.p
        a_ff = min(max(a_x, -p.max_decel_mps2), p.max_accel_mps2)
        reach = max(p.max_accel_mps2, p.max_decel_mps2) / p.kp
        v_ref = self.v_ref + a_ff * dt_s
        self.v_ref = max(min(max(v_ref, speed_mps - reach), speed_mps + reach), 0.0)
        error = self.v_ref - speed_mps
        self.integral = min(max(self.integral + error * dt_s, -p.integral_limit_mps), p.integral_limit_mps)
        derivative = (error - self.prev_error) / dt_s
        self.prev_error = error
        u = a_ff + p.kp * error + p.ki * self.integral + p.kd * derivative
        u = min(max(u, -p.max_decel_mps2), p.max_accel_mps2)
        jerk = p.max_jerk_mps3 * dt_s
        u = min(max(u, self.accel - jerk), self.accel + jerk)
        self.accel = u
        return u


class LateralController:
    """Lateral PI(D) on the offset to the target lane centre; returns lateral speed, m/s (+ = left)."""

    def __init__(self, p: LateralParams) -> None:
        self.p = p
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self.prev_error = 0.0
        self.v_lat = 0.0

    def reset_integral(self) -> None:
        """Forget the integral term only (the paper protocol's lap, point 4)."""
        self.integral = 0.0

    def step(self, target_offset_m: float, dt_s: float) -> float:
        """``target_offset_m``: target lane centre minus current lateral position (+ = left)."""
        p = self.p
        error = target_offset_m
        self.integral = min(max(self.integral + error * dt_s, -p.integral_limit_m_s), p.integral_limit_m_s)
        derivative = (error - self.prev_error) / dt_s
        self.prev_error = error
        v = p.kp * error + p.ki * self.integral + p.kd * derivative
        v = min(max(v, -p.max_lateral_speed_mps), p.max_lateral_speed_mps)
        dv = p.max_lateral_accel_mps2 * dt_s
        v = min(max(v, self.v_lat - dv), self.v_lat + dv)
        if p.settle_resets_integral and abs(error) < p.arrive_tolerance_m and abs(v) < 0.2:
            # Settle on the centre: drop the integral so the AV does not oscillate around it.
            self.integral = 0.0
        self.v_lat = v
        return v


def heading_deg(direction_sign: float, speed_mps: float, lateral_speed_mps: float) -> float:
    """SUMO navigational heading of motion along +x (sign +1) or -x (sign -1) with a lateral speed."""
    # Lateral speed is + to the left of the driving direction; in the SUMO frame left of +x is +y.
    vx = direction_sign * max(speed_mps, 1e-3)
    vy = direction_sign * lateral_speed_mps
    return math.degrees(math.atan2(vx, vy)) % 360.0
