"""SUMO networks from generated plain XML (nodes, edges, connections) through ``netconvert``.

Every converter describes its road as :class:`NodeSpec` / :class:`EdgeSpec` / :class:`ConnectionSpec`
and calls :func:`build_network`; nothing writes ``.net.xml`` by hand. The netconvert options are
the ones measured in docs/architecture.md (no turnarounds, no offset normalisation so the network keeps
the dataset's own coordinates, 1 mm precision so lane offsets are exact).
"""
from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import sumolib
from lxml import etree
from sumolib import checkBinary

from sil_sumo.core.errors import SilSumoError

#: netconvert options every network is built with (docs/architecture.md).
NETCONVERT_OPTIONS: tuple[str, ...] = (
    "--no-turnarounds", "true",
    "--offset.disable-normalization", "true",
    "--precision", "3",
    "--no-warnings", "true",
)


class NetconvertError(SilSumoError, RuntimeError):
    """netconvert rejected the generated plain XML (a converter bug, not bad user input)."""


@dataclass(frozen=True)
class NodeSpec:
    """A plain-XML node at (x_m, y_m) in the SUMO frame."""

    id: str
    x_m: float
    y_m: float
    type: str = "priority"


@dataclass(frozen=True)
class LaneSpec:
    """One lane of an edge; index 0 is the rightmost lane in the driving direction."""

    width_m: float
    speed_mps: float | None = None  #: None = the edge's speed


@dataclass(frozen=True)
class EdgeSpec:
    """A one-way edge from ``from_node`` to ``to_node`` with per-lane widths/speeds.

    ``shape`` (optional) is the geometry including the end points; with ``spread_type="center"``
    it is the middle of the carriageway, so lane boundaries fall where the lane widths put them.
    """

    id: str
    from_node: str
    to_node: str
    lanes: tuple[LaneSpec, ...]
    speed_mps: float
    shape: tuple[tuple[float, float], ...] | None = None
    spread_type: str = "center"
    priority: int = 1
    name: str | None = None


@dataclass(frozen=True)
class ConnectionSpec:
    """A lane-to-lane connection; lanes None = let netconvert choose."""

    from_edge: str
    to_edge: str
    from_lane: int | None = None
    to_lane: int | None = None


@dataclass(frozen=True)
class NetworkSpec:
    """Everything netconvert needs for one scenario network."""

    nodes: tuple[NodeSpec, ...]
    edges: tuple[EdgeSpec, ...]
    connections: tuple[ConnectionSpec, ...] = ()
    extra_options: tuple[str, ...] = field(default=())

    def speed_limits_mps(self) -> dict[str, float]:
        """Edge id -> edge speed, m/s."""
        return {e.id: float(e.speed_mps) for e in self.edges}


def _fmt(value: float) -> str:
    return f"{float(value):.3f}"


def _write(root: etree._Element, path: Path) -> None:
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def write_plain_xml(nodes: Sequence[NodeSpec], edges: Sequence[EdgeSpec],
                    connections: Sequence[ConnectionSpec], folder: Path,
                    stem: str = "plain") -> tuple[Path, Path, Path]:
    """Write ``stem.nod.xml``, ``stem.edg.xml`` and ``stem.con.xml`` into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    nod = etree.Element("nodes")
    for n in nodes:
        etree.SubElement(nod, "node", id=n.id, x=_fmt(n.x_m), y=_fmt(n.y_m), type=n.type)
    edg = etree.Element("edges")
    for e in edges:
        el = etree.SubElement(edg, "edge", id=e.id, attrib={"from": e.from_node}, to=e.to_node,
                              numLanes=str(len(e.lanes)), speed=_fmt(e.speed_mps),
                              priority=str(e.priority), spreadType=e.spread_type)
        if e.name:
            el.set("name", e.name)
        if e.shape:
            el.set("shape", " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in e.shape))
        for i, lane in enumerate(e.lanes):
            lel = etree.SubElement(el, "lane", index=str(i), width=_fmt(lane.width_m))
            if lane.speed_mps is not None:
                lel.set("speed", _fmt(lane.speed_mps))
    con = etree.Element("connections")
    for c in connections:
        cel = etree.SubElement(con, "connection", attrib={"from": c.from_edge}, to=c.to_edge)
        if c.from_lane is not None:
            cel.set("fromLane", str(c.from_lane))
        if c.to_lane is not None:
            cel.set("toLane", str(c.to_lane))
    paths = (folder / f"{stem}.nod.xml", folder / f"{stem}.edg.xml", folder / f"{stem}.con.xml")
    for root, path in zip((nod, edg, con), paths):
        _write(root, path)
    return paths


def build_network(nodes: Sequence[NodeSpec], edges: Sequence[EdgeSpec],
                  connections: Sequence[ConnectionSpec], out_net: Path,
                  extra_options: Iterable[str] = ()) -> Path:
    """Run netconvert on generated plain XML and return ``out_net`` (the plain files sit beside it
    in a ``plain/`` folder, kept so users can edit and rebuild)."""
    out_net = Path(out_net).resolve()
    plain = out_net.parent / "plain"
    nod, edg, con = write_plain_xml(nodes, edges, connections, plain, stem=out_net.name.split(".")[0])
    # run beside the output with relative paths, so the net's header names no temporary folder
    rel = [str(p.relative_to(out_net.parent)) for p in (nod, edg, con)]
    cmd = [checkBinary("netconvert"), "--node-files", rel[0], "--edge-files", rel[1],
           "--output-file", out_net.name, *NETCONVERT_OPTIONS, *extra_options]
    if connections:
        cmd[5:5] = ["--connection-files", rel[2]]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=str(out_net.parent))
    if proc.returncode != 0 or not out_net.is_file():
        raise NetconvertError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return out_net


def build(spec: NetworkSpec, out_net: Path) -> Path:
    """:func:`build_network` for a :class:`NetworkSpec`."""
    return build_network(spec.nodes, spec.edges, spec.connections, out_net, spec.extra_options)


def lane_shapes(net_file: Path) -> dict[str, list[np.ndarray]]:
    """Edge id -> per-lane centre-line shapes (index 0 = rightmost), as (n, 2) arrays in m."""
    net = sumolib.net.readNet(str(net_file))
    return {e.getID(): [np.asarray(lane.getShape(), dtype=float) for lane in e.getLanes()]
            for e in net.getEdges()}


def edge_geometry(net_file: Path) -> dict[str, dict]:
    """Per edge: length, lane count, lane widths and mean lane-centre y, x range (for meta.json)."""
    net = sumolib.net.readNet(str(net_file))
    out: dict[str, dict] = {}
    for e in net.getEdges():
        shapes = [np.asarray(lane.getShape(), dtype=float) for lane in e.getLanes()]
        allx = np.concatenate([s[:, 0] for s in shapes])
        out[e.getID()] = {
            "length_m": round(float(e.getLength()), 3),
            "lane_count": len(shapes),
            "lane_widths_m": [round(float(lane.getWidth()), 3) for lane in e.getLanes()],
            "lane_centre_y_m": [round(float(s[:, 1].mean()), 3) for s in shapes],
            "x_range_m": [round(float(allx.min()), 3), round(float(allx.max()), 3)],
            "speed_mps": round(float(e.getSpeed()), 3),
        }
    return out


def signed_lateral_offsets(shape: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed lateral offset (m, + = left of the driving direction) and position along ``shape``
    (m from its start) of each point in ``xy`` (n, 2), projected on its nearest segment."""
    a = shape[:-1]
    d = shape[1:] - a
    seg_len = np.hypot(d[:, 0], d[:, 1])
    seg_len = np.where(seg_len > 0, seg_len, 1e-9)
    u = d / seg_len[:, None]
    rel = xy[:, None, :] - a[None, :, :]                      # (n, s, 2)
    t = np.clip((rel * u[None]).sum(-1), 0.0, seg_len[None])  # (n, s)
    foot = a[None] + t[..., None] * u[None]
    dist = np.hypot(*(xy[:, None, :] - foot).transpose(2, 0, 1))
    k = dist.argmin(axis=1)
    idx = np.arange(len(xy))
    cross = u[k, 0] * rel[idx, k, 1] - u[k, 1] * rel[idx, k, 0]
    offset_along = np.concatenate([[0.0], np.cumsum(seg_len)])[k] + t[idx, k]
    return cross, offset_along
