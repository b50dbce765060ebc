"""``SILFleet``: SIL drives any set of vehicles of a running study, one call per step.

Which vehicles: every vehicle of the given vTypes, a seeded penetration rate (a vehicle is
SIL-driven when a hash of (seed, id) falls below ``fraction``: the same vehicles whatever the
departure order), or both (a penetration rate within the vTypes). Vehicles are taken over in
the step they depart and let go on the step SUMO lists them as arrived, teleported or
collided (``StepEvents``, read once per step for the whole fleet). One rule base and one
parameter set serve every vehicle. With ``subscriptions`` (the default) each vehicle's own
values and its follower are libsumo variable subscriptions, read for the whole fleet with one
``getAllSubscriptionResults`` per step; ``context`` adds a context subscription per vehicle
(lanes filter: its lane and the adjacent ones) for the neighbours' speeds and lateral
positions, one ``getAllContextSubscriptionResults`` per step. Both give the same values as
the getters (``tests/plugin/test_plugin_studies.py`` compares the decisions step by step); what each costs is
measured in ``results/plugin.md``. With ``vectorised`` (the default) the perception and the PI sub-steps of
all vehicles run in one pass each (``perceive_fleet``, ``sil_sumo.plugin.substeps``) between
each controller's ``sense``, ``decide_step`` and ``finish_step``: the same records and speeds
as each controller's own ``step``, bit for bit (``tests/plugin/test_fleet_vectorised.py``).
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.perception import perceive_fleet
from sil_sumo.plugin.controller import (
    DRIVING,
    ControlStep,
    Sensed,
    SILController,
    StepEvents,
    collision_ends_vehicles,
)
from sil_sumo.plugin.params import ControllerParams
from sil_sumo.plugin.substeps import integrate
from sil_sumo.policies.sil import DEFAULT_RULES, RuleBase
from sil_sumo.sim.session import traci_errors

__all__ = ["SILFleet", "FleetSelection"]

#: Placeholder of a vehicle whose step ``SILFleet.step`` completes after the sub-steps.
_NOT_YET = ControlStep(DRIVING, math.nan)


@dataclass(frozen=True)
class FleetSelection:
    """Which departing vehicles SIL drives: ``vtypes`` (empty: any), ``fraction`` of them
    (1.0: all) chosen by a hash of ``seed`` and the id, and ``ids`` always."""

    vtypes: frozenset[str] = frozenset()
    fraction: float = 1.0
    seed: int = 0
    ids: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise SilSumoError(f"fleet fraction: {self.fraction:g} is not within [0, 1]")

    def chosen(self, vehicle_id: str, vtype: str) -> bool:
        if vehicle_id in self.ids:
            return True
        if self.vtypes and vtype not in self.vtypes:
            return False
        if self.fraction >= 1.0:
            return bool(self.vtypes) or not self.ids
        digest = hashlib.sha256(f"{self.seed}:{vehicle_id}".encode()).digest()
        return int.from_bytes(digest[:8], "big") / 2.0 ** 64 < self.fraction


@dataclass
class SILFleet:
    """Drives every vehicle ``selection`` chooses; call ``step()`` once after each
    ``simulationStep``. ``finished`` keeps each let-go vehicle's last ``ControlStep`` and its
    controller's counters.

    Fields: ``conn`` (libsumo or a traci connection), ``selection`` (``FleetSelection``: which
    vehicle ids or types to drive), ``rules`` and ``params`` (as for ``SILController``; one
    ``RuleBase`` is shared by every controller)."""

    conn: Any
    selection: FleetSelection
    rules: str | Path | RuleBase | None = None
    params: Any = None
    controllers: dict[str, SILController] = field(default_factory=dict)
    finished: dict[str, ControlStep] = field(default_factory=dict)
    retired: dict[str, SILController] = field(default_factory=dict)
    #: Read each vehicle's own values through variable subscriptions (else getters).
    subscriptions: bool = True
    #: Read the neighbours' speeds and lateral positions through context subscriptions.
    context: bool = False
    #: Perceive and integrate the PI sub-steps of all vehicles in one pass each
    #: (``perceive_fleet``, ``sil_sumo.plugin.substeps``; the same steps), else each vehicle's own ``step``.
    vectorised: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.rules, RuleBase):
            self.rules = RuleBase.load(self.rules or DEFAULT_RULES)
        if self.params is None:
            # One parameter object for every controller: their per-step copies are shared.
            self.params = ControllerParams()
        self._collision_ends = collision_ends_vehicles(self.conn)
        # Vehicles already in the network when the fleet starts are candidates too.
        self._adopt(self.conn.vehicle.getIDList())

    def _adopt(self, ids: Iterable[str]) -> None:
        v = self.conn.vehicle
        for vid in ids:
            if vid in self.controllers or vid in self.finished:
                continue
            if self.selection.chosen(vid, v.getTypeID(vid)):
                ctl = self.controllers[vid] = SILController(self.conn, vid, rules=self.rules, params=self.params)
                if self.subscriptions:
                    ctl.sensor.subscribe(self.context)

    def step(self) -> list[ControlStep]:
        """Take over the vehicles that departed, drive every controlled vehicle once, let go
        of those that ended; the ``ControlStep`` of each vehicle driven or ended this step."""
        events = StepEvents.read(self.conn, self._collision_ends)
        self._adopt(self.conn.simulation.getDepartedIDList())
        v = self.conn.vehicle
        states = v.getAllSubscriptionResults() if self.subscriptions else {}
        contexts = v.getAllContextSubscriptionResults() if self.subscriptions and self.context else {}
        out: list[ControlStep] = []
        sensed: list[tuple[int, SILController, Sensed]] = []
        for vid in list(self.controllers):
            ctl = self.controllers[vid]
            if not self.vectorised:
                st = ctl.step(events, states.get(vid), contexts.get(vid))
            else:
                got = ctl.sense(events, states.get(vid), contexts.get(vid))
                if isinstance(got, Sensed):
                    sensed.append((len(out), ctl, got))
                    out.append(_NOT_YET)
                    continue
                st = got
            out.append(st)
            if st.terminal:
                self.finished[vid] = st
                self.retired[vid] = self.controllers.pop(vid)
        if sensed:
            perceptions = perceive_fleet([x.surroundings.ego for _, _, x in sensed],
                                         [x.neighbours for _, _, x in sensed],
                                         [x.perception_params for _, _, x in sensed])
            pending = [(slot, ctl, ctl.decide_step(x, p))
                       for (slot, ctl, x), p in zip(sensed, perceptions, strict=True)]
            speeds = integrate([(ctl, begun.substeps) for _, ctl, begun in pending])
            for (slot, ctl, begun), v_mps in zip(pending, speeds, strict=True):
                out[slot] = ctl.finish_step(begun, v_mps)
        return out

    def release(self) -> None:
        """Hand every controlled vehicle back to SUMO's own models."""
        for ctl in self.controllers.values():
            ctl.release()
            if self.subscriptions and ctl.status == DRIVING:
                try:
                    ctl.sensor.unsubscribe(self.context)
                except traci_errors(self.conn):
                    pass
