"""``python -m sil_sumo COMMAND ...``: one entry point, one module per command group.

``sil_sumo.commands.COMMANDS`` lists every command with its module and help. ``--help`` is
built from that table alone; a command imports its own module only, whose ``register(subparsers)``
adds its parser and sets ``func`` (taking the parsed args, returning the exit code).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Sequence

from sil_sumo.commands import COMMANDS
from sil_sumo.core.errors import SilSumoError

#: Errors reported as one line on stderr with exit code 2 (every project error: the converters'
#: ``DatasetError`` too).
USER_ERRORS: tuple[type[BaseException], ...] = (SilSumoError,)
#: The library's loggers and their level by verbosity (-1 ``--quiet``, 0 default, 1 ``-v``):
#: by default the commands' own steps (``sil_sumo``: "converting ...") show and the converters'
#: reading details (``converters``: files read, vehicles kept) only with ``-v``; warnings always.
LOG_LEVELS: dict[str, tuple[int, int, int]] = {
    "sil_sumo": (logging.WARNING, logging.INFO, logging.DEBUG),
    "converters": (logging.WARNING, logging.WARNING, logging.DEBUG),
}


def install_log_handler(verbosity: int) -> None:
    """One stderr handler for the library's loggers, at the levels ``LOG_LEVELS`` gives."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.set_name("sil_sumo.cli")
    for name, levels in LOG_LEVELS.items():
        logger = logging.getLogger(name)
        for old in [h for h in logger.handlers if h.get_name() == "sil_sumo.cli"]:
            logger.removeHandler(old)
        logger.addHandler(handler)
        logger.setLevel(levels[max(-1, min(1, verbosity)) + 1])


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, that command's module registers its full parser, and the
    other commands appear by name and help only (they are not imported)."""
    parser = argparse.ArgumentParser(
        prog="python -m sil_sumo",
        description="SUMO co-simulation of Symbolic Imitation Learning driving policies.")
    talk = parser.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_const", const=1, default=0, dest="verbosity",
                      help="log debug messages of the library too")
    talk.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity",
                      help="log warnings and errors only")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if command in COMMANDS:
        importlib.import_module(COMMANDS[command].module).register(sub)
    for name, cmd in COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=cmd.help, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sil_sumo``: run one command (``argv``, default ``sys.argv[1:]``) and return its
    exit code: 0 done, 1 a failed check or an I/O error, 2 bad input (one ``error:`` line), 130
    interrupted."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        command = next((a for a in argv if not a.startswith("-")), None)
        parser = build_parser(command)   # imports the command (Ctrl-C may come here)
        args = parser.parse_args(argv)
        install_log_handler(args.verbosity)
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
