"""``convert``, ``synth`` and ``check-replay``: datasets -> SUMO scenario folders, and their check.

- ``convert highd --data-dir DIR --recording 25 [--out sumo_nets/highd_25]`` (DIR defaults to
  ``$SIL_SUMO_DATA``); the replay check runs before the folder is installed, its figures go into
  meta.json, and a missed bound exits 1 (the folder is kept for inspection).
- ``synth highd --recording 25 --out DIR``: a synthetic recording in HighD's exact format.
- ``check-replay SCENARIO_DIR``: replay with no AV in libsumo; exits 1 when a bound is missed.
Bad input exits 2 with the file, line and column (``DatasetError``), leaving no output folder.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from sil_sumo.core.errors import SilSumoError


def register(sub: argparse._SubParsersAction) -> None:
    conv = sub.add_parser("convert", help="convert a dataset recording into a SUMO scenario folder",
                          description="Convert real dataset files into sumo_nets/<name>/ (.net.xml, "
                                      ".rou.xml, tracks.parquet, .sumocfg, meta.json) and check that "
                                      "replaying it in SUMO reproduces the recording.")
    conv_sub = conv.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    synth = sub.add_parser("synth", help="generate a synthetic recording in a dataset's exact file format",
                           description="Generate a seeded synthetic recording by running SUMO, written "
                                       "in the dataset's own format (marked as synthetic).")
    synth_sub = synth.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    _register_highd(conv_sub, synth_sub)
    # --- NGSIM US-101: `convert ngsim` and `synth ngsim` are registered here (NGSIM engineer),
    #     e.g. `_register_ngsim(conv_sub, synth_sub)`, reusing `_run_convert` and `_print_figures`.
    register_ngsim = _ngsim_registrar()
    if register_ngsim is not None:
        register_ngsim(conv_sub, synth_sub)

    chk = sub.add_parser("check-replay", help="replay a converted scenario with no AV and measure its fidelity",
                         description="Replay SCENARIO_DIR in libsumo with no AV and print max / p95 centre "
                                     "error, lane agreement and presence agreement; exit 1 when a bound "
                                     "(HighD 0.05 m, NGSIM 0.10 m, lane >= 99.9 %, presence 100 %) is missed.")
    chk.add_argument("scenario_dir", type=Path, metavar="SCENARIO_DIR")
    chk.add_argument("--json", action="store_true", help="print the figures as JSON")
    chk.add_argument("--write-meta", action="store_true", help="store the figures in the folder's meta.json")
    chk.set_defaults(func=cmd_check_replay)


def _ngsim_registrar() -> Any:
    """The NGSIM engineer's ``register_ngsim(conv_sub, synth_sub)`` if their module provides one."""
    try:
        from sil_sumo.commands import convert_ngsim  # type: ignore[attr-defined]  # noqa: PLC0415
    except ImportError:
        return None
    return getattr(convert_ngsim, "register_ngsim", None)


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
    value = arg or os.environ.get("SIL_SUMO_DATA", "")
    if not value:
        raise SilSumoError("no data folder: pass --data-dir DIR or set SIL_SUMO_DATA (e.g. SIL_SUMO_DATA=~/highD/data)")
    return Path(value).expanduser()


def _default_out(name: str) -> Path:
    from sil_sumo.cache import nets_root  # noqa: PLC0415

    return nets_root() / name


def _validate(files: Any) -> dict[str, Any]:
    from sil_sumo.sim.replay import check_replay  # noqa: PLC0415

    return check_replay(files.root)


def _run_convert(convert: Any, out: Path, check: bool, **kwargs: Any) -> int:
    """Run a converter with the replay check as its validate step; print the outcome."""
    files = convert(out=out, validate=_validate if check else None, **kwargs)
    meta = json.loads(files.meta.read_text())
    tag = "SYNTHETIC data (not real): " if meta.get("synthetic") else ""
    c = meta["counts"]
    print(f"{tag}wrote {files.root} ({c['vehicles']} vehicles, {c['rows']} vehicle-frames, "
          f"{meta['duration_s']:.1f} s)")
    fig = meta.get("replay_fidelity")
    if fig is None:
        return 0
    return _print_figures(fig)


def _print_figures(fig: dict[str, Any]) -> int:
    from sil_sumo.sim.replay import format_figures  # noqa: PLC0415

    print(format_figures(fig))
    return 0 if fig["passed"] else 1


def cmd_convert_highd(args: argparse.Namespace) -> int:
    from converters import highd  # noqa: PLC0415

    out = args.out or _default_out(f"highd_{args.recording:02d}")
    return _run_convert(highd.convert, out, not args.no_check, data_dir=_data_dir(args.data_dir),
                        recording=args.recording, lane_tolerance_m=args.lane_tolerance_m)


def cmd_synth_highd(args: argparse.Namespace) -> int:
    from converters import synth_highd  # noqa: PLC0415

    paths = synth_highd.write_recording(args.out, recording=args.recording, seed=args.seed,
                                        duration_s=args.duration_s, congestion=args.congestion)
    print(f"SYNTHETIC HighD recording {args.recording:02d} (seed {args.seed}, {args.duration_s:.0f} s, "
          f"congestion {args.congestion}) "
          f"written: {', '.join(str(p) for p in paths)}")
    return 0


# ------------------------------------------------------------------------------------ check-replay

def cmd_check_replay(args: argparse.Namespace) -> int:
    from sil_sumo.core.schema import ScenarioFiles  # noqa: PLC0415
    from sil_sumo.sim.replay import check_replay  # noqa: PLC0415

    files = ScenarioFiles(args.scenario_dir)
    if not files.exists():
        raise SilSumoError(f"{args.scenario_dir}: not a converted scenario folder (needs {files.net.name}, "
                           f"{files.routes.name}, {files.sumocfg.name}, tracks.parquet, meta.json)")
    try:
        meta = json.loads(files.meta.read_text())
    except ValueError as exc:
        raise SilSumoError(f"{files.meta}: corrupt ({exc}); reconvert the scenario") from None
    fig = check_replay(files.root)
    if meta.get("synthetic"):
        print(f"note: {files.root} was converted from SYNTHETIC data", file=sys.stderr)
    if args.write_meta:
        meta["replay_fidelity"] = fig
        tmp = files.meta.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
        os.replace(tmp, files.meta)
    if args.json:
        print(json.dumps(fig, indent=2))
        return 0 if fig["passed"] else 1
    return _print_figures(fig)
