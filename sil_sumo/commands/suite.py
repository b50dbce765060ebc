"""``suite``: scenario suites run with a policy (sub-commands: ``alks``)."""
from __future__ import annotations

import argparse

from sil_sumo.commands import help_of
from sil_sumo.commands.suite_alks import register_alks


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("suite", help=help_of("suite"), description=help_of("suite"))
    suites = p.add_subparsers(dest="suite", required=True, metavar="SUITE")
    register_alks(suites)
