"""Reference policies that stay as baselines: ``keep`` and ``idm``.

``keep``: lane keeping with the paper's longitudinal phases chosen by the conditions of the
paper's Eq. 'accelerations' (front empty -> catch-up; front gap > C -> follow-up; gap <= C and
the leader slower -> brake; otherwise match the leader, see ``phase_acceleration``). The neural baselines reuse ``paper_phase`` for
their rule-based velocity control, as in the paper.
``idm``: SUMO's own IDM car-following and LC2013 lane changing drive the AV.
"""
from __future__ import annotations

from typing import Any

from sil_sumo.core.decision import BRAKE, CATCH_UP, FOLLOW_UP, LK, MATCH, Decision, EgoState, Policy
from sil_sumo.core.params import LongitudinalParams, PerceptionParams
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import FRONT
from sil_sumo.policies.longitudinal import phase_acceleration


def paper_phase(perception: Perception, perception_params: PerceptionParams) -> str:
    """The longitudinal phase whose condition in the paper's Eq. 'accelerations' holds."""
    if not perception.present[FRONT]:
        return CATCH_UP
    if perception.gap_m[FRONT] > perception_params.safe_distance_m:
        return FOLLOW_UP
    if perception.rel_speed_mps[FRONT] < -perception_params.velocity_threshold_mps:
        return BRAKE
    return MATCH


def phase_decision(lane_action: str, phase: str, perception: Perception, ego: EgoState,
                   lon: LongitudinalParams, **kw: Any) -> Decision:
    """A decision with a_x computed from ``phase`` by the paper's equation."""
    a_x = phase_acceleration(phase, ego.speed_mps, float(perception.speed_mps[FRONT]),
                             float(perception.gap_m[FRONT]), lon)
    return Decision(lane_action=lane_action, phase=phase, accel_mps2=a_x, **kw)


class KeepPolicy(Policy):
    """Lane keeping with the paper's three acceleration phases."""

    name = "keep"

    def __init__(self, perception_params: PerceptionParams, longitudinal: LongitudinalParams) -> None:
        self.pp = perception_params
        self.lon = longitudinal

    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        return phase_decision(LK, paper_phase(perception, self.pp), perception, ego, self.lon)


class IdmPolicy(Policy):
    """SUMO's IDM + LC2013 drive the AV; the simulation asks it for no decisions."""

    name = "idm"
    sumo_driven = True

    def decide(self, perception: Perception, ego: EgoState) -> Decision:  # pragma: no cover - never asked
        raise RuntimeError("the idm policy is driven by SUMO itself")
