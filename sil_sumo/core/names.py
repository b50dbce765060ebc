"""Canonical names, written out once: the AV's SUMO id, traffic modes, protocols and policies.

Everything that lists modes, protocols or policies (CLI choices, the experiment, the gym
environment, the registry) takes them from here.
"""
from __future__ import annotations

from enum import Enum

#: SUMO id of the autonomous vehicle (every other id is a recorded vehicle's).
AV_ID = "av"


class EndReason(str, Enum):
    """Why an episode ended: a row's ``end_reason``. A ``str`` (its value), so stored rows and
    comparisons with their text are unchanged; rows store the plain value."""

    COLLISION = "collision"          #: the AV's box overlapped another's (the collision of record)
    OFF_ROAD = "off_road"            #: the AV's centre left every lane
    TRACK_LENGTH = "track_length"    #: it drove the track length L: the mission is done
    TIME_LIMIT = "time_limit"        #: the episode's time limit passed
    DATA_END = "data_end"            #: the recording ended first (not a failed mission)
    NO_REENTRY = "no_reentry"        #: the treadmill found no place to re-enter the AV
    STOPPED = "stopped"              #: the caller finished the episode before any of the above

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


#: Ends in which the AV failed its mission (it collided or left the road).
FAILURE_ENDS: frozenset[EndReason] = frozenset({EndReason.COLLISION, EndReason.OFF_ROAD})


#: Traffic modes (docs/traffic_data.md): exact replay, SUMO-driven reactive traffic, and replay
#: handed over to SUMO near the AV.
TRAFFIC_MODES: tuple[str, ...] = ("replay", "reactive", "hybrid")
#: The mode of a scenario-suite case's row: scripted actors among SUMO-driven background traffic.
SCRIPTED_MODE = "scripted"
#: Every mode a stored row may carry.
ROW_MODES: tuple[str, ...] = TRAFFIC_MODES + (SCRIPTED_MODE,)

#: Evaluation protocols (docs/protocols.md): 'strict' (ours, the default) or 'paper' (the authors' loop).
PROTOCOLS: tuple[str, ...] = ("strict", "paper")

#: The paper protocol's R2L lateral sign: 'fixed' (the default: R2L lane
#: changes converge as L2R ones do) or 'as-coded' (the authors' code: R2L lane changes diverge).
PAPER_R2L_SIGNS: tuple[str, ...] = ("fixed", "as-coded")

#: Neural imitation baselines; each needs a trained checkpoint (``python -m sil_sumo train``).
NEURAL_POLICIES: tuple[str, ...] = ("dnnil", "bcmdn", "gail")

#: Every policy name ``--policy`` accepts: references, SIL, the neural baselines, the authors'
#: loop's own hand-written logic ('authors', docs/protocols.md point 8) and ``cc``, the UN R157
#: reference driver (the suite's judge of preventable collisions).
POLICY_NAMES: tuple[str, ...] = ("keep", "idm", "sil") + NEURAL_POLICIES + ("authors", "cc")

#: The policies of the paper's comparison (Table of results).
PAPER_POLICIES: tuple[str, ...] = ("sil",) + NEURAL_POLICIES
