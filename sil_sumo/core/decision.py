"""The ``Policy`` interface every driving policy implements (SIL, neural baselines, references).

Each step the simulation hands the policy the AV's ``Perception`` (sil_sumo.core.perception) and the
policy returns a ``Decision``: a lane action and a longitudinal acceleration command. Controllers
(sil_sumo.sim.controllers) turn the decision into motion; the policy never touches SUMO.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

from sil_sumo.core.params import LongitudinalParams
from sil_sumo.core.perception import Perception

#: Lane actions: lane keeping, left lane change, right lane change (paper §3).
LK, LLC, RLC = "LK", "LLC", "RLC"
LANE_ACTIONS: tuple[str, ...] = (LK, LLC, RLC)
#: Lane offset of each lane action: the target lane is the current one + this (LLC = +1 = left).
LANE_OFFSET: dict[str, int] = {LK: 0, LLC: 1, RLC: -1}

#: Longitudinal phases (paper Eq. 'accelerations'). 'match' is ours: the default when no phase
#: rule fires (e.g. a leader closer than C but not slower by more than eta_v, which none of
#: h8-h10 covers): match the leader's speed, never accelerating while closer than C.
CATCH_UP, FOLLOW_UP, BRAKE, MATCH = "catch-up", "follow-up", "brake", "match"
PHASES: tuple[str, ...] = (CATCH_UP, FOLLOW_UP, BRAKE, MATCH)


@dataclass
class Decision:
    """What a policy wants this step."""

    #: One of LANE_ACTIONS.
    lane_action: str
    #: One of PHASES.
    phase: str
    #: Commanded longitudinal acceleration a_x from the phase equation, m/s^2 (before bounds).
    accel_mps2: float
    #: Abort the lane change in progress and return to its origin lane (e.g. it became fatal).
    abort: bool = False
    #: The lane change is forced by the road (the AV's lane ends): the lane-change cooldown,
    #: which only keeps discretionary changes from flip-flopping, does not delay it.
    mandatory: bool = False
    #: Policy-specific explanation (structured); the SIL policy fills it with the fired rules.
    explanation: Any = None
    #: Extra per-step data the policy wants logged (e.g. class probabilities).
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class EgoState:
    """What a policy may know about the AV itself besides its perception."""

    speed_mps: float
    lane_index: int            #: lane the AV's centre is in (0 = rightmost)
    n_lanes: int               #: lanes of the AV's carriageway here
    changing_lanes: bool       #: a lane change is in progress (held until it completes)
    origin_lane: int           #: lane the change started from (== lane_index when not changing)
    target_lane: int           #: lane the AV is steering to
    lateral_offset_m: float    #: AV centre minus its current lane centre (+ = left), m
    time_s: float              #: simulation time, s


class Policy(ABC):
    """A driving policy: perception in, decision out. Stateless across episodes after ``reset``."""

    #: Short name used on the CLI (``--policy NAME``) and in result rows.
    name: str = "policy"
    #: True when SUMO's own models drive the AV (the 'idm' reference): no decisions are asked.
    sumo_driven: bool = False
    #: The longitudinal parameters the policy plans with (V_d, bounds, step), or None for a policy
    #: without them (``set_longitudinal``).
    lon: LongitudinalParams | None = None

    def reset(self, seed: int) -> None:
        """Start a new episode; every random source of the policy is seeded from ``seed``."""

    def set_longitudinal(self, params: LongitudinalParams) -> None:
        """Plan with ``params`` from this step on: the paper protocol's V_d, the lane's maximum,
        changes with the lane (``Episode.observe``). A policy without ``lon`` ignores it."""
        if self.lon is not None:
            self.lon = params

    @abstractmethod
    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        """Choose the lane action and the longitudinal acceleration for this step."""
