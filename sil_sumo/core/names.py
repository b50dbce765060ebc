"""Canonical names, written out once: the AV's SUMO id, traffic modes, protocols and policies.

Everything that lists modes, protocols or policies (CLI choices, the experiment, the gym
environment, the registry) takes them from here.
"""
from __future__ import annotations

#: SUMO id of the autonomous vehicle (every other id is a recorded vehicle's).
AV_ID = "av"

#: Traffic modes (docs/traffic_data.md): exact replay, SUMO-driven reactive traffic, and replay
#: handed over to SUMO near the AV.
TRAFFIC_MODES: tuple[str, ...] = ("replay", "reactive", "hybrid")

#: Evaluation protocols (docs/protocols.md): 'strict' (ours, the default) or 'paper' (the authors' loop).
PROTOCOLS: tuple[str, ...] = ("strict", "paper")

#: Neural imitation baselines; each needs a trained checkpoint (``python -m sil_sumo train``).
NEURAL_POLICIES: tuple[str, ...] = ("dnnil", "bcmdn", "gail")

#: Every policy name ``--policy`` accepts: references, SIL, the neural baselines, and ``cc``,
#: the UN R157 reference driver (the suite's judge of preventable collisions).
POLICY_NAMES: tuple[str, ...] = ("keep", "idm", "sil") + NEURAL_POLICIES + ("cc",)

#: The policies of the paper's comparison (Table of results).
PAPER_POLICIES: tuple[str, ...] = ("sil",) + NEURAL_POLICIES
