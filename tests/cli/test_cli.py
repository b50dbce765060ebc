"""The CLI's command table: ``--help`` from the table alone, and each command imports only its module."""
from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

from sil_sumo.cli import build_parser
from sil_sumo.commands import COMMANDS


def test_every_module_registers_its_commands_with_the_tables_help() -> None:
    for module in sorted({c.module for c in COMMANDS.values()}):
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(module).register(sub)
        helps = {a.dest: a.help for a in sub._choices_actions}
        assert helps, module
        for name, text in helps.items():
            assert name in COMMANDS and COMMANDS[name].module == module, f"{module} registers {name}"
            assert text == COMMANDS[name].help, name
        assert {n for n, c in COMMANDS.items() if c.module == module} == set(helps), module


def _modules_after(command: str | None = None, then: str = "pass") -> set[str]:
    """The modules loaded after building the parser for ``command`` (and running the statements
    ``then``) in a fresh interpreter."""
    code = ("import sys, json; from sil_sumo.cli import build_parser; "
            f"build_parser({command!r}); {then}; print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout))


@pytest.mark.e2e
def test_help_imports_no_command_module_and_learn_no_simulation() -> None:
    loaded = _modules_after()
    assert not {m for m in loaded if m.startswith("sil_sumo.commands.")}
    assert not loaded & {"numpy", "pandas", "libsumo", "torch", "scipy"}
    learn = _modules_after("learn")
    assert "sil_sumo.commands.learn" in learn
    assert not learn & {"pandas", "libsumo", "torch", "scipy", "sil_sumo.commands.run"}


#: Dependencies that take 0.2-2 s to import (tests/test_layers.py LAZY): the fast commands must not load them.
HEAVY = {"pandas", "libsumo", "scipy", "torch", "traci", "matplotlib"}


@pytest.mark.e2e
def test_stats_and_explain_start_without_heavy_imports() -> None:
    """Building the stats and explain parsers, and the synthetic cache key that stats checks on an
    already-converted scenario, load no pandas/libsumo/scipy/torch (nor the generators)."""
    key = ("from sil_sumo import cache; from sil_sumo.core.scenario import load_scenario; "
           "[cache.synthetic_source_key(load_scenario(n)) for n in ('highd_25', 'ngsim_us101')]")
    stats = _modules_after("stats", key)
    assert {"sil_sumo.commands.stats", "sil_sumo.cache", "converters.synth_highd_params"} <= stats
    assert not stats & (HEAVY | {"converters.synth_highd", "converters.synth_ngsim"})
    explain = _modules_after("explain")
    assert "sil_sumo.commands.explain" in explain
    assert not explain & HEAVY


def test_help_lists_every_command(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)


def test_the_library_logs_through_one_stderr_handler_that_quiet_and_verbose_set(capsys) -> None:
    import logging

    from sil_sumo.cli import LOG_LEVELS, install_log_handler

    log = logging.getLogger("converters.highd")
    try:
        install_log_handler(0)          # the commands' steps show, the converters' details not
        logging.getLogger("sil_sumo.cache").info("converting X")
        log.info("wrote scenario X")
        log.debug("detail")
        assert capsys.readouterr().err == "converting X\n"
        install_log_handler(-1)          # --quiet: warnings only, and still one handler
        log.info("wrote scenario X")
        log.warning("SYNTHETIC")
        assert capsys.readouterr().err == "SYNTHETIC\n"
        install_log_handler(1)           # -v
        log.debug("detail")
        assert capsys.readouterr().err == "detail\n"
        assert len(logging.getLogger("converters").handlers) == 1
    finally:
        for name in LOG_LEVELS:
            logger = logging.getLogger(name)
            logger.handlers.clear()
            logger.setLevel(logging.NOTSET)
            logger.propagate = True
