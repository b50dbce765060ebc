"""The suite's roads, built with netconvert from plain XML (``converters.netbuild``), cached.

``straight``: one straight carriageway along +x with ``lanes`` lanes. ``lane_drop``: the same
with one more lane on the right (lane 0) for its first ``drop_at_m``, which then ends (an
on-ramp's acceleration lane, or a lane drop): the traffic in it must merge left. Both are split
into edges of ``EDGE_LENGTH_M`` so that a lane end lies at an edge boundary. Built once per
parameter set under ``nets_root()/suite/<key>/`` beside a vType file (``VTYPES_FILE``) with
the templates the actors' types are copied from.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from converters.netbuild import EdgeSpec, LaneSpec, NodeSpec, build_network
from sil_sumo.core.paths import nets_root

#: Template vTypes (one per car-following model) every case's additional file holds.
VTYPES_FILE = "suite_vtypes.add.xml"
#: Template vType id of each car-following model an actor or background vehicle may use.
TEMPLATE_OF_MODEL: dict[str, str] = {"IDM": "suite_idm", "Krauss": "suite_krauss", "EIDM": "suite_eidm"}
#: Edge length of the main line, m (lane ends fall on edge boundaries).
EDGE_LENGTH_M = 250.0
KINDS: tuple[str, ...] = ("straight", "lane_drop")


@dataclass(frozen=True)
class RoadSpec:
    """A suite road: kind, lanes of the main line, length, lane width, speed limit."""

    kind: str = "straight"
    lanes: int = 3
    length_m: float = 2000.0
    lane_width_m: float = 3.5
    speed_limit_mps: float = 130.0 / 3.6
    #: lane_drop: where the extra right lane ends, m from the start.
    drop_at_m: float = 500.0

    def key(self) -> str:
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:12]


def _vtypes() -> str:
    lines = ["<additional>"]
    for model, tid in TEMPLATE_OF_MODEL.items():
        # sigma 0: no driver imperfection, so every case is reproducible from its seed alone.
        lines.append(f'  <vType id="{tid}" carFollowModel="{model}" laneChangeModel="LC2013" sigma="0" '
                     f'speedDev="0" minGap="2.0" accel="2.6" decel="4.5" emergencyDecel="9.0" tau="1.0"/>')
    lines.append("</additional>")
    return "\n".join(lines) + "\n"


def build_road(spec: RoadSpec, root: Path | None = None) -> tuple[Path, Path]:
    """The network (built once, cached) and the vType file of ``spec``."""
    folder = (root or nets_root() / "suite") / f"{spec.kind}_{spec.lanes}l_{spec.key()}"
    net = folder / "road.net.xml"
    types = folder / VTYPES_FILE
    if net.is_file() and types.is_file():
        return net, types
    folder.mkdir(parents=True, exist_ok=True)
    n_edges = max(1, int(round(spec.length_m / EDGE_LENGTH_M)))
    xs = [i * spec.length_m / n_edges for i in range(n_edges + 1)]
    nodes = tuple(NodeSpec(f"n{i}", x, 0.0) for i, x in enumerate(xs))
    edges = []
    for i in range(n_edges):
        n = spec.lanes + (1 if spec.kind == "lane_drop" and xs[i + 1] <= spec.drop_at_m + 1e-6 else 0)
        edges.append(EdgeSpec(f"e{i}", f"n{i}", f"n{i + 1}",
                              tuple(LaneSpec(spec.lane_width_m) for _ in range(n)), spec.speed_limit_mps,
                              spread_type="right"))
    build_network(nodes, tuple(edges), (), net)
    return net, write_vtypes(folder)


def write_vtypes(folder: Path) -> Path:
    """The vType file every case's network needs beside it (``VTYPES_FILE`` in ``folder``),
    written to a temporary name, then renamed; also for imported networks (OpenDRIVE)."""
    types = folder / VTYPES_FILE
    tmp = types.with_name(types.name + ".tmp")
    tmp.write_text(_vtypes(), encoding="utf-8")
    tmp.replace(types)
    return types
