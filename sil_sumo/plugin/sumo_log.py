"""SUMO's own per-vehicle counts read from its message log (``--message-log``): emergency
braking, emergency stops at red lights, teleports and collisions, as SUMO reported them (not
estimated by us). SUMO 1.28 writes one warning line per event and step, e.g.
``Warning: Vehicle 'ego' performs emergency braking on lane 'a_0' with decel=9.00, ...`` or
``... performs emergency stop at the end of lane 'B2C2_1' because of a red traffic light ...``.
"""
from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SumoCounts", "read_message_log", "LOG_OPTIONS"]

#: SUMO options that make it write every warning to ``path`` (they change nothing in the run).
def LOG_OPTIONS(path: str | Path) -> list[str]:  # noqa: N802 - reads as a constant at call sites
    """The options that make SUMO write its warnings to ``path``."""
    return ["--no-warnings", "false", "--message-log", str(path)]


_BRAKING = re.compile(r"Vehicle '([^']+)' performs emergency braking")
_RED = re.compile(r"Vehicle '([^']+)' performs emergency stop at the end of lane .* red traffic light")
#: Any other emergency stop SUMO forces (e.g. "because there is no connection to the next edge":
#: the vehicle reached a lane end in a lane its route cannot continue from).
_STOP = re.compile(r"Vehicle '([^']+)' performs emergency stop")
_TELEPORT = re.compile(r"Teleporting vehicle '([^']+)'")
_COLLISION = re.compile(r"[Vv]ehicle '([^']+)'; collision with vehicle '([^']+)'")


@dataclass
class SumoCounts:
    """Per-vehicle event counts from SUMO's warnings (vehicle id -> number of warning lines)."""

    emergency_braking: Counter = field(default_factory=Counter)
    red_light_stops: Counter = field(default_factory=Counter)
    other_emergency_stops: Counter = field(default_factory=Counter)
    teleports: Counter = field(default_factory=Counter)
    collisions: Counter = field(default_factory=Counter)

    def of(self, vehicle_id: str) -> dict[str, int]:
        """The counts of one vehicle (a collision counts for both vehicles)."""
        return {"sumo_emergency_braking": self.emergency_braking[vehicle_id],
                "sumo_red_light_emergency_stops": self.red_light_stops[vehicle_id],
                "sumo_other_emergency_stops": self.other_emergency_stops[vehicle_id],
                "sumo_teleports": self.teleports[vehicle_id],
                "sumo_collisions": self.collisions[vehicle_id]}


def read_message_log(path: str | Path) -> SumoCounts:
    """Count SUMO's warnings per vehicle in the message log ``path`` (empty if it is missing)."""
    out = SumoCounts()
    path = Path(path)
    if not path.is_file():
        return out
    with path.open(encoding="utf-8", errors="replace") as f:
        for line in f:
            if "Vehicle '" not in line and "vehicle '" not in line:
                continue
            if m := _BRAKING.search(line):
                out.emergency_braking[m.group(1)] += 1
            elif m := _RED.search(line):
                out.red_light_stops[m.group(1)] += 1
            elif m := _STOP.search(line):
                out.other_emergency_stops[m.group(1)] += 1
            else:
                # "Teleporting vehicle 'a'; collision with vehicle 'b'" is both.
                if m := _TELEPORT.search(line):
                    out.teleports[m.group(1)] += 1
                if m := _COLLISION.search(line):
                    out.collisions[m.group(1)] += 1
                    out.collisions[m.group(2)] += 1
    return out
