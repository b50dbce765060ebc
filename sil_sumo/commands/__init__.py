"""The CLI's commands: one module per command group, each with ``register(subparsers)``.

``COMMANDS`` names every command, the module that registers it and its one-line help, so that
``python -m sil_sumo --help`` lists them all and ``python -m sil_sumo CMD ...`` imports only
CMD's module (commands import what they use: ``learn`` never pays for libsumo or pandas).
"""
from __future__ import annotations

from typing import NamedTuple


class Command(NamedTuple):
    """One sub-command of ``python -m sil_sumo``."""

    module: str   #: module whose ``register(subparsers)`` adds the command's parser
    help: str     #: one-line help, shown by ``--help`` (the module's parser uses the same text)


#: Every command, in the order ``--help`` lists them.
COMMANDS: dict[str, Command] = {
    "run": Command("sil_sumo.commands.run", "run episodes of one policy on a scenario and print the paper's metrics"),
    "bench": Command("sil_sumo.commands.run", "benchmark: ms per step of bare replay vs the full AV loop"),
    "convert": Command("sil_sumo.commands.convert", "convert a dataset recording into a SUMO scenario folder"),
    "synth": Command("sil_sumo.commands.convert", "generate a synthetic recording in a dataset's exact file format"),
    "check-replay": Command("sil_sumo.commands.convert",
                            "replay a converted scenario with no AV and measure its fidelity"),
    "learn": Command("sil_sumo.commands.learn", "learn rules with the ILP learner (Popper task folders)"),
    "explain": Command("sil_sumo.commands.explain", "print a stored decision and its scene (needs run --explain)"),
    "train": Command("sil_sumo.commands.train",
                     "train a neural imitation baseline (dnnil, bcmdn, gail) from the recordings"),
    "attach": Command("sil_sumo.commands.attach", "let SIL drive one vehicle of your own SUMO study"),
    "experiment": Command("sil_sumo.commands.experiment", "reproduce the paper's experiment (Table tabresults)"),
    "report": Command("sil_sumo.commands.experiment",
                      "re-render an experiment's table and figures from its stored rows"),
    "verify": Command("sil_sumo.commands.verify",
                      "rerun a sample of a result store's keys with the installed code and compare the rows"),
    "suite": Command("sil_sumo.commands.suite",
                     "run a scenario suite (critical: cut-in, cut-out, braking, merge...) with pass maps"),
    "stats": Command("sil_sumo.commands.stats",
                     "traffic statistics of a converted scenario (flow, speeds, lane changes, headways)"),
}


def help_of(name: str) -> str:
    """The one-line help of command ``name`` (for its module's ``add_parser``)."""
    return COMMANDS[name].help
