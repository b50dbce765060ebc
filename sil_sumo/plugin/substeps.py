"""The PI sub-steps of every vehicle of a ``SILFleet`` in one pass over arrays.

``SILController._substeps`` integrates one vehicle's step in ``substep_s`` sub-steps: the
paper's PI (``sil_sumo.sim.controllers.LongitudinalController.step``) and the decision's a_x
re-evaluated at the predicted speed, gap and distance travelled (``SILPolicy.acceleration``,
its phase equation ``phase_acceleration`` and fallbacks). ``integrate`` does the same for all
vehicles at once, sub-step by sub-step, with numpy arrays over the vehicles: the same float
operations in the same order, so the result is the per-vehicle loop's to the bit
(``tests/plugin/test_fleet_vectorised.py`` compares them step by step in SUMO studies). Three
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
from sil_sumo.plugin.controller import _STEADY_MPS2
from sil_sumo.policies.longitudinal import MIN_DISTANCE_M

__all__ = ["integrate"]

#: Phase -> code of the arrays (an unknown phase is the scalar path's ValueError).
_PHASE = {CATCH_UP: 0, FOLLOW_UP: 1, BRAKE: 2, MATCH: 3}


def _pymax(a: Any, b: Any) -> np.ndarray:
    """Python's ``max(a, b)`` elementwise: ``b`` only where ``b > a``."""
    return np.where(b > a, b, a)


def _pymin(a: Any, b: Any) -> np.ndarray:
    """Python's ``min(a, b)`` elementwise: ``b`` only where ``b < a``."""
    return np.where(b < a, b, a)


def _sq(x: np.ndarray) -> np.ndarray:
    """Python's ``x ** 2`` of a float (C ``pow``), elementwise."""
    return np.float_power(x, 2.0)


#: The columns of ``_row``, in order: the sub-steps' start (``SubSteps``), the view's values
#: the a_x re-evaluation reads, the decision's ``AccelContext``, the policy's parameters of this
#: step (``SILPolicy.lon``, ``.pp``, ``.lane_end``), the PI's parameters and state
#: (``LongitudinalController``).
_COLUMNS = ("n", "h", "dt", "v", "a_x", "front", "gap", "v_front", "has_ctx", "g_view", "v_tv", "lane_rem",
            "sig_d", "cross_gap", "phase", "rear", "merge", "v_merge", "sig_stop", "cross_stop",
            "v_d", "dt_pol", "crit", "t_rec", "gap_min", "gap_hw", "v_thr", "sig_margin", "sig_decel",
            "cross_margin", "cross_decel", "le_decel", "le_margin",
            "max_accel", "max_decel", "kp", "ki", "kd", "i_lim", "jerk",
            "v_ref", "integral", "prev_error", "accel")
#: Columns read as flags.
_FLAGS = ("front", "has_ctx", "rear", "merge", "sig_stop", "cross_stop")


def _row(ctl: Any, s: Any) -> tuple[float, ...]:
    """One vehicle's values in ``_COLUMNS`` order (floats; flags 0/1, the phase as its code)."""
    view, ctx, lon, pol = s.view, s.ctx, ctl.lon, ctl.policy
    pl, pp, le, pi = pol.lon, pol.pp, pol.lane_end, lon.p
    k = ctx.merge_sector if ctx is not None else -1
    return (s.n, s.h_s, ctl.dt_s, s.v_mps, s.a_x_mps2, s.front, s.gap_m, s.v_front_mps, ctx is not None,
            view.gap_m[FRONT], view.speed_mps[FRONT], view.lane_remaining_m, view.signal_distance_m,
            view.crossing_gap_m, _PHASE[ctx.phase] if ctx is not None else 0,
            ctx is not None and ctx.rear_threat, k >= 0, view.speed_mps[k] if k >= 0 else 0.0,
            ctx is not None and ctx.signal_stop, ctx is not None and ctx.crossing_stop,
            pl.desired_speed_mps, pl.dt_s, pl.critical_distance_m, pl.gap_recovery_time_s,
            pp.gap_min_m, pp.gap_headway_s, pp.velocity_threshold_mps, pp.signal_stop_margin_m,
            pp.signal_decel_mps2, pp.crossing_stop_margin_m, pp.crossing_decel_mps2,
            le.decel_mps2, le.stop_margin_m,
            pi.max_accel_mps2, pi.max_decel_mps2, pi.kp, pi.ki, pi.kd, pi.integral_limit_mps, pi.max_jerk_mps3,
            lon.v_ref, lon.integral, lon.prev_error, lon.accel)


class _Fleet:
    """One array per column of ``_COLUMNS`` over the vehicles still integrating, with the
    sub-steps' running values (``gap``, ``travelled``, ``a_x``) and ``idx``, each row's position
    in the vehicles ``integrate`` was given."""

    n: np.ndarray
    h: np.ndarray
    dt: np.ndarray
    v: np.ndarray
    a_x: np.ndarray
    front: np.ndarray
    gap: np.ndarray
    v_front: np.ndarray
    has_ctx: np.ndarray
    g_view: np.ndarray
    v_tv: np.ndarray
    lane_rem: np.ndarray
    sig_d: np.ndarray
    cross_gap: np.ndarray
    phase: np.ndarray
    rear: np.ndarray
    merge: np.ndarray
    v_merge: np.ndarray
    sig_stop: np.ndarray
    cross_stop: np.ndarray
    v_d: np.ndarray
    dt_pol: np.ndarray
    crit: np.ndarray
    t_rec: np.ndarray
    gap_min: np.ndarray
    gap_hw: np.ndarray
    v_thr: np.ndarray
    sig_margin: np.ndarray
    sig_decel: np.ndarray
    cross_margin: np.ndarray
    cross_decel: np.ndarray
    le_decel: np.ndarray
    le_margin: np.ndarray
    max_accel: np.ndarray
    max_decel: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    i_lim: np.ndarray
    jerk: np.ndarray
    v_ref: np.ndarray
    integral: np.ndarray
    prev_error: np.ndarray
    accel: np.ndarray
    travelled: np.ndarray
    idx: np.ndarray

    @classmethod
    def of(cls, items: Sequence[tuple[Any, Any]]) -> "_Fleet":
        """The arrays of ``items`` ((controller, SubSteps) pairs)."""
        table = np.array([_row(c, s) for c, s in items], dtype=float).T
        f = cls()
        for name, col in zip(_COLUMNS, table, strict=True):
            setattr(f, name, np.ascontiguousarray(col))
        for name in _FLAGS:
            setattr(f, name, getattr(f, name) != 0.0)
        f.n = f.n.astype(np.intp)
        f.phase = f.phase.astype(np.intp)
        f.travelled = np.zeros(len(items))
        f.idx = np.arange(len(items))
        f._branches()
        return f

    def take(self, keep: np.ndarray) -> "_Fleet":
        """The rows where ``keep`` holds."""
        f = _Fleet()
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray):
                setattr(f, name, value[keep])
        f._branches()
        return f

    def _branches(self) -> None:
        """Which phases and fallbacks occur among the rows (the others are not computed)."""
        self.phases = tuple(int(p) for p in np.unique(self.phase))
        self.any_rear, self.any_merge = bool(self.rear.any()), bool(self.merge.any())
        self.any_sig, self.any_cross = bool(self.sig_stop.any()), bool(self.cross_stop.any())
        self.any_lane_end = bool((self.lane_rem != math.inf).any())

    def acceleration(self, v: np.ndarray, gap: np.ndarray, travelled: np.ndarray) -> np.ndarray:
        """``SILPolicy.acceleration(view, v, ctx, gap, travelled)[0]`` per row, m/s^2."""
        g, v_tv, crit, dt = gap, self.v_tv, self.crit, self.dt_pol
        catch = (self.v_d - v) / dt
        by_phase = {}
        if 0 in self.phases:
            by_phase[0] = catch
        if len(self.phases) > len(by_phase):
            sq_tv, sq_v = _sq(v_tv), _sq(v)
            finite = np.isfinite(v_tv)
            if 1 in self.phases:
                by_phase[1] = np.where(finite, (sq_tv - sq_v) / (2.0 * _pymax(g - crit, MIN_DISTANCE_M)), 0.0)
            if 2 in self.phases:
                by_phase[2] = -sq_v / (2.0 * _pymax(g, MIN_DISTANCE_M))
            if 3 in self.phases:
                t = self.t_rec
                recover = (2.0 * (v_tv - v) - (crit - g) / t) / t
                near = _pymin((sq_tv - sq_v) / (2.0 * _pymax(g, MIN_DISTANCE_M)), recover)
                by_phase[3] = np.where(~finite, catch,
                                       np.where(g > crit, (sq_tv - sq_v) / (2.0 * (g - crit)), near))
        a_x = by_phase[self.phases[0]] if len(self.phases) == 1 else \
            np.choose(self.phase, [by_phase.get(p, catch) for p in range(4)])
        if self.any_rear:
            # Rear-threat fallback (``SILPolicy._escape_acceleration``).
            room = g - (self.gap_min + self.gap_hw * v)
            esc = np.where(~self.front, catch,
                           np.where(room <= 0.0, -math.inf,
                                    np.where(v <= v_tv, catch, -_sq(v - v_tv) / (2.0 * room))))
            a_x = np.where(self.rear & (esc > a_x), esc, a_x)
        if self.any_lane_end:
            remaining = self.lane_rem - travelled
            v_end = np.sqrt(2.0 * self.le_decel * _pymax(remaining - self.le_margin, 0.0))
            a_end = (v_end - v) / dt
            a_x = np.where((remaining != math.inf) & (a_end < a_x), a_end, a_x)
        if self.any_merge:
            a_merge = (_pymax(self.v_merge - self.v_thr, 0.0) - v) / dt
            a_x = np.where(self.merge & (a_merge < a_x), a_merge, a_x)
        if self.any_sig:
            a_sig = (np.sqrt(2.0 * self.sig_decel * _pymax(self.sig_d - travelled - self.sig_margin, 0.0)) - v) / dt
            a_x = np.where(self.sig_stop & (a_sig < a_x), a_sig, a_x)
        if self.any_cross:
            a_cross = (np.sqrt(2.0 * self.cross_decel
                               * _pymax(self.cross_gap - travelled - self.cross_margin, 0.0)) - v) / dt
            a_x = np.where(self.cross_stop & (a_cross < a_x), a_cross, a_x)
        return a_x

    def pi_step(self, a_x: np.ndarray) -> np.ndarray:
        """``LongitudinalController.step(a_x, v, h)`` per row, m/s^2 (the PI state updated)."""
        h, md, ma, v = self.h, self.max_decel, self.max_accel, self.v
        a_ff = _pymin(_pymax(a_x, -md), ma)
        reach = _pymax(ma, md) / self.kp
        v_ref = self.v_ref + a_ff * h
        self.v_ref = _pymax(_pymin(_pymax(v_ref, v - reach), v + reach), 0.0)
        error = self.v_ref - v
        self.integral = _pymin(_pymax(self.integral + error * h, -self.i_lim), self.i_lim)
        derivative = (error - self.prev_error) / h
        self.prev_error = error
        u = a_ff + self.kp * error + self.ki * self.integral + self.kd * derivative
        u = _pymin(_pymax(u, -md), ma)
        jerk = self.jerk * h
        self.accel = _pymin(_pymax(u, self.accel - jerk), self.accel + jerk)
        return self.accel

    def store(self, out: dict[str, np.ndarray]) -> None:
        """Write the rows' speed and PI state into ``out`` (arrays over all vehicles) at ``idx``."""
        for name in ("v", "v_ref", "integral", "prev_error", "accel"):
            out[name][self.idx] = getattr(self, name)


def integrate(items: Sequence[tuple[Any, Any]]) -> list[float]:
    """The speed at the end of the step, m/s, of each (``SILController``, ``SubSteps``) pair:
    ``SILController._substeps`` for all at once; each controller's PI state (``lon``) is left
    as its own loop leaves it. Rows leave the arrays as their sub-steps end (the equilibrium
    exit of the first sub-step), and only the phases and fallbacks present are computed."""
    out = [float(s.v_mps) for _, s in items]
    rows = [i for i, (_, s) in enumerate(items) if s.n > 0]
    if not rows:
        return out
    sel = [items[i] for i in rows]
    f = _Fleet.of(sel)
    res = {name: getattr(f, name).copy() for name in ("v", "v_ref", "integral", "prev_error", "accel")}
    k = 0
    with np.errstate(all="ignore"):
        while len(f.idx):
            if k:
                ending = f.n <= k
                if ending.any():
                    f.store(res)
                    f = f.take(~ending)
                    if not len(f.idx):
                        break
                a_x = f.acceleration(f.v, np.where(f.front, f.gap, f.g_view), f.travelled)
                f.a_x = np.where(f.has_ctx, a_x, f.a_x)
            a = f.pi_step(f.a_x)
            if k == 0:
                # At equilibrium (``SILController._substeps``): one step of the PI's output.
                steady = (f.n > 1) & (((np.abs(a) < _STEADY_MPS2) & (np.abs(f.a_x) < _STEADY_MPS2))
                                      | ((f.v <= 0.0) & (a <= 0.0) & (f.a_x <= 0.0)))
                if steady.any():
                    f.v = np.where(steady, _pymax(f.v + a * f.dt, 0.0), f.v)
                    f.store(res)
                    f, a = f.take(~steady), a[~steady]
            f.v = _pymax(f.v + a * f.h, 0.0)
            f.gap = f.gap + (f.v_front - f.v) * f.h
            f.travelled = f.travelled + f.v * f.h
            k += 1
    f.store(res)
    for j, (ctl, _) in enumerate(sel):
        lon = ctl.lon
        lon.v_ref, lon.integral = float(res["v_ref"][j]), float(res["integral"][j])
        lon.prev_error, lon.accel = float(res["prev_error"][j]), float(res["accel"][j])
        out[rows[j]] = float(res["v"][j])
    return out
