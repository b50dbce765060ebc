"""``python -m sil_sumo COMMAND ...``: one entry point, one module per command group.

Each module in ``COMMAND_MODULES`` defines ``register(subparsers)``, which adds its
sub-commands and sets ``func`` (taking the parsed args, returning the exit code).
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from converters.errors import DatasetError
from sil_sumo.core.errors import SilSumoError

#: Command modules, in the order their commands appear in ``--help``.
COMMAND_MODULES: tuple[str, ...] = (
    "sil_sumo.commands.run",
    "sil_sumo.commands.convert",
    "sil_sumo.commands.learn",
    "sil_sumo.commands.explain",
    "sil_sumo.commands.train",
    "sil_sumo.commands.attach",
    "sil_sumo.commands.experiment",
    "sil_sumo.commands.stats",
)

#: Commands whose module is known without importing every command module: ``python -m
#: sil_sumo learn ...`` then imports only that module (start-up ~0.1 s instead of ~1.3 s, as
#: the other modules pull in pandas/scipy/libsumo). Any other first argument builds the full
#: parser.
FAST_COMMANDS: dict[str, str] = {"learn": "sil_sumo.commands.learn", "stats": "sil_sumo.commands.stats"}

#: Errors reported as one line on stderr with exit code 2.
USER_ERRORS: tuple[type[BaseException], ...] = (SilSumoError, DatasetError)


def build_parser(modules: Sequence[str] = COMMAND_MODULES) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sil_sumo",
        description="SUMO co-simulation of Symbolic Imitation Learning driving policies.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    first = (sys.argv[1:] if argv is None else list(argv))[:1]
    fast = FAST_COMMANDS.get(first[0]) if first else None
    parser = build_parser((fast,) if fast else COMMAND_MODULES)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:   # I/O: full disk, read-only or missing folder... (errno text, exit 1)
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: finished episodes are kept; rerun the same command to resume",
              file=sys.stderr)
        return 130
