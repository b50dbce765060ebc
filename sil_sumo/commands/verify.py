"""``verify STORE [--sample N]``: does a result store reproduce with the installed code?"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.experiments.verify import DEFAULT_SAMPLE, VERIFY_FILE, verify_store, write_verification


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help=help_of("verify"),
                       description="Rerun N stored keys of a result store (spread over its cells) with the "
                                   "installed code, into a temporary store, and print per field whether the "
                                   "rows are identical. Exit 1 on any difference (or when nothing could be "
                                   "rerun); the store itself is not written.")
    p.add_argument("store", type=Path, help="results folder (OUT of run or experiment), or a folder of them")
    p.add_argument("--sample", type=int, default=DEFAULT_SAMPLE, help=f"keys to rerun (default {DEFAULT_SAMPLE})")
    p.add_argument("--workers", type=int, default=1, help="worker processes (one simulation each)")
    p.add_argument("--rules", type=Path, default=None,
                   help="the SIL rule base the stored rows were made with, when it is not the installed one "
                        "(used only for rows whose recorded rules_sha256 is this file's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--write", action="store_true",
                   help=f"also write the output to STORE/{VERIFY_FILE} (the report links it)")
    p.set_defaults(func=cmd_verify)


def cmd_verify(args: argparse.Namespace) -> int:
    """``verify``: rerun a sample of a result store's keys with the installed code and compare the rows.
    ``args``: the parsed command line; returns the exit code."""
    if args.sample < 1:
        raise SilSumoError("--sample must be >= 1")
    if args.workers < 1:
        raise SilSumoError("--workers must be >= 1")
    bar = None if args.quiet else tqdm(total=args.sample, unit="ep", desc=f"verify {args.store}", file=sys.stderr)
    try:
        v = verify_store(args.store, args.sample, args.workers,
                         on_result=(lambda _res: bar.update(1)) if bar is not None else None,
                         rules_file=args.rules)
    finally:
        if bar is not None:
            bar.close()
    rules = f" --rules {args.rules}" if args.rules is not None else ""
    text = "\n".join([f"verify {args.store} --sample {args.sample}{rules}", *v.lines()])
    print(text)
    if args.write:
        print(f"wrote {write_verification(args.store, text)}", file=sys.stderr)
    return 0 if v.ok else 1
