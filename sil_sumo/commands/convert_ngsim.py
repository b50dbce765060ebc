"""``convert ngsim`` and ``synth ngsim`` (registered by ``sil_sumo.commands.convert``).

- ``convert ngsim --source FILE [--period 0750am-0805am] [--out sumo_nets/ngsim_us101]``: a raw
  US-101 text file (``trajectories-0750am-0805am.txt``), the combined CSV (filtered to us-101),
  or a folder holding them (default ``$SIL_SUMO_DATA``); the replay check is the validate step.
- ``synth ngsim --out FILE [--seed 0] [--duration-s 60] [--format raw|combined] [--all-periods]``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from sil_sumo.core.errors import SilSumoError


def register_ngsim(conv_sub: argparse._SubParsersAction, synth_sub: argparse._SubParsersAction) -> None:
    from converters.ngsim import PERIODS  # noqa: PLC0415

    c = conv_sub.add_parser("ngsim", help="NGSIM US-101 period (raw 18-column text file or combined CSV)",
                            description="Convert one NGSIM US-101 period into a SUMO scenario folder; "
                                        "broken tracks are dropped and counted in meta.json.")
    c.add_argument("--source", default=None,
                   help="raw trajectories-<period>.txt, the combined CSV, or a folder holding them "
                        "(default: $SIL_SUMO_DATA)")
    c.add_argument("--period", default=None, metavar="PERIOD",
                   help=f"US-101 period: {', '.join(PERIODS)} (default: the file's first period)")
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
    s.add_argument("--period", choices=list(PERIODS), default="0750am-0805am")
    s.add_argument("--congestion", choices=("none", "light", "jam"), default="none",
                   help="none: each period's own congestion build-up (default); light / jam: a slower "
                        "downstream queue")
    s.add_argument("--all-periods", action="store_true",
                   help="write all three periods (vehicle ids restart in each, as in the real data)")
    s.set_defaults(func=cmd_synth_ngsim)


def cmd_convert_ngsim(args: argparse.Namespace) -> int:
    from converters import ngsim  # noqa: PLC0415
    from sil_sumo.commands.convert import _default_out, _run_convert  # noqa: PLC0415

    value = args.source or os.environ.get("SIL_SUMO_DATA", "")
    if not value:
        raise SilSumoError("no NGSIM source: pass --source FILE (or a folder) or set SIL_SUMO_DATA")
    out = args.out or _default_out("ngsim_us101")
    if args.lane_tolerance_m is not None and not args.lane_tolerance_m > 0:
        raise SilSumoError(f"--lane-tolerance-m must be > 0, got {args.lane_tolerance_m}")
    return _run_convert(ngsim.convert, out, not args.no_check, source=Path(value).expanduser(),
                        period=args.period, lane_tolerance_m=args.lane_tolerance_m)


def cmd_synth_ngsim(args: argparse.Namespace) -> int:
    from converters import synth_ngsim  # noqa: PLC0415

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
