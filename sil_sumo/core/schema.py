"""The contracts between converters and simulation: the track table, the folder layout, meta.json.

Every reader (HighD, NGSIM) produces one track table with the columns below, in SI units and
in the SUMO frame (x along the road, y up, metres; headings in SUMO's navigational degrees,
0 = north, 90 = east). The simulation reads the same table back from ``tracks.parquet``.
Every converter describes its scenario with one ``ScenarioMeta``, stored as ``meta.json``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from sil_sumo.core.errors import SilSumoError

#: Column name -> (dtype, meaning). Order is the order of ``tracks.parquet``.
TRACK_COLUMNS: dict[str, tuple[str, str]] = {
    "vehicle_id": ("string", "SUMO vehicle id, unique in the scenario (e.g. 'h25_17', 'n0750_1203')"),
    "source_id": ("int64", "the vehicle's id in the dataset file"),
    "frame": ("int64", "0-based replay step index: time_s = frame * step_length_s"),
    "time_s": ("float64", "simulation time of this row, s"),
    "x_m": ("float64", "centre x in the SUMO frame, m"),
    "y_m": ("float64", "centre y in the SUMO frame, m"),
    "front_x_m": ("float64", "front-bumper centre x in the SUMO frame, m (what moveToXY takes)"),
    "front_y_m": ("float64", "front-bumper centre y in the SUMO frame, m"),
    "heading_deg": ("float64", "SUMO navigational angle, degrees (0 = north, clockwise, +x = 90)"),
    "speed_mps": ("float64", "speed along the heading, m/s"),
    "accel_mps2": ("float64", "longitudinal acceleration, m/s^2"),
    "length_m": ("float64", "vehicle length, m"),
    "width_m": ("float64", "vehicle width, m"),
    "vclass": ("string", "'car', 'truck' or 'motorcycle'"),
    "direction": ("string", "'l2r' (driving +x) or 'r2l' (driving -x)"),
    "edge_id": ("string", "SUMO edge under the front bumper (where SUMO puts a moveToXY vehicle)"),
    "lane_index": ("int64", "SUMO lane index on edge_id under the front bumper, 0 = rightmost in the driving direction"),
    "dataset_lane": ("int64", "the dataset's own lane id (HighD laneId, NGSIM Lane_ID)"),
}

TRACK_COLUMN_NAMES: tuple[str, ...] = tuple(TRACK_COLUMNS)

#: Driving directions, as named in scenarios and on the CLI.
DIRECTIONS: tuple[str, ...] = ("l2r", "r2l")


@dataclass(frozen=True)
class ScenarioFiles:
    """Paths of one converted scenario folder ``sumo_nets/<name>/``."""

    root: Path

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def net(self) -> Path:
        return self.root / f"{self.name}.net.xml"

    @property
    def routes(self) -> Path:
        return self.root / f"{self.name}.rou.xml"

    @property
    def sumocfg(self) -> Path:
        return self.root / f"{self.name}.sumocfg"

    @property
    def tracks(self) -> Path:
        return self.root / "tracks.parquet"

    @property
    def meta(self) -> Path:
        return self.root / "meta.json"

    def exists(self) -> bool:
        return all(p.is_file() for p in (self.net, self.routes, self.sumocfg, self.tracks, self.meta))


#: The layout of meta.json that ``ScenarioMeta.to_json`` writes. Layout 1 (no ``meta_layout`` key)
#: is the older one: HighD kept the recording and the generator marker under ``source`` and its
#: drop count under ``dropped_vehicles``; ``ScenarioMeta.from_json`` maps it.
META_LAYOUT = 2


@dataclass(frozen=True)
class SourceFile:
    """One dataset file a scenario was converted from (its sha256 goes into a row's inputs)."""

    path: str         #: absolute path at conversion
    file: str         #: the file's name
    sha256: str       #: hex sha256 of the content
    bytes: int = 0    #: size, bytes
    format: str = ""  #: NGSIM only: 'raw' (the text file) or 'combined' (the CSV)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"path": self.path, "file": self.file, "bytes": self.bytes, "sha256": self.sha256}
        return {**d, "format": self.format} if self.format else d


@dataclass(frozen=True)
class ScenarioMeta:
    """What a converted scenario is (``meta.json``): written by ``converters.scenario_files``,
    read by every stage through ``ScenarioMeta.read``. Dataset-specific records (HighD's
    recordingMeta, NGSIM's smoothing and lane layout, ...) live in ``extra``, flat in the file."""

    name: str = ""                        #: the scenario folder's name
    dataset: str = ""                     #: 'highd' or 'ngsim'
    synthetic: bool = False               #: made from a synthetic stand-in recording, not real data
    converter_version: str = ""           #: ``converters.scenario_files.CONVERTER_VERSION`` at conversion
    step_length_s: float = 0.0            #: replay step (the recording's frame period), s
    duration_s: float = 0.0               #: first to last recorded frame, s
    sources: tuple[SourceFile, ...] = ()  #: the dataset files read
    synthetic_generator: Mapping[str, Any] = field(default_factory=dict)  #: the generator's marker ({} = real)
    recording: int | None = None          #: HighD recording id (None for NGSIM)
    vehicles_read: int = 0                #: vehicles in the source files
    vehicles_dropped: int = 0             #: of them, not converted (broken or off-lane tracks)
    vehicles_dropped_by_reason: Mapping[str, int] = field(default_factory=dict)
    counts: Mapping[str, Any] = field(default_factory=dict)    #: vehicles, rows, frames, by class/direction
    geometry: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  #: per edge: lengths (m), lane widths (m)
    lane_centre_check: Mapping[str, Any] = field(default_factory=dict)
    speed_factor: Mapping[str, Any] = field(default_factory=dict)
    replay_fidelity: Mapping[str, Any] | None = None   #: the replay check's figures (None = not run)
    extra: Mapping[str, Any] = field(default_factory=dict)
    meta_layout: int = META_LAYOUT        #: the file's layout (1 = the older one, mapped on reading)

    @property
    def replay_check(self) -> str:
        """'not run', 'passed' or 'FAILED': the replay check's outcome."""
        fig = self.replay_fidelity
        return "not run" if not fig else ("passed" if fig.get("passed") else "FAILED")

    def lane_widths_m(self) -> list[float]:
        """Every lane's width over all edges, m."""
        return [float(w) for g in self.geometry.values() if isinstance(g, Mapping)
                for w in g.get("lane_widths_m", [])]

    def to_json(self) -> dict[str, Any]:
        """The meta.json object (layout ``META_LAYOUT``; ``extra`` flat after the typed fields)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            out[f.name] = [s.to_json() for s in v] if f.name == "sources" else v
        out["meta_layout"] = META_LAYOUT
        clash = set(self.extra) & set(out)
        if clash:
            raise ValueError(f"meta extra keys shadow typed fields: {sorted(clash)}")
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], where: str | Path = "meta.json") -> ScenarioMeta:
        """A ``ScenarioMeta`` from a meta.json object of either layout; a field of the wrong type
        is a ``SilSumoError`` naming ``where`` and the field."""
        d = dict(obj)
        layout = int(d.pop("meta_layout", 1))
        if layout == 1:
            d = _from_layout_1(d)
        known = {f.name for f in fields(cls)} - {"extra", "meta_layout"}
        kw: dict[str, Any] = {k: d.pop(k) for k in list(d) if k in known}
        try:
            kw["sources"] = tuple(SourceFile(**{k: s[k] for k in ("path", "file", "bytes", "sha256", "format")
                                                if k in s}) for s in kw.get("sources") or ())
            for k, typ in (("name", str), ("dataset", str), ("converter_version", str)):
                if k in kw:
                    kw[k] = typ(kw[k])
            for k in ("step_length_s", "duration_s"):
                if k in kw:
                    kw[k] = float(kw[k] if kw[k] is not None else 0.0)
            for k in ("vehicles_read", "vehicles_dropped"):
                if k in kw:
                    kw[k] = int(kw[k])
            if kw.get("recording") is not None:
                kw["recording"] = int(kw["recording"])
            for k in ("synthetic_generator", "vehicles_dropped_by_reason", "counts", "geometry",
                      "lane_centre_check", "speed_factor"):
                if k in kw:
                    kw[k] = dict(kw[k] or {})
            if kw.get("replay_fidelity") is not None and not isinstance(kw["replay_fidelity"], Mapping):
                raise TypeError("replay_fidelity: not an object")
            if "synthetic" in kw:
                kw["synthetic"] = bool(kw["synthetic"])
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise SilSumoError(f"{where}: a field has the wrong type ({exc}); delete the folder to reconvert it") from None
        return cls(**kw, extra=d, meta_layout=layout)

    @classmethod
    def read(cls, files: ScenarioFiles) -> ScenarioMeta:
        """The scenario folder's meta.json; a corrupt one is one line (exit 2) saying how to repair."""
        try:
            obj = json.loads(files.meta.read_text())
            if not isinstance(obj, dict):
                raise ValueError("not a JSON object")
        except ValueError as exc:
            raise SilSumoError(f"{files.meta}: corrupt ({exc}); delete {files.root} to reconvert it") from None
        return cls.from_json(obj, files.meta)


def _from_layout_1(d: dict[str, Any]) -> dict[str, Any]:
    """Layout 1 mapped onto today's keys: HighD's ``source`` record and ``dropped_vehicles``."""
    src = d.pop("source", None)
    if isinstance(src, Mapping):
        d.setdefault("recording", src.get("recording"))
        d.setdefault("synthetic_generator", src.get("synthetic_generator") or {})
        if src.get("data_dir") is not None:
            d.setdefault("data_dir", src["data_dir"])
    dropped = d.pop("dropped_vehicles", None)
    if isinstance(dropped, Mapping):
        d.setdefault("vehicles_dropped", dropped.get("count", 0))
        d.setdefault("vehicles_dropped_by_reason", dropped.get("reasons") or {})
    if d.get("synthetic_generator") is None:
        d.pop("synthetic_generator", None)
    if "vehicles_read" not in d and isinstance(d.get("counts"), Mapping) and "vehicles" in d["counts"]:
        d["vehicles_read"] = int(d["counts"]["vehicles"]) + int(d.get("vehicles_dropped", 0))
    return d
