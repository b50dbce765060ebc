"""``--policy authors``: the hand-written decision logic of the authors' evaluation loop.

Written by us from the issue's description of their loop and from the paper, not from their code.
Each step (C = the safe distance of perception; under ``--protocol paper`` 15 px = 4.62 m):

* **left change** only when the leader (``front`` sector) is closer than C + 5 px (bumper gap)
  and the left is safe;
* **right change** only when, in addition, the AV is slower than 100 px/s and the right is
  safe (the left is tried first);
* a side is **safe** (our reading of the paper's fatal and risky rules h1-h4): its lane exists,
  nobody is alongside, and the nearest vehicle ahead and behind in it (if any) is farther than C;
* **speed**: the paper's phase equation (``policies.longitudinal``: catch-up to V_d, follow-up,
  brake, chosen as in ``reference.paper_phase``), with V_d = the lane's maximum (120 / 110 /
  100 px/s, set by the paper protocol), and the commanded speed v + a_x dt clamped to
  [20, 120] px/s.
"""
from __future__ import annotations

from typing import Any

from sil_sumo.core.decision import LK, LLC, RLC, Decision, EgoState, Policy
from sil_sumo.core.params import LongitudinalParams, PaperProtocolParams, PerceptionParams
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import SECTORS
from sil_sumo.policies.longitudinal import phase_acceleration
from sil_sumo.policies.reference import paper_phase

_S = {name: i for i, name in enumerate(SECTORS)}
#: (alongside, ahead, behind) sectors of each side.
SIDES = {LLC: ("left", "frontLeft", "backLeft"), RLC: ("right", "frontRight", "backRight")}


class AuthorsPolicy(Policy):
    """The authors' loop's own decision logic (module docstring)."""

    name = "authors"

    def __init__(self, perception_params: PerceptionParams, longitudinal: LongitudinalParams,
                 paper: PaperProtocolParams = PaperProtocolParams()) -> None:
        self.pp = perception_params
        self.lon = longitudinal
        self.paper = paper

    def side_safe(self, perception: Perception, action: str, valid: bool) -> bool:
        """The lane on ``action``'s side exists, nobody is alongside, and its nearest vehicles
        ahead and behind (if any) are farther than C (bumper gap)."""
        along, ahead, behind = (_S[s] for s in SIDES[action])
        if not valid or perception.present[along]:
            return False
        c = self.pp.safe_distance_m
        return all(not perception.present[k] or perception.gap_m[k] > c for k in (ahead, behind))

    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        p = self.paper
        front = _S["front"]
        close = bool(perception.present[front]) and perception.gap_m[front] < (
            self.pp.safe_distance_m + p.x_m(p.authors_change_margin_px))
        action = LK
        if close:
            if self.side_safe(perception, LLC, perception["left_isValid"]):
                action = LLC
            elif (ego.speed_mps < p.x_m(p.authors_right_below_px_s)
                  and self.side_safe(perception, RLC, perception["right_isValid"])):
                action = RLC
        phase = paper_phase(perception, self.pp)
        lon = self.lon
        a_x = phase_acceleration(phase, ego.speed_mps, float(perception.speed_mps[front]),
                                 float(perception.gap_m[front]), lon)
        v = min(max(ego.speed_mps + a_x * lon.dt_s, p.x_m(p.authors_speed_min_px_s)), p.x_m(p.authors_speed_max_px_s))
        return Decision(lane_action=action, phase=phase, accel_mps2=(v - ego.speed_mps) / lon.dt_s)

    @classmethod
    def from_scenario(cls, scenario: Any, **_: Any) -> "AuthorsPolicy":
        return cls(scenario.perception, scenario.longitudinal)


__all__ = ["AuthorsPolicy", "SIDES"]
