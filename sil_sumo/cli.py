"""``python -m sil_sumo COMMAND ...``: one entry point, one module per command group.

``sil_sumo.commands.COMMANDS`` lists every command with its module and help. ``--help`` is
built from that table alone; a command imports its own module only, whose ``register(subparsers)``
adds its parser and sets ``func`` (taking the parsed args, returning the exit code).
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from converters.errors import DatasetError
from sil_sumo.commands import COMMANDS
from sil_sumo.core.errors import SilSumoError

#: Errors reported as one line on stderr with exit code 2.
USER_ERRORS: tuple[type[BaseException], ...] = (SilSumoError, DatasetError)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, that command's module registers its full parser, and the
    other commands appear by name and help only (they are not imported)."""
    parser = argparse.ArgumentParser(
        prog="python -m sil_sumo",
        description="SUMO co-simulation of Symbolic Imitation Learning driving policies.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if command in COMMANDS:
        importlib.import_module(COMMANDS[command].module).register(sub)
    for name, cmd in COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=cmd.help, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser(argv[0] if argv else None)   # imports the command (Ctrl-C may come here)
        args = parser.parse_args(argv)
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
