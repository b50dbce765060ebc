"""The PI sub-steps of every vehicle of a ``SILFleet`` in one pass over arrays.

``SILController._substeps`` integrates one vehicle's step in ``substep_s`` sub-steps: the
paper's PI (``sil_sumo.sim.controllers.LongitudinalController.step``) and the decision's a_x
re-evaluated at the predicted speed, gap and distance travelled (``SILPolicy.acceleration``,
its phase equation ``phase_acceleration`` and fallbacks). ``integrate`` does the same for all
vehicles at once, sub-step by sub-step, with numpy arrays over the vehicles: the same float
operations in the same order, so the result is the per-vehicle loop's to the bit
(``tests/plugin/test_fleet_substeps.py`` compares them step by step in SUMO studies). Three
details keep it exact: Python's ``min``/``max`` are ``_pymin``/``_pymax`` (``np.where`` of the
same comparison: the same operand wins on ties and NaN), ``x ** 2`` of a Python float is C
``pow`` and so ``np.float_power`` here (numpy's ``**`` squares, which differs in the last bit
for about 1 in 1,000 values), and branches are masks (every branch computed, the taken one
kept; warnings of the untaken ones silenced).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, MATCH
from sil_sumo.core.predicates import FRONT
from sil_sumo.policies.longitudinal import MIN_DISTANCE_M

__all__ = ["integrate"]

#: Phase -> code of the arrays (an unknown phase is the scalar path's ValueError).
_PHASE = {CATCH_UP: 0, FOLLOW_UP: 1, BRAKE: 2, MATCH: 3}
#: Equilibrium thresholds of the first sub-step (``controller._STEADY_MPS2``), m/s^2.
_STEADY_MPS2 = 1e-2


def _pymax(a: Any, b: Any) -> np.ndarray:
    """Python's ``max(a, b)`` elementwise: ``b`` only where ``b > a``."""
    return np.where(b > a, b, a)


def _pymin(a: Any, b: Any) -> np.ndarray:
    """Python's ``min(a, b)`` elementwise: ``b`` only where ``b < a``."""
    return np.where(b < a, b, a)


def _sq(x: np.ndarray) -> np.ndarray:
    """Python's ``x ** 2`` of a float (C ``pow``), elementwise."""
    return np.float_power(x, 2.0)


class _Fleet:
    """The arrays of the vehicles whose step has sub-steps (one entry per vehicle)."""

    def __init__(self, items: Sequence[tuple[Any, Any]]) -> None:
        def col(get: Any, dtype: Any = float) -> np.ndarray:
            return np.array([get(c, s) for c, s in items], dtype=dtype)

        self.n = col(lambda c, s: s.n, np.intp)
        self.h = col(lambda c, s: s.h_s)
        self.dt = col(lambda c, s: c.dt_s)
        self.v = col(lambda c, s: s.v_mps)
        self.a_x = col(lambda c, s: s.a_x_mps2)
        self.front = col(lambda c, s: s.front, bool)
        self.gap = col(lambda c, s: s.gap_m)
        self.v_front = col(lambda c, s: s.v_front_mps)
        self.has_ctx = col(lambda c, s: s.ctx is not None, bool)
        # The view's values the a_x re-evaluation reads.
        self.g_view = col(lambda c, s: s.view.gap_m[FRONT])
        self.v_tv = col(lambda c, s: s.view.speed_mps[FRONT])
        self.lane_rem = col(lambda c, s: s.view.lane_remaining_m)
        self.sig_d = col(lambda c, s: s.view.signal_distance_m)
        self.cross_gap = col(lambda c, s: s.view.crossing_gap_m)
        phase = [_PHASE[s.ctx.phase] if s.ctx is not None else 0 for _, s in items]
        self.phase = np.array(phase, dtype=np.intp)
        self.rear = col(lambda c, s: s.ctx is not None and s.ctx.rear_threat, bool)
        merge = [s.ctx.merge_sector if s.ctx is not None else -1 for _, s in items]
        self.merge = np.array(merge, dtype=np.intp) >= 0
        self.v_merge = np.array([float(s.view.speed_mps[k]) if k >= 0 else 0.0
                                 for (_, s), k in zip(items, merge, strict=True)])
        self.sig_stop = col(lambda c, s: s.ctx is not None and s.ctx.signal_stop, bool)
        self.cross_stop = col(lambda c, s: s.ctx is not None and s.ctx.crossing_stop, bool)
        # The policy's parameters of this step (``SILPolicy.lon``, ``.pp``, ``.lane_end``).
        self.v_d = col(lambda c, s: c.policy.lon.desired_speed_mps)
        self.dt_pol = col(lambda c, s: c.policy.lon.dt_s)
        self.crit = col(lambda c, s: c.policy.lon.critical_distance_m)
        self.t_rec = col(lambda c, s: c.policy.lon.gap_recovery_time_s)
        self.gap_min = col(lambda c, s: c.policy.pp.gap_min_m)
        self.gap_hw = col(lambda c, s: c.policy.pp.gap_headway_s)
        self.v_thr = col(lambda c, s: c.policy.pp.velocity_threshold_mps)
        self.sig_margin = col(lambda c, s: c.policy.pp.signal_stop_margin_m)
        self.sig_decel = col(lambda c, s: c.policy.pp.signal_decel_mps2)
        self.cross_margin = col(lambda c, s: c.policy.pp.crossing_stop_margin_m)
        self.cross_decel = col(lambda c, s: c.policy.pp.crossing_decel_mps2)
        self.le_decel = col(lambda c, s: c.policy.lane_end.decel_mps2)
        self.le_margin = col(lambda c, s: c.policy.lane_end.stop_margin_m)
        # The PI's parameters (``LongitudinalController.p``) and state.
        self.max_accel = col(lambda c, s: c.lon.p.max_accel_mps2)
        self.max_decel = col(lambda c, s: c.lon.p.max_decel_mps2)
        self.kp = col(lambda c, s: c.lon.p.kp)
        self.ki = col(lambda c, s: c.lon.p.ki)
        self.kd = col(lambda c, s: c.lon.p.kd)
        self.i_lim = col(lambda c, s: c.lon.p.integral_limit_mps)
        self.jerk = col(lambda c, s: c.lon.p.max_jerk_mps3)
        self.v_ref = col(lambda c, s: c.lon.v_ref)
        self.integral = col(lambda c, s: c.lon.integral)
        self.prev_error = col(lambda c, s: c.lon.prev_error)
        self.accel = col(lambda c, s: c.lon.accel)

    def acceleration(self, v: np.ndarray, gap: np.ndarray, travelled: np.ndarray) -> np.ndarray:
        """``SILPolicy.acceleration(view, v, ctx, gap, travelled)[0]`` per vehicle, m/s^2."""
        g, v_tv, crit, dt = gap, self.v_tv, self.crit, self.dt_pol
        sq_tv, sq_v = _sq(v_tv), _sq(v)
        catch = (self.v_d - v) / dt
        finite = np.isfinite(v_tv)
        follow = np.where(finite, (sq_tv - sq_v) / (2.0 * _pymax(g - crit, MIN_DISTANCE_M)), 0.0)
        brake = -sq_v / (2.0 * _pymax(g, MIN_DISTANCE_M))
        t = self.t_rec
        recover = (2.0 * (v_tv - v) - (crit - g) / t) / t
        near = _pymin((sq_tv - sq_v) / (2.0 * _pymax(g, MIN_DISTANCE_M)), recover)
        match = np.where(~finite, catch, np.where(g > crit, (sq_tv - sq_v) / (2.0 * (g - crit)), near))
        a_x = np.choose(self.phase, (catch, follow, brake, match))
        # Rear-threat fallback (``SILPolicy._escape_acceleration``).
        room = g - (self.gap_min + self.gap_hw * v)
        esc = np.where(~self.front, catch,
                       np.where(room <= 0.0, -math.inf,
                                np.where(v <= v_tv, catch, -_sq(v - v_tv) / (2.0 * room))))
        a_x = np.where(self.rear & (esc > a_x), esc, a_x)
        remaining = self.lane_rem - travelled
        v_end = np.sqrt(2.0 * self.le_decel * _pymax(remaining - self.le_margin, 0.0))
        a_end = (v_end - v) / dt
        a_x = np.where((remaining != math.inf) & (a_end < a_x), a_end, a_x)
        a_merge = (_pymax(self.v_merge - self.v_thr, 0.0) - v) / dt
        a_x = np.where(self.merge & (a_merge < a_x), a_merge, a_x)
        a_sig = (np.sqrt(2.0 * self.sig_decel * _pymax(self.sig_d - travelled - self.sig_margin, 0.0)) - v) / dt
        a_x = np.where(self.sig_stop & (a_sig < a_x), a_sig, a_x)
        a_cross = (np.sqrt(2.0 * self.cross_decel * _pymax(self.cross_gap - travelled - self.cross_margin, 0.0))
                   - v) / dt
        return np.where(self.cross_stop & (a_cross < a_x), a_cross, a_x)

    def pi_step(self, a_x: np.ndarray, v: np.ndarray, live: np.ndarray) -> np.ndarray:
        """``LongitudinalController.step(a_x, v, h)`` per vehicle, m/s^2; the state changes
        where ``live`` only."""
        h, md, ma = self.h, self.max_decel, self.max_accel
        a_ff = _pymin(_pymax(a_x, -md), ma)
        reach = _pymax(ma, md) / self.kp
        v_ref = self.v_ref + a_ff * h
        v_ref = _pymax(_pymin(_pymax(v_ref, v - reach), v + reach), 0.0)
        error = v_ref - v
        integral = _pymin(_pymax(self.integral + error * h, -self.i_lim), self.i_lim)
        derivative = (error - self.prev_error) / h
        u = a_ff + self.kp * error + self.ki * integral + self.kd * derivative
        u = _pymin(_pymax(u, -md), ma)
        jerk = self.jerk * h
        u = _pymin(_pymax(u, self.accel - jerk), self.accel + jerk)
        self.v_ref = np.where(live, v_ref, self.v_ref)
        self.integral = np.where(live, integral, self.integral)
        self.prev_error = np.where(live, error, self.prev_error)
        self.accel = np.where(live, u, self.accel)
        return u


def integrate(items: Sequence[tuple[Any, Any]]) -> list[float]:
    """The speed at the end of the step, m/s, of each (``SILController``, ``SubSteps``) pair:
    ``SILController._substeps`` for all at once; each controller's PI state (``lon``) is left
    as its own loop leaves it."""
    out = [float(s.v_mps) for _, s in items]
    rows = [i for i, (_, s) in enumerate(items) if s.n > 0]
    if not rows:
        return out
    sel = [items[i] for i in rows]
    f = _Fleet(sel)
    v, gap, travelled = f.v.copy(), f.gap.copy(), np.zeros(len(sel))
    a_x = f.a_x.copy()
    live = np.ones(len(sel), dtype=bool)
    with np.errstate(all="ignore"):
        for k in range(int(f.n.max())):
            live &= k < f.n
            if not live.any():
                break
            if k:
                a_new = f.acceleration(v, np.where(f.front, gap, f.g_view), travelled)
                a_x = np.where(live & f.has_ctx, a_new, a_x)
            a = f.pi_step(a_x, v, live)
            moving = live
            if k == 0:
                steady = live & (f.n > 1) & (((np.abs(a) < _STEADY_MPS2) & (np.abs(a_x) < _STEADY_MPS2))
                                             | ((v <= 0.0) & (a <= 0.0) & (a_x <= 0.0)))
                v = np.where(steady, _pymax(v + a * f.dt, 0.0), v)
                live = live & ~steady
                moving = live
            v = np.where(moving, _pymax(v + a * f.h, 0.0), v)
            gap = np.where(moving, gap + (f.v_front - v) * f.h, gap)
            travelled = np.where(moving, travelled + v * f.h, travelled)
    for j, (ctl, _) in enumerate(sel):
        lon = ctl.lon
        lon.v_ref, lon.integral = float(f.v_ref[j]), float(f.integral[j])
        lon.prev_error, lon.accel = float(f.prev_error[j]), float(f.accel[j])
        out[rows[j]] = float(v[j])
    return out
