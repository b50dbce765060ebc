"""The route file's demand as SUMO loads it for an episode: its vTypes and routes without its
vehicles (the traffic modes put every recorded vehicle in themselves), with the recorded vTypes
made on first use (``Demand``). A SUMO concern: the episode only asks for the file and the maker.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lxml import etree

from sil_sumo.sim.session import SumoConnection

#: speedFactor written into the recorded vTypes: SUMO refuses a vehicle.add whose departSpeed
#: exceeds the lane limit x the vehicle's speedFactor ("too high for the departure edge"), and a
#: vehicle enters at its recorded speed, which may be above the limit. Each vehicle's own factor
#: is set right after it is added (the route file's) and again when SUMO's models take it over.
ENTRY_TYPE_SPEED_FACTOR = 3.0


#: Id prefix of the template vTypes the recorded vehicles' types are copied from (``Demand``).
TEMPLATE_PREFIX = "__sil_sumo_vtype_"


@dataclass
class Demand:
    """The route file's vTypes and routes without its vehicles, read once per process.

    SUMO parses every vType of an additional file at each load (~60 µs each; 1,659 in the
    synthetic highd_25, one per recorded size: ~0.1 s per episode). So the file SUMO loads holds
    one template per group of vTypes that differ only in id, length and width, and each
    recorded type is made when its first vehicle enters (``type_maker``: a copy of its template
    with its own length and width, the same parameters as its element)."""

    #: The additional file's elements: templates, vTypes that are not copied, routes.
    elements: list[bytes]
    #: vType id -> (template id, length m, width m) for the types made on demand.
    made: dict[str, tuple[str, float, float]]

    @classmethod
    def read(cls, routes: Path) -> Demand:
        """From ``routes`` (a .rou.xml); the vTypes get ``speedFactor`` ENTRY_TYPE_SPEED_FACTOR."""
        templates: dict[tuple, str] = {}
        made: dict[str, tuple[str, float, float]] = {}
        types: list[bytes] = []
        rest: list[bytes] = []
        for _, el in etree.iterparse(str(routes), tag=("vType", "route", "vTypeDistribution")):
            parent = el.getparent()
            if parent is not None and parent.tag in ("vehicle", "vTypeDistribution"):
                continue  # an embedded route belongs to its vehicle; a distribution's vTypes to it
            copy = etree.fromstring(etree.tostring(el))
            for vtype in ([copy] if copy.tag == "vType" else copy.iter("vType")):
                vtype.set("speedFactor", repr(ENTRY_TYPE_SPEED_FACTOR))
            if copy.tag != "vType":
                rest.append(etree.tostring(copy))
                continue
            if len(copy) or copy.get("length") is None or copy.get("width") is None:
                types.append(etree.tostring(copy))    # with children or default sizes: as it is
                continue
            key = tuple(sorted((k, v) for k, v in copy.attrib.items() if k not in ("id", "length", "width")))
            tpl = templates.get(key)
            if tpl is None:
                tpl = templates[key] = f"{TEMPLATE_PREFIX}{len(templates)}"
                template = etree.fromstring(etree.tostring(copy))
                template.set("id", tpl)
                types.append(etree.tostring(template))
            made[copy.get("id")] = (tpl, float(copy.get("length")), float(copy.get("width")))
        return cls(types + rest, made)

    def write(self, out: Path) -> Path:
        """The additional file SUMO loads (templates, other vTypes, routes); temp, then rename."""
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_bytes(b"<?xml version='1.0' encoding='UTF-8'?>\n<additional>"
                        + b"".join(self.elements) + b"</additional>")
        tmp.replace(out)
        return out

    def type_maker(self, conn: SumoConnection) -> Callable[[str], None]:
        """For one SUMO run: ``make(type_id)`` creates a recorded vType on first use."""
        done: set[str] = set()
        vt = conn.vehicletype

        def make(type_id: str) -> None:
            if type_id in done:
                return
            done.add(type_id)
            spec = self.made.get(type_id)
            if spec is not None:
                vt.copy(spec[0], type_id)
                vt.setLength(type_id, spec[1])
                vt.setWidth(type_id, spec[2])
        return make
