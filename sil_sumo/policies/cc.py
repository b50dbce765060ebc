"""``cc``: the "competent and careful" human driver of UN R157 (ALKS), Annex 4 Appendix 3.

The regulation's reference for preventable collisions: a case whose collision the CC driver
avoids is preventable (the suite's classification). It keeps its lane. Each step it looks for a
risk onset (``CCParams``):

- cut-in: a vehicle beside / ahead in an adjacent lane has moved towards the AV's lane by more
  than the wandering distance (0.375 m) since it was first seen;
- cut-out: the leader has moved away sideways by as much;
- deceleration: the leader decelerates harder than 5 m/s^2 (or, ours, its time to collision
  drops below the critical 2 s, or following it needs more than the comfortable deceleration:
  the leader's braking has become noticeable);

after the perception time (0.4 s) the reaction time runs (0.75 s, throttle released); then, as
soon as the situation is critical (cut-in: TTC < 2 s to that vehicle; cut-out / deceleration:
time headway < 2 s or TTC < 2 s to the vehicle ahead), braking rises at 0.774 g / 0.6 s to
0.774 g and holds until the hazard is beyond the minimum following distance (2 m + 2 s x v,
esmini's reading), or the AV stops. Outside a risk it cruises: towards V_d, following its leader by
relative speed at comfortable bounds (ours; the regulation's model only reacts). Its a_x goes
through the same controllers as every policy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, LK, Decision, EgoState, Policy
from sil_sumo.core.params import CCParams, LongitudinalParams
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import FRONT, SECTORS
from sil_sumo.core.predicates import SECTOR_INDEX as _S

#: Sectors a cut-in comes from, with the side (+1 = left of the AV).
CUT_IN_SECTORS: tuple[tuple[int, float], ...] = ((_S["frontLeft"], 1.0), (_S["left"], 1.0),
                                                  (_S["frontRight"], -1.0), (_S["right"], -1.0))
INACTIVE, PERCEIVE, WAIT_CRITICAL, REACT, BRAKING = "inactive", "perceive", "wait", "react", "braking"


@dataclass
class Risk:
    """The risk the CC driver is handling: kind, the vehicle it concerns, phase and timer."""

    kind: str            #: 'cut_in', 'cut_out', 'deceleration'
    vehicle: str
    phase: str
    since_s: float       #: when the current phase began, s


class CCPolicy(Policy):
    """The R157 competent and careful driver (module docstring)."""

    name = "cc"

    def __init__(self, longitudinal: LongitudinalParams, params: CCParams = CCParams()) -> None:
        self.lon = longitudinal
        self.p = params
        self.reset(0)

    def reset(self, seed: int) -> None:
        self.risk: Risk | None = None
        self.first_dy: dict[str, float] = {}     #: lateral offset of each vehicle when first seen, m
        self.ignored: set[str] = set()           #: vehicles whose risk was judged not critical
        self.prev_t = math.nan
        self.prev_lead: tuple[str, float] | None = None
        self.lead_decel = 0.0
        self.a_cmd = 0.0

    # --- helpers ----------------------------------------------------------------------------
    def _vid(self, perc: Perception, k: int) -> str | None:
        i = int(perc.index[k])
        if i < 0:
            return None
        return perc.ids[i] if perc.ids else f"#{i}"

    def _front(self, perc: Perception) -> tuple[str | None, float, float]:
        """(id, gap m, speed m/s) of the leader, or (None, inf, nan)."""
        if not perc.present[FRONT]:
            return None, math.inf, math.nan
        return self._vid(perc, FRONT), float(perc.gap_m[FRONT]), float(perc.speed_mps[FRONT])

    def _sector_of(self, perc: Perception, vid: str) -> int:
        for k in range(len(SECTORS)):
            if perc.present[k] and self._vid(perc, k) == vid:
                return k
        return -1

    def _onset(self, perc: Perception, v: float) -> Risk | None:
        """A new risk onset this step (module docstring), or None."""
        p = self.p
        for k, side in CUT_IN_SECTORS:
            vid = self._vid(perc, k)
            if vid is None or vid in self.ignored:
                continue
            dy = float(perc.dy_m[k])
            dy0 = self.first_dy.setdefault(vid, dy)
            if side * (dy0 - dy) > p.wandering_m:     # moved towards the AV's lane
                return Risk("cut_in", vid, PERCEIVE, math.nan)
        lead, gap, v_l = self._front(perc)
        if lead is not None and lead not in self.ignored:
            dy = float(perc.dy_m[FRONT])
            dy0 = self.first_dy.setdefault(lead, dy)
            if abs(dy - dy0) > p.wandering_m and abs(dy) > abs(dy0):
                return Risk("cut_out", lead, PERCEIVE, math.nan)
        if lead is not None and self._decelerating(perc, v):
            return Risk("deceleration", lead, PERCEIVE, math.nan)
        return None

    def _decelerating(self, perc: Perception, v: float) -> bool:
        """The leader decelerates harder than the onset, or (ours) its TTC is below critical."""
        p = self.p
        lead, gap, v_l = self._front(perc)
        if lead is None:
            return False
        closing = v - v_l
        ttc = gap / closing if closing > 1e-6 else math.inf
        return (self.lead_decel > p.lead_decel_onset_mps2 or (p.ttc_onset and ttc < p.critical_ttc_s)
                or (p.demand_onset and self._demand(perc, v) < -p.comfort_decel_mps2))

    def _critical(self, perc: Perception, v: float, risk: Risk) -> bool | None:
        """Whether ``risk`` is critical now (None: cannot tell yet, e.g. nothing revealed)."""
        p = self.p
        if risk.kind == "cut_in":
            k = self._sector_of(perc, risk.vehicle)
            if k < 0:
                return False
            gap, closing = float(perc.gap_m[k]), v - float(perc.speed_mps[k])
        else:
            lead, gap, v_l = self._front(perc)
            if lead is None or (risk.kind == "cut_out" and lead == risk.vehicle):
                return None           # the hazard behind the leader is not visible yet
            closing = v - v_l
        ttc = gap / closing if closing > 1e-6 else math.inf
        thw = gap / v if v > 0.1 else math.inf
        if risk.kind == "cut_in":
            return ttc < p.critical_ttc_s
        return thw < p.critical_thw_s or ttc < p.critical_ttc_s

    def _cruise(self, perc: Perception, ego: EgoState) -> float:
        """Comfortable cruising: ``_demand`` within the comfort bounds, m/s^2."""
        p = self.p
        return min(max(self._demand(perc, ego.speed_mps), -p.comfort_decel_mps2), p.comfort_accel_mps2)

    def _demand(self, perc: Perception, v: float) -> float:
        """What cruising asks for, unbounded: towards V_d, following the leader by relative
        speed (and gently back to the minimum following distance), stopping before the end of
        the lane, m/s^2."""
        p = self.p
        a = (self.lon.desired_speed_mps - v) / p.speed_time_constant_s
        lead, gap, v_l = self._front(perc)
        if lead is not None:
            d_min = p.min_gap_m + p.min_gap_time_s * v
            a = min(a, p.relative_speed_gain_per_s * (v_l - v) - p.gap_gain_per_s2 * max(d_min - gap, 0.0))
        rem = perc.lane_remaining_m - p.lane_end_stop_margin_m
        if math.isfinite(rem):
            stop = v * v / (2.0 * p.comfort_decel_mps2)
            if rem < stop + v * p.min_gap_time_s:
                a = min(a, -v * v / (2.0 * max(rem, 0.5)))
        return a

    # --- the step ---------------------------------------------------------------------------
    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        p, t, v = self.p, ego.time_s, ego.speed_mps
        dt = t - self.prev_t if math.isfinite(self.prev_t) else 0.0
        self.prev_t = t
        lead, gap, v_l = self._front(perception)
        if lead is not None and self.prev_lead is not None and self.prev_lead[0] == lead and dt > 0:
            self.lead_decel = (self.prev_lead[1] - v_l) / dt
        else:
            self.lead_decel = 0.0
        self.prev_lead = (lead, v_l) if lead is not None else None
        for k in range(len(SECTORS)):        # remember where every vehicle was first seen
            vid = self._vid(perception, k)
            if vid is not None and vid not in self.first_dy:
                self.first_dy[vid] = float(perception.dy_m[k])

        risk = self.risk
        if risk is None:
            risk = self._onset(perception, v)
            if risk is not None:
                risk.since_s = t
                self.risk = risk
        if risk is not None and risk.phase == PERCEIVE and t - risk.since_s >= p.perception_time_s - 1e-9:
            risk.phase, risk.since_s = REACT, t          # perceived: the reaction time runs
        if risk is not None and risk.phase == REACT and t - risk.since_s >= p.reaction_time_s - 1e-9:
            risk.phase, risk.since_s = WAIT_CRITICAL, t  # ready: brakes as soon as it is critical
        if risk is not None and risk.phase == WAIT_CRITICAL:
            crit = self._critical(perception, v, risk)
            if crit:
                risk.phase, risk.since_s = BRAKING, t
            elif risk.kind == "deceleration":
                if not self._decelerating(perception, v):
                    self.risk = risk = None         # the leader's braking is over, not critical
            elif crit is False or t - risk.since_s > 3.0:
                self.ignored.add(risk.vehicle)      # not critical: this vehicle is no risk
                self.risk = risk = None
        if risk is not None and risk.phase == BRAKING:
            if v < 0.1 or self._resolved(perception, v, risk):
                self.risk = risk = None

        phase = CATCH_UP
        if risk is None or risk.phase in (PERCEIVE, WAIT_CRITICAL):   # cruising, alert
            a = self._cruise(perception, ego)
            phase = FOLLOW_UP if lead is not None else CATCH_UP
        elif risk.phase == REACT:
            a = min(self.a_cmd, -p.release_decel_mps2)
            phase = BRAKE
        else:
            a = max(min(self.a_cmd, 0.0) - p.jerk_mps3 * dt, -p.max_decel_mps2)
            phase = BRAKE
        if v < 0.1 and a < 0 and risk is None and (lead is None or gap > p.min_gap_m):
            a = max(a, 0.0)
        self.a_cmd = a
        info = {"cc_risk": None if risk is None else f"{risk.kind}:{risk.vehicle}:{risk.phase}"}
        return Decision(lane_action=LK, phase=phase, accel_mps2=a, info=info)

    def _resolved(self, perc: Perception, v: float, risk: Risk) -> bool:
        """Braking ends when the hazard ahead is beyond the minimum following distance
        (min_gap_m + min_gap_time_s x v, esmini's reading), or nothing is ahead any more."""
        lead, gap, v_l = self._front(perc)
        if lead is None:
            k = self._sector_of(perc, risk.vehicle)
            if k < 0:
                return True
            gap = float(perc.gap_m[k])
        return gap > self.p.min_gap_m + self.p.min_gap_time_s * v
