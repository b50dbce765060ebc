"""The shared scenario writer: one converted recording -> ``sumo_nets/<name>/`` (see ``ScenarioFiles``).

Writes the network (netconvert), the demand (``.rou.xml``), ``tracks.parquet``, the ``.sumocfg``
and ``meta.json``; reads the XML back with sumolib as a check; checks each lane centre against
the mean recorded lateral position of its lane. Atomic: everything is built in a temporary folder
beside the target and renamed into place only when complete (and validated); on any error
nothing is left behind.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import sumolib
from lxml import etree

from converters import demand, netbuild
from converters.errors import DatasetError, OutputRefused
from converters.netbuild import NetworkSpec
from converters.parquet import read_parquet
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.schema import TRACK_COLUMN_NAMES, TRACK_COLUMNS, ScenarioFiles, ScenarioMeta, SourceFile

log = logging.getLogger(__name__)

#: Written into meta.json; bump when the scenario layout or the conversion changes.
CONVERTER_VERSION = "1.0.0"

#: A lane centre must lie within this distance of its vehicles' mean lateral position, m.
LANE_CENTRE_TOLERANCE_M = 0.3

#: Lanes with fewer recorded vehicle-frames than this are not checked (no reliable mean).
LANE_CHECK_MIN_FRAMES = 25

#: Written into every scenario folder the converter creates. Only a folder holding it (or an
#: older converter's folder holding nothing but the scenario files) is ever replaced.
MARKER_FILE = ".sil_sumo_scenario"

_PA_TYPES = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64()}

Validate = Callable[[ScenarioFiles], Mapping[str, Any]]


def sha256_of(path: Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file (streamed, so 100 MB CSVs cost no memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def source_entry(path: Path, fmt: str = "") -> SourceFile:
    """The meta.json record of one source file: absolute path, name, size, sha256 (``fmt``: its format)."""
    p = Path(path).resolve()
    return SourceFile(path=str(p), file=p.name, bytes=p.stat().st_size, sha256=sha256_of(p), format=fmt)


def check_track_table(tracks: pd.DataFrame) -> pd.DataFrame:
    """The table in ``TRACK_COLUMNS`` order and dtypes, sorted by (frame, vehicle_id)."""
    missing = [c for c in TRACK_COLUMN_NAMES if c not in tracks.columns]
    if missing:
        raise ValueError(f"track table lacks columns {missing}")
    if _conforms(tracks):
        return tracks
    t = tracks.loc[:, list(TRACK_COLUMN_NAMES)].copy()
    for name, (dtype, _) in TRACK_COLUMNS.items():
        if dtype != "string":
            t[name] = t[name].astype(dtype)
        else:
            t[name] = t[name].astype(str)
    return t.sort_values(["frame", "vehicle_id"], kind="stable").reset_index(drop=True)


def _conforms(t: pd.DataFrame) -> bool:
    """Already in schema order and dtypes, sorted by (frame, vehicle_id), default index."""
    if tuple(t.columns) != TRACK_COLUMN_NAMES or not isinstance(t.index, pd.RangeIndex):
        return False
    for name, (dtype, _) in TRACK_COLUMNS.items():
        d = t[name].dtype
        if dtype == "string" and not pd.api.types.is_string_dtype(d):
            return False
        if dtype != "string" and str(d) != dtype:
            return False
    f = t["frame"].to_numpy()
    if len(f) and (np.diff(f) < 0).any():
        return False
    same = np.r_[False, f[1:] == f[:-1]]
    v = t["vehicle_id"].to_numpy()
    return bool((v[1:][same[1:]] > v[:-1][same[1:]]).all()) if same.any() else True


def write_tracks(tracks: pd.DataFrame, path: Path, synthetic: bool | None = None) -> Path:
    """``tracks.parquet`` with the schema's column order and types (and, when known, a
    ``synthetic`` key in the file's metadata)."""
    meta = {} if synthetic is None else {b"synthetic": b"true" if synthetic else b"false"}
    schema = pa.schema([(n, _PA_TYPES[d]) for n, (d, _) in TRACK_COLUMNS.items()], metadata=meta or None)
    table = pa.Table.from_pandas(tracks, schema=schema, preserve_index=False)
    pq.write_table(table, str(path), compression="zstd")
    return path


def read_tracks(path: Path, columns: list[str] | None = None) -> pd.DataFrame:
    """Read ``tracks.parquet`` back (the simulation side uses the same call); ``columns`` limits
    the read to what the caller needs."""
    return read_parquet(path, columns).to_pandas()


def write_sumocfg(files: ScenarioFiles, step_length_s: float, end_s: float, comment: str = "") -> Path:
    """A ``.sumocfg`` that opens in sumo-gui: net + routes, step length, the session's options."""
    root = etree.Element("configuration")
    if comment:
        root.append(etree.Comment(f" {comment} "))
    inp = etree.SubElement(root, "input")
    etree.SubElement(inp, "net-file", value=files.net.name)
    etree.SubElement(inp, "route-files", value=files.routes.name)
    tim = etree.SubElement(root, "time")
    etree.SubElement(tim, "begin", value="0")
    etree.SubElement(tim, "end", value=f"{end_s:.2f}")
    etree.SubElement(tim, "step-length", value=repr(float(step_length_s)))
    proc = etree.SubElement(root, "processing")
    etree.SubElement(proc, "collision.action", value="warn")
    etree.SubElement(proc, "collision.mingap-factor", value="0")
    etree.SubElement(proc, "time-to-teleport", value="-1")
    # Load the whole route file at the start: loaded lazily, a vehicle departing in the current
    # step is unknown to TraCI, so the replay cannot place two vehicles entering in the same
    # frame (measured with SUMO 1.28 on NGSIM US-101).
    etree.SubElement(proc, "route-steps", value="0")
    etree.ElementTree(root).write(str(files.sumocfg), pretty_print=True, xml_declaration=True,
                                  encoding="UTF-8")
    return files.sumocfg


def read_step_length(sumocfg: Path) -> float:
    """The ``step-length`` of a scenario's ``.sumocfg``, s."""
    el = etree.parse(str(sumocfg)).find(".//step-length")
    if el is None:
        raise ValueError(f"{sumocfg}: no step-length")
    return float(el.get("value"))


def lane_centre_check(tracks: pd.DataFrame, shapes: Mapping[str, list[np.ndarray]],
                      tolerance_m: float = LANE_CENTRE_TOLERANCE_M) -> dict[str, Any]:
    """Mean signed lateral offset of the recorded centres from their lane's centre line, per lane."""
    lanes = []
    for (edge, lane), grp in tracks[["edge_id", "lane_index", "x_m", "y_m"]].groupby(["edge_id", "lane_index"],
                                                                                   sort=True):
        if len(grp) < LANE_CHECK_MIN_FRAMES:
            continue
        xy = grp[["x_m", "y_m"]].to_numpy()
        off = np.concatenate([netbuild.signed_lateral_offsets(shapes[edge][int(lane)], xy[i:i + 100_000])[0]
                              for i in range(0, len(xy), 100_000)])   # blocks: bounded memory
        lanes.append({"edge": edge, "lane_index": int(lane), "vehicle_frames": int(len(grp)),
                      "mean_offset_m": round(float(off.mean()), 4),
                      "std_offset_m": round(float(off.std()), 4)})
    worst = max((abs(x["mean_offset_m"]) for x in lanes), default=0.0)
    return {"tolerance_m": tolerance_m, "max_abs_mean_offset_m": worst,
            "passed": bool(worst <= tolerance_m), "lanes": lanes}


def _readback(files: ScenarioFiles, n_vehicles: int, edge_ids: set[str]) -> dict[str, Any]:
    """Read the written XML back with sumolib; raise if anything is missing."""
    net = sumolib.net.readNet(str(files.net))
    got_edges = {e.getID() for e in net.getEdges()}
    if not edge_ids <= got_edges:
        raise RuntimeError(f"{files.net}: edges {sorted(edge_ids - got_edges)} missing after netconvert")
    n_read = sum(1 for _ in sumolib.xml.parse_fast(str(files.routes), "vehicle", ["id", "depart"]))
    if n_read != n_vehicles:
        raise RuntimeError(f"{files.routes}: read back {n_read} vehicles, wrote {n_vehicles}")
    n_types = sum(1 for _ in sumolib.xml.parse_fast(str(files.routes), "vType", ["id"]))
    cfg = list(sumolib.xml.parse(str(files.sumocfg), "configuration"))
    if len(cfg) != 1:
        raise RuntimeError(f"{files.sumocfg}: not a SUMO configuration")
    return {"edges": len(got_edges), "vehicles": n_read, "vtypes": n_types}


def _write_json(obj: Any, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o)}")


def _written_by_converter(folder: Path) -> bool:
    """``folder`` holds the marker, or (an older converter's output) only the scenario's own files
    with a meta.json naming a converter version."""
    if (folder / MARKER_FILE).is_file():
        return True
    files = ScenarioFiles(folder)
    own = {files.net.name, files.routes.name, files.sumocfg.name, files.tracks.name, files.meta.name,
           "plain"}   # plain/: netconvert's input files, kept beside the network
    names = {p.name for p in folder.iterdir()}
    if not names or not names <= own or not files.meta.is_file():
        return False
    try:
        return bool(ScenarioMeta.read(files).converter_version)
    except (OSError, SilSumoError):
        return False


def check_output(out: Path, inputs: tuple[Path, ...] = ()) -> Path:
    """The resolved ``out`` if the converter may (re)write it, else ``OutputRefused`` naming why.

    Refused: an existing file; the current folder or one of its parents; a folder that is, or
    holds, one of ``inputs`` (the dataset files or folder); a non-empty folder the converter did
    not write (no ``MARKER_FILE``). Checked before anything is read or written.
    """
    hint = "; choose a new folder for --out (e.g. sumo_nets/NAME)"
    if Path(out).expanduser().is_symlink():
        raise OutputRefused(f"is a symbolic link; a scenario folder is never written through a link{hint}",
                            file=out)
    out = Path(out).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise OutputRefused(f"is an existing file, not a scenario folder{hint}", file=out)
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputRefused(f"lies under {parent}, which is a file{hint}", file=out)
            break
    cwd = Path.cwd().resolve()
    if out == cwd or out in cwd.parents:
        raise OutputRefused(f"is the current folder or one of its parents{hint}", file=out)
    for p in inputs:
        p = Path(p).expanduser().resolve()
        if p == out or out in p.parents:
            raise OutputRefused(f"holds the input data {p}{hint}", file=out)
    if out.is_dir() and any(out.iterdir()) and not _written_by_converter(out):
        raise OutputRefused(f"is a non-empty folder not written by the converter (no {MARKER_FILE}); "
                            f"it is left untouched{hint}", file=out)
    return out


def write_scenario(tracks: pd.DataFrame, network: NetworkSpec, out: Path, meta: ScenarioMeta,
                   step_length_s: float, validate: Validate | None = None,
                   routes: Mapping[str, tuple[str, ...]] | None = None,
                   source_file: Path | None = None,
                   lane_tolerance_m: float = LANE_CENTRE_TOLERANCE_M,
                   lane_check_message: Callable[[dict[str, Any], float], str] | None = None,
                   inputs: tuple[Path, ...] = ()) -> ScenarioFiles:
    """Build ``out/`` atomically from a normalised track table and a network spec.

    ``meta`` is the converter's part of meta.json (dataset, source files, synthetic flag, drops,
    its own records in ``extra``); this function fills in the rest (name, counts, geometry, checks). ``validate``
    (e.g. the replay check) receives the temporary ``ScenarioFiles`` before the rename; its dict
    goes into meta.json as ``replay_fidelity``. ``routes`` overrides per-vehicle route edges
    (default: the vehicle's first-frame edge). ``source_file`` is named in lane-check errors;
    ``lane_tolerance_m`` is the lane-centre check's bound; ``lane_check_message(lane, tolerance)``
    words its error in the dataset's terms (default: HighD's lane markings).
    An existing ``out`` is replaced only after the new folder is complete, and only if the
    converter wrote it (``check_output``, given the dataset paths ``inputs``).
    """
    out = check_output(out, inputs)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    files = ScenarioFiles(tmp_parent / out.name)
    try:
        files.root.mkdir()
        t = check_track_table(tracks)
        synthetic = meta.synthetic
        netbuild.build(network, files.net)
        if synthetic:
            _label_xml(files.net, "SYNTHETIC recording (not real data)")
        shapes = netbuild.lane_shapes(files.net)
        lane_check = lane_centre_check(t, shapes, lane_tolerance_m)
        if not lane_check["passed"]:
            bad = max(lane_check["lanes"], key=lambda x: abs(x["mean_offset_m"]))
            raise DatasetError(
                lane_check_message(bad, lane_tolerance_m) if lane_check_message else
                f"lane {bad['lane_index']} of edge {bad['edge']}: its centre is "
                f"{abs(bad['mean_offset_m']):.2f} m from the mean recorded lateral position "
                f"(tolerance {lane_tolerance_m} m); lane markings and tracks disagree",
                file=source_file)
        deps = demand.departures(t, step_length_s, network.speed_limits_mps(),
                                 demand.front_positions_along(t, shapes), routes)
        demand.write_routes(files.routes, deps, comment=("SYNTHETIC recording (not real data); " if synthetic
                                                         else "") + f"converted by converters {CONVERTER_VERSION}")
        write_tracks(t, files.tracks, synthetic=synthetic)
        end_s = float(t["time_s"].max()) + step_length_s
        write_sumocfg(files, step_length_s, end_s,
                      comment=("SYNTHETIC recording (not real data); " if synthetic else "")
                      + f"{meta.dataset} scenario {out.name}")
        readback = _readback(files, len(deps), {e.id for e in network.edges})
        geometry = netbuild.edge_geometry(files.net)
        full_meta = dataclasses.replace(
            meta, name=out.name, converter_version=CONVERTER_VERSION, step_length_s=step_length_s,
            counts={"vehicles": int(len(deps)), "rows": int(len(t)),
                    "frames": int(t["frame"].nunique()),
                    "first_frame": int(t["frame"].min()), "last_frame": int(t["frame"].max()),
                    "by_class": {k: int(v) for k, v in deps["vclass"].value_counts().sort_index().items()},
                    "by_direction": {k: int(v) for k, v in
                                     t.drop_duplicates("vehicle_id")["direction"].value_counts().sort_index().items()},
                    "vtypes": readback["vtypes"]},
            duration_s=round(float(t["time_s"].max() - t["time_s"].min()), 3),
            geometry={eid: {**meta.geometry.get(eid, {}), **g} for eid, g in geometry.items()},
            lane_centre_check=lane_check,
            speed_factor={"definition": "mean recorded speed / edge speed limit (reactive-mode desired speed)",
                          "min": round(float(deps["speed_factor"].min()), 4),
                          "max": round(float(deps["speed_factor"].max()), 4)},
            replay_fidelity=None)
        _write_json(full_meta.to_json(), files.meta)
        (files.root / MARKER_FILE).write_text(f"written by converters {CONVERTER_VERSION}; this folder "
                                              "is replaced on reconversion\n")
        if validate is not None:
            full_meta = dataclasses.replace(full_meta, replay_fidelity=dict(validate(files)))
            _write_json(full_meta.to_json(), files.meta)
        _install(files.root, out)
        log.info("%swrote scenario %s (%d vehicles, %d rows)", "SYNTHETIC data: " if synthetic else "",
                 out, len(deps), len(t))
        return ScenarioFiles(out)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)


def _label_xml(path: Path, text: str) -> None:
    """Put a comment before the root element of an XML file (e.g. netconvert's output)."""
    tree = etree.parse(str(path))
    tree.getroot().addprevious(etree.Comment(f" {text} "))
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")


def _install(src: Path, out: Path) -> None:
    """Rename the finished folder into place, replacing an existing one only at the last moment."""
    old = None
    if out.exists() or out.is_symlink():
        check_output(out)   # re-checked at the last moment: never replace what we did not write
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
    try:
        os.replace(src, out)
    except BaseException:
        if old is not None:
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
