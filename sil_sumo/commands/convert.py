"""``convert``, ``synth`` and ``check-replay``: datasets -> SUMO scenario folders, and their check.

- ``convert highd --data-dir DIR --recording 25 [--out sumo_nets/highd_25]`` (DIR defaults to
  ``$SIL_SUMO_DATA``); the replay check runs before the folder is installed, its figures go into
  meta.json, and a missed bound exits 1 (the folder is kept for inspection).
- ``synth highd --recording 25 --out DIR``: a synthetic recording in HighD's exact format.
- ``convert ngsim --source FILE [--period 0750am-0805am] [--out sumo_nets/ngsim_us101]``: a raw
  US-101 text file (``trajectories-0750am-0805am.txt``), the combined CSV (filtered to us-101),
  or a folder holding them (default ``$SIL_SUMO_DATA``); the replay check is the validate step.
- ``synth ngsim --out FILE [--seed 0] [--duration-s 60] [--format raw|combined] [--all-periods]``.
- ``check-replay SCENARIO_DIR``: replay with no AV in libsumo; exits 1 when a bound is missed.
Bad input exits 2 with the file, line and column (``DatasetError``), leaving no output folder.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from converters import highd, ngsim, synth_highd, synth_ngsim
from sil_sumo.cache import DATA_ENV, data_source, lock_for_conversion, read_meta, replay_check
from sil_sumo.commands import help_of
from sil_sumo.core import paths, safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.sim.replay import check_replay, format_figures


def register(sub: argparse._SubParsersAction) -> None:
    conv = sub.add_parser("convert", help=help_of("convert"),
                          description="Convert real dataset files into sumo_nets/<name>/ (.net.xml, "
                                      ".rou.xml, tracks.parquet, .sumocfg, meta.json) and check that "
                                      "replaying it in SUMO reproduces the recording.")
    conv_sub = conv.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    synth = sub.add_parser("synth", help=help_of("synth"),
                           description="Generate a seeded synthetic recording by running SUMO, written "
                                       "in the dataset's own format (marked as synthetic).")
    synth_sub = synth.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    _register_highd(conv_sub, synth_sub)
    _register_ngsim(conv_sub, synth_sub)

    chk = sub.add_parser("check-replay", help=help_of("check-replay"),
                         description="Replay SCENARIO_DIR in libsumo with no AV and print max / p95 centre "
                                     "error, lane agreement and presence agreement; exit 1 when a bound "
                                     "(HighD 0.05 m, NGSIM 0.10 m, lane >= 99.9 %, presence 100 %) is missed.")
    chk.add_argument("scenario_dir", type=Path, metavar="SCENARIO_DIR")
    chk.add_argument("--json", action="store_true", help="print the figures as JSON")
    chk.add_argument("--write-meta", action="store_true", help="store the figures in the folder's meta.json")
    chk.set_defaults(func=cmd_check_replay)


# ------------------------------------------------------------------------------------------ HighD

def _register_highd(conv_sub: argparse._SubParsersAction, synth_sub: argparse._SubParsersAction) -> None:
    h = conv_sub.add_parser("highd", help="HighD recording NN (NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv)",
                            description="Convert HighD recording NN from DIR (the dataset's data/ folder).")
    h.add_argument("--data-dir", default=None, help="folder with NN_tracks.csv ... (default: $SIL_SUMO_DATA)")
    h.add_argument("--recording", type=int, default=25, help="recording number NN (1..60)")
    h.add_argument("--out", type=Path, default=None, help="scenario folder (default sumo_nets/highd_NN)")
    h.add_argument("--no-check", action="store_true", help="skip the replay check (figures left empty)")
    h.add_argument("--lane-tolerance-m", type=float, default=None,
                   help="bound of the lane-centre check: lane centre vs its vehicles' mean lateral "
                        "position (default 0.3 m)")
    h.set_defaults(func=cmd_convert_highd)

    s = synth_sub.add_parser("highd", help="synthetic HighD recording (2 x 3 lanes, 420 m, 25 Hz)",
                             description="Run SUMO on a location-1-like road and write NN_tracks.csv, "
                                         "NN_tracksMeta.csv, NN_recordingMeta.csv (+ NN_synthetic.json).")
    s.add_argument("--recording", type=int, default=25)
    s.add_argument("--out", type=Path, required=True, help="folder to write the files into")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--duration-s", type=float, default=1020.0, help="recorded duration, s (highD: ~17 min)")
    s.add_argument("--congestion", choices=("none", "light", "jam"), default="none",
                   help="none: free flow calibrated to the published highD figures (default); light: denser, "
                        "near-capacity flow without a jam; jam: a downstream bottleneck makes a stop-and-go phase")
    s.set_defaults(func=cmd_synth_highd)


def _data_dir(arg: str | None) -> Path:
    path = data_source(arg)
    if path is None:
        raise SilSumoError(f"no data folder: pass --data-dir DIR or set {DATA_ENV} (e.g. {DATA_ENV}=~/highD/data)")
    return path


def _default_out(name: str) -> Path:
    return paths.nets_root() / name


def _run_convert(convert: Any, out: Path, check: bool, **kwargs: Any) -> int:
    """Run a converter with the replay check as its validate step; print the outcome."""
    lock_for_conversion(out)   # refused while a run uses the folder or another command converts it
    files = convert(out=out, validate=replay_check if check else None, **kwargs)
    meta = read_meta(files)
    tag = "SYNTHETIC data (not real): " if meta.synthetic else ""
    c = meta.counts
    print(f"{tag}wrote {files.root} ({c['vehicles']} vehicles, {c['rows']} vehicle-frames, "
          f"{meta.duration_s:.1f} s)")
    fig = meta.replay_fidelity
    if fig is None:
        return 0
    return _print_figures(fig)


def _print_figures(fig: dict[str, Any]) -> int:
    print(format_figures(fig))
    return 0 if fig["passed"] else 1


def cmd_convert_highd(args: argparse.Namespace) -> int:
    """``convert highd``: convert one HighD recording into a scenario folder (exit 1 when the replay check fails).
    ``args``: the parsed command line; returns the exit code."""
    out = args.out or _default_out(f"highd_{args.recording:02d}")
    return _run_convert(highd.convert, out, not args.no_check, data_dir=_data_dir(args.data_dir),
                        recording=args.recording, lane_tolerance_m=args.lane_tolerance_m)


def cmd_synth_highd(args: argparse.Namespace) -> int:
    """``synth highd``: write a synthetic recording in HighD's file format.
    ``args``: the parsed command line; returns the exit code."""
    paths = synth_highd.write_recording(args.out, recording=args.recording, seed=args.seed,
                                        duration_s=args.duration_s, congestion=args.congestion)
    print(f"SYNTHETIC HighD recording {args.recording:02d} (seed {args.seed}, {args.duration_s:.0f} s, "
          f"congestion {args.congestion}) "
          f"written: {', '.join(str(p) for p in paths)}")
    return 0


# ------------------------------------------------------------------------------------------ NGSIM

def _register_ngsim(conv_sub: argparse._SubParsersAction, synth_sub: argparse._SubParsersAction) -> None:
    c = conv_sub.add_parser("ngsim", help="NGSIM US-101 period (raw 18-column text file or combined CSV)",
                            description="Convert one NGSIM US-101 period into a SUMO scenario folder; "
                                        "broken tracks are dropped and counted in meta.json.")
    c.add_argument("--source", default=None,
                   help="raw trajectories-<period>.txt, the combined CSV, or a folder holding them "
                        "(default: $SIL_SUMO_DATA)")
    c.add_argument("--period", default=None, metavar="PERIOD",
                   help=f"US-101 period: {', '.join(ngsim.PERIODS)} (default: the file's first period)")
    c.add_argument("--out", type=Path, default=None, help="scenario folder (default sumo_nets/ngsim_us101)")
    c.add_argument("--no-check", action="store_true", help="skip the replay check (figures left empty)")
    c.add_argument("--lane-tolerance-m", type=float, default=None,
                   help="bound of the lane-centre check: a lane's placed centre vs the mean Local_X "
                        "of the rows SUMO maps onto it, m (default 0.3 m)")
    c.set_defaults(func=cmd_convert_ngsim)

    s = synth_sub.add_parser("ngsim",
                             help="synthetic NGSIM US-101 (5 lanes + auxiliary + ramps, 640 m, 10 Hz)",
                             description="Run SUMO on the US-101 geometry and write a recording in NGSIM's "
                                         "exact format (+ FILE.synthetic.json marking it synthetic).")
    s.add_argument("--out", type=Path, required=True,
                   help="file to write (a folder with --all-periods in raw format)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--duration-s", type=float, default=60.0, help="recorded duration per period, s (<= 900)")
    s.add_argument("--format", choices=("raw", "combined"), default="raw",
                   help="raw 18-column text file or 25-column combined CSV")
    s.add_argument("--period", choices=list(ngsim.PERIODS), default="0750am-0805am")
    s.add_argument("--congestion", choices=("none", "light", "jam"), default="none",
                   help="none: each period's own congestion build-up (default); light / jam: a slower "
                        "downstream queue")
    s.add_argument("--all-periods", action="store_true",
                   help="write all three periods (vehicle ids restart in each, as in the real data)")
    s.set_defaults(func=cmd_synth_ngsim)


def cmd_convert_ngsim(args: argparse.Namespace) -> int:
    """``convert ngsim``: convert one US-101 period into a scenario folder (exit 1 when the replay check fails).
    ``args``: the parsed command line; returns the exit code."""
    source = data_source(args.source)
    if source is None:
        raise SilSumoError(f"no NGSIM source: pass --source FILE (or a folder) or set {DATA_ENV}")
    out = args.out or _default_out("ngsim_us101")
    if args.lane_tolerance_m is not None and not args.lane_tolerance_m > 0:
        raise SilSumoError(f"--lane-tolerance-m must be > 0, got {args.lane_tolerance_m}")
    return _run_convert(ngsim.convert, out, not args.no_check, source=source,
                        period=args.period, lane_tolerance_m=args.lane_tolerance_m)


def cmd_synth_ngsim(args: argparse.Namespace) -> int:
    """``synth ngsim``: write a synthetic recording in NGSIM US-101's file format.
    ``args``: the parsed command line; returns the exit code."""
    if not 1.0 <= args.duration_s <= 900.0:
        raise SilSumoError("--duration-s must be in [1, 900] (a US-101 period is 15 min), "
                           f"got {args.duration_s}")
    if args.all_periods:
        paths = synth_ngsim.write_us101_periods(args.out, seed=args.seed, duration_s=args.duration_s,
                                                fmt=args.format, congestion=args.congestion)
    else:
        paths = [synth_ngsim.write_us101(args.out, seed=args.seed, duration_s=args.duration_s,
                                         fmt=args.format, period=args.period, congestion=args.congestion)]
    print(f"SYNTHETIC NGSIM US-101 recording ({args.format}, seed {args.seed}, {args.duration_s:.0f} s "
          f"per period) written: {', '.join(str(p) for p in paths)}")
    return 0


# ------------------------------------------------------------------------------------ check-replay

def cmd_check_replay(args: argparse.Namespace) -> int:
    """``check-replay DIR``: replay a converted scenario with no AV and print its fidelity.
    ``args``: the parsed command line; returns the exit code (1 when a bound is missed)."""
    files = ScenarioFiles(args.scenario_dir)
    if not files.exists():
        raise SilSumoError(f"{args.scenario_dir}: not a converted scenario folder (needs {files.net.name}, "
                           f"{files.routes.name}, {files.sumocfg.name}, tracks.parquet, meta.json)")
    meta = read_meta(files)
    fig = check_replay(files.root)
    if meta.synthetic:
        print(f"note: {files.root} was converted from SYNTHETIC data", file=sys.stderr)
    if args.write_meta:
        safe_io.write_text(files.meta, json.dumps(dataclasses.replace(meta, replay_fidelity=fig).to_json(),
                                                  indent=2) + "\n")
    if args.json:
        print(json.dumps(fig, indent=2))
        return 0 if fig["passed"] else 1
    return _print_figures(fig)
