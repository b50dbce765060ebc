"""Synthetic NGSIM US-101 recordings in the exact real formats, made by running SUMO.

SUMO (libsumo) drives heterogeneous cars, trucks and motorcycles (IDM + LC2013, per-driver
desired speed, headway and lane-change eagerness) on the US-101 geometry of ``converters.us101``
(5 lanes + auxiliary lane + Ventura on-ramp + Cahuenga off-ramp), lengthened upstream so traffic
enters the ≈640 m study area formed and with a slow zone downstream so it queues (congested to
moderate); the queue grows over the three periods 07:50-08:35 (``period_slow_zone_mps``) and the
``congestion`` option slows it further. The study area is sampled at 10 Hz and written with every column the real files
define: feet, front-centre positions with small measurement noise, Global_X/Y, Global_Time (ms),
Total_Frames, Preceding/Following, Space/Time_Headway, v_Class. Seeded and deterministic. Every
file written here gets a ``<file>.synthetic.json`` marker, so conversions say "synthetic".
"""
from __future__ import annotations

import json
import logging
import tempfile
import warnings
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import libsumo
import numpy as np
import pandas as pd
from lxml import etree

from converters import netbuild, us101
from converters.ngsim import (
    COMBINED_COLUMNS,
    FRAME_MS,
    FT_TO_M,
    LOCAL_UTC_OFFSET_S,
    RAW_COLUMNS,
    RAW_FILE_PATTERN,
    STEP_LENGTH_S,
    US101_LOCATION,
    synthetic_marker,
)
from converters.synth_ngsim_params import (
    DRIVERS,
    GENERATOR,
    GENERATOR_VERSION,
    PERIODS,
    SynthParams,
    params_digest,
    period_params,
)

log = logging.getLogger(__name__)

#: The day US-101 was filmed (periods are local PDT times of this day).
RECORDING_DATE = (2005, 6, 15)

#: NGSIM v_Class per class.
V_CLASS = {"motorcycle": 1, "car": 2, "truck": 3}
SUMO_VCLASS = {"car": "passenger", "truck": "truck", "motorcycle": "motorcycle"}




def _period_start_epoch_ms(period: str) -> int:
    y, m, d = RECORDING_DATE
    midnight_utc = int(datetime(y, m, d, tzinfo=timezone.utc).timestamp())
    return (midnight_utc + PERIODS[period] - LOCAL_UTC_OFFSET_S) * 1000


def _import_libsumo() -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
    return libsumo


def _write_demand(path: Path, rng: np.random.Generator, end_s: float, p: SynthParams,
                  layout: us101.Us101Layout) -> None:
    """vTypes and explicit Poisson departures on the mainline and the on-ramp."""
    root = etree.Element("routes")
    root.append(etree.Comment(" SYNTHETIC US-101 demand (converters.synth_ngsim) "))
    types: list[tuple[str, float]] = []
    for d in DRIVERS:
        for L in d.lengths_m:
            tid = f"{d.name}_{L:.1f}"
            types.append((tid, d.share / len(d.lengths_m)))
            etree.SubElement(root, "vType", id=tid, vClass=SUMO_VCLASS[d.vclass], length=f"{L:.2f}",
                             width=f"{d.width_m:.2f}", minGap=f"{d.min_gap_m:.2f}",
                             accel=f"{d.accel_mps2:.2f}", decel=f"{d.decel_mps2:.2f}",
                             tau=f"{d.tau_s:.2f}", sigma="0.3", maxSpeed=f"{d.max_speed_mps:.1f}",
                             speedFactor=d.speed_factor, carFollowModel="IDM",
                             laneChangeModel="LC2013", lcSpeedGain=f"{d.lc_speed_gain:.2f}",
                             lcAssertive=f"{d.lc_assertive:.2f}")
    ids = [t for t, _ in types]
    shares = np.array([s for _, s in types])
    shares = shares / shares.sum()
    routes = {"through": (us101.MAIN_IN, us101.WEAVE, us101.MAIN_OUT),
              "exit": (us101.MAIN_IN, us101.WEAVE, us101.OFF_RAMP),
              "ramp_through": (us101.ON_RAMP, us101.WEAVE, us101.MAIN_OUT),
              "ramp_exit": (us101.ON_RAMP, us101.WEAVE, us101.OFF_RAMP)}
    for rid, edges in routes.items():
        etree.SubElement(root, "route", id=rid, edges=" ".join(edges))
    deps: list[tuple[float, str, str, str]] = []
    for source, rate_vph, exit_share in (
            ("main", p.main_flow_vph_per_lane * us101.N_MAIN, p.exit_share),
            ("ramp", p.on_ramp_flow_vph, p.ramp_exit_share)):
        t = 0.0
        while True:
            t += float(rng.exponential(3600.0 / rate_vph))
            if t >= end_s:
                break
            leaves = rng.random() < exit_share
            rid = ("exit" if leaves else "through") if source == "main" else (
                "ramp_exit" if leaves else "ramp_through")
            deps.append((round(t, 1), rid, str(rng.choice(ids, p=shares)), source))
    deps.sort()
    for n, (t, rid, tid, source) in enumerate(deps):
        etree.SubElement(root, "vehicle", id=f"s{n}", type=tid, route=rid, depart=f"{t:.1f}",
                         departLane="free" if source == "main" else "0", departPos="base",
                         departSpeed=p.main_depart_speed if source == "main" else "max")
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def simulate(seed: int, duration_s: float, params: SynthParams = SynthParams(),
             layout: us101.Us101Layout | None = None) -> pd.DataFrame:
    """Run SUMO and sample the study area at 10 Hz: one row per vehicle-frame with the SUMO id,
    frame (0-based), front-centre x/y (m, SUMO frame), speed, acceleration, Lane_ID, size, class."""
    layout = layout or us101.default_layout()
    p = params
    sim_layout = us101.extended(layout, p.upstream_m, p.downstream_m)
    rng = np.random.default_rng(seed)
    n_frames = int(round(duration_s / STEP_LENGTH_S))
    end_s = p.warmup_s + duration_s + STEP_LENGTH_S
    length_by_type = {f"{d.name}_{L:.1f}": (L, d.width_m, d.vclass)
                      for d in DRIVERS for L in d.lengths_m}
    with tempfile.TemporaryDirectory(prefix="synth_us101_") as tmp:
        tmp_p = Path(tmp)
        net = netbuild.build(us101.network_spec(sim_layout), tmp_p / "us101.net.xml")
        rou = tmp_p / "us101.rou.xml"
        _write_demand(rou, rng, end_s, p, layout)
        sumo = _import_libsumo()
        sumo.start(["sumo", "-n", str(net), "-r", str(rou), "--step-length", repr(STEP_LENGTH_S),
                    "--seed", str(int(seed)), "--lanechange.duration", repr(p.lane_change_duration_s),
                    "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
                    "--collision.action", "warn", "--time-to-teleport", "-1",
                    "--begin", "0", "--end", repr(end_s)])
        try:
            rows: list[tuple] = []
            v = sumo.vehicle
            warm_steps = int(round(p.warmup_s / STEP_LENGTH_S))
            x_lo, x_hi = layout.x_start_m, layout.x_end_m
            last_lane: dict[str, int] = {}
            vtype: dict[str, str] = {}
            slowed: set[str] = set()
            for step in range(warm_steps + n_frames):
                sumo.simulationStep()
                frame = step - warm_steps  # 0-based recorded frame
                record = frame >= 0
                for vid in v.getIDList():
                    x, y = v.getPosition(vid)
                    if x > x_hi + 20.0 and vid not in slowed:
                        # the slow zone past the study area (a downstream bottleneck)
                        v.setMaxSpeed(vid, p.slow_zone_speed_mps)
                        slowed.add(vid)
                    if not record:
                        continue
                    if not (x_lo <= x <= x_hi):
                        continue
                    road = v.getRoadID(vid)
                    if road.startswith(":"):
                        lane_id = last_lane.get(vid)
                        if lane_id is None:
                            continue
                    else:
                        lane_id = us101.lane_id_of(road, v.getLaneIndex(vid))
                    last_lane[vid] = lane_id
                    t = vtype.get(vid)
                    if t is None:
                        t = vtype[vid] = v.getTypeID(vid)
                    rows.append((vid, frame, x, y, v.getSpeed(vid), v.getAcceleration(vid),
                                 lane_id, t))
        finally:
            sumo.close()
    df = pd.DataFrame(rows, columns=["sumo_id", "frame", "x_m", "y_m", "speed_mps", "accel_mps2",
                                     "Lane_ID", "type"])
    size = df["type"].map(length_by_type)
    df["length_m"] = [s[0] for s in size]
    df["width_m"] = [s[1] for s in size]
    df["vclass"] = [s[2] for s in size]
    return df


def to_ngsim(sim: pd.DataFrame, period: str, rng: np.random.Generator,
             params: SynthParams = SynthParams()) -> pd.DataFrame:
    """The sampled simulation as the raw file's 18 columns (feet, front centre with noise)."""
    p = params
    df = sim.copy()
    # a track must have >= 2 frames (a vehicle seen once at the recording's edge is left out)
    n = df.groupby("sumo_id")["frame"].transform("size")
    df = df[n >= 2]
    first = df.groupby("sumo_id")["frame"].min().reset_index().sort_values(["frame", "sumo_id"])
    ngsim_id = {sid: k + 1 for k, sid in enumerate(first["sumo_id"])}
    df = df.assign(Vehicle_ID=df["sumo_id"].map(ngsim_id).astype("int64"))
    df = df.sort_values(["Vehicle_ID", "frame"], kind="stable").reset_index(drop=True)
    m = len(df)
    local_y = df["x_m"].to_numpy() / FT_TO_M + rng.normal(0.0, p.noise_longitudinal_ft, m)
    local_x = -df["y_m"].to_numpy() / FT_TO_M + rng.normal(0.0, p.noise_lateral_ft, m)
    b = np.radians(p.travel_bearing_deg)
    et, er = np.array([np.sin(b), np.cos(b)]), np.array([np.cos(b), -np.sin(b)])
    gx = p.global_origin_ft[0] + local_y * et[0] + local_x * er[0]
    gy = p.global_origin_ft[1] + local_y * et[1] + local_x * er[1]
    frame_id = df["frame"].to_numpy() + 1
    out = pd.DataFrame({
        "Vehicle_ID": df["Vehicle_ID"].to_numpy(),
        "Frame_ID": frame_id,
        "Total_Frames": df.groupby("Vehicle_ID")["frame"].transform("size").to_numpy(),
        "Global_Time": _period_start_epoch_ms(period) + df["frame"].to_numpy() * FRAME_MS,
        "Local_X": local_x, "Local_Y": local_y, "Global_X": gx, "Global_Y": gy,
        "v_Length": df["length_m"].to_numpy() / FT_TO_M,
        "v_Width": df["width_m"].to_numpy() / FT_TO_M,
        "v_Class": df["vclass"].map(V_CLASS).to_numpy(),
        "v_Vel": np.maximum(df["speed_mps"].to_numpy(), 0.0) / FT_TO_M,
        "v_Acc": df["accel_mps2"].to_numpy() / FT_TO_M + rng.normal(0.0, p.noise_accel_ftps2, m),
        "Lane_ID": df["Lane_ID"].to_numpy(),
    })
    # Preceding / Following: the next vehicle ahead / behind in the same lane at the same frame;
    # Space_Headway front-to-front (ft), Time_Headway = Space_Headway / v_Vel (s); 0 = none,
    # 9999.99 s when standing (as in the real files).
    order = out.sort_values(["Frame_ID", "Lane_ID", "Local_Y"], kind="stable").index.to_numpy()
    fr, ln = out["Frame_ID"].to_numpy()[order], out["Lane_ID"].to_numpy()[order]
    ly, vid = out["Local_Y"].to_numpy()[order], out["Vehicle_ID"].to_numpy()[order]
    same_next = np.r_[(fr[1:] == fr[:-1]) & (ln[1:] == ln[:-1]), False]
    same_prev = np.r_[False, same_next[:-1]]
    prec = np.where(same_next, np.r_[vid[1:], 0], 0)
    foll = np.where(same_prev, np.r_[0, vid[:-1]], 0)
    space = np.where(same_next, np.r_[ly[1:], 0.0] - ly, 0.0)
    vel = out["v_Vel"].to_numpy()[order]
    with np.errstate(divide="ignore", invalid="ignore"):
        th = np.where(same_next, np.where(vel > 0.1, space / vel, 9999.99), 0.0)
    for col, val in (("Preceding", prec), ("Following", foll), ("Space_Headway", space),
                     ("Time_Headway", th)):
        arr = np.empty(len(out), dtype=val.dtype)
        arr[order] = val
        out[col] = arr
    return out[list(RAW_COLUMNS)]


_FLOAT_COLUMNS = ("Local_X", "Local_Y", "Global_X", "Global_Y", "v_Length", "v_Width", "v_Vel",
                  "v_Acc", "Space_Headway", "Time_Headway")


def _formatted(df: pd.DataFrame) -> pd.DataFrame:
    """Numbers as the real files print them: integers plain, reals with 3 decimals."""
    out = pd.DataFrame(index=df.index)
    for c in df.columns:
        if c in _FLOAT_COLUMNS:
            out[c] = np.char.mod("%.3f", df[c].to_numpy(dtype=float))
        elif c in RAW_COLUMNS:
            out[c] = df[c].astype("int64").astype(str)
        else:
            out[c] = df[c].astype(str)
    return out


def _combined_extra(df: pd.DataFrame) -> pd.DataFrame:
    """The combined CSV's zone columns (ours for US-101: zones 101 mainline / 102 Ventura in,
    201 mainline / 202 Cahuenga out; Int_ID and Section_ID 0 = freeway, not an arterial;
    Direction 4 = southbound; Movement 1 = through, 3 = right turn (leaves by the off-ramp))."""
    lanes = df.groupby("Vehicle_ID")["Lane_ID"]
    starts_on_ramp = lanes.transform("first") == 7
    leaves = lanes.transform(lambda s: bool((s == 8).any()))
    return pd.DataFrame({
        "O_Zone": np.where(starts_on_ramp, 102, 101),
        "D_Zone": np.where(leaves, 202, 201),
        "Int_ID": 0, "Section_ID": 0, "Direction": 4,
        "Movement": np.where(leaves, 3, 1),
    }, index=df.index)


def _write_text_atomic(path: Path, text_lines_writer) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        text_lines_writer(tmp)
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _marker(path: Path, info: dict[str, Any]) -> None:
    synthetic_marker(path).write_text(json.dumps({"synthetic": True, **info}, indent=2) + "\n")


def simulate_period(seed: int, duration_s: float, period: str,
                    params: SynthParams = SynthParams(), congestion: str = "none") -> pd.DataFrame:
    """One period's recording in the raw 18 columns (seeded), with the period's congestion."""
    params = period_params(period, congestion, params)
    if not 1.0 <= duration_s <= 900.0:
        raise ValueError(f"duration_s must be in [1, 900] (a period is 15 min), got {duration_s}")
    sim = simulate(seed, duration_s, params)
    return to_ngsim(sim, period, np.random.default_rng([seed, 1]), params)


def write_us101(out_file: Path, seed: int = 0, duration_s: float = 60.0, fmt: str = "raw",
                period: str = "0750am-0805am", params: SynthParams = SynthParams(),
                congestion: str = "none") -> Path:
    """Write one synthetic US-101 period as the raw 18-column text file (``fmt='raw'``) or the
    25-column combined CSV (``fmt='combined'``), plus its ``.synthetic.json`` marker."""
    if fmt not in ("raw", "combined"):
        raise ValueError(f"fmt must be 'raw' or 'combined', got {fmt!r}")
    out_file = Path(out_file)
    df = simulate_period(seed, duration_s, period, params, congestion)
    info = {"generator": GENERATOR, "version": GENERATOR_VERSION, "seed": seed,
            "duration_s": duration_s, "format": fmt, "periods": [period], "congestion": congestion,
            "params_sha256": params_digest(period_params(period, congestion, params)),
            "params": asdict(period_params(period, congestion, params))}
    _write_frames(out_file, [df], fmt)
    _marker(out_file, info)
    log.warning("wrote SYNTHETIC NGSIM US-101 recording %s (%s, %d vehicles, %.0f s, seed %d)",
                out_file, fmt, df["Vehicle_ID"].nunique(), duration_s, seed)
    return out_file


def _write_frames(out_file: Path, frames: list[pd.DataFrame], fmt: str) -> None:
    def write(tmp: Path) -> None:
        with tmp.open("w", encoding="utf-8", newline="\n") as fh:
            if fmt == "combined":
                fh.write(",".join(COMBINED_COLUMNS) + "\n")
            for df in frames:
                if fmt == "raw":
                    f = _formatted(df)
                    fh.write("\n".join("  ".join(r) for r in f.to_numpy().tolist()))
                    fh.write("\n")
                else:
                    full = pd.concat([df, _combined_extra(df)], axis=1)
                    full["Location"] = US101_LOCATION
                    f = _formatted(full[list(COMBINED_COLUMNS)])
                    fh.write("\n".join(",".join(r) for r in f.to_numpy().tolist()))
                    fh.write("\n")
    _write_text_atomic(out_file, write)


def write_us101_periods(out: Path, seed: int = 0, duration_s: float = 60.0, fmt: str = "raw",
                        params: SynthParams = SynthParams(), congestion: str = "none") -> list[Path]:
    """All three periods (seeds ``seed``, ``seed+1``, ``seed+2``; vehicle ids restart in each, as
    in the real data): three ``trajectories-<period>.txt`` in the folder ``out`` (raw), or one
    combined CSV at ``out`` (combined)."""
    frames = {per: simulate_period(seed + k, duration_s, per, params, congestion)
              for k, per in enumerate(PERIODS)}
    info = {"generator": GENERATOR, "version": GENERATOR_VERSION, "seed": seed,
            "duration_s": duration_s, "format": fmt, "congestion": congestion, "params": asdict(params)}
    out = Path(out)
    if fmt == "combined":
        _write_frames(out, list(frames.values()), "combined")
        _marker(out, {**info, "periods": list(PERIODS)})
        return [out]
    paths = []
    for k, (per, df) in enumerate(frames.items()):
        path = out / RAW_FILE_PATTERN.format(period=per)
        _write_frames(path, [df], "raw")
        _marker(path, {**info, "seed": seed + k, "periods": [per]})
        paths.append(path)
    return paths
