"""Helpers the fault tests share: the CLI in this process, and its one-line error."""
from __future__ import annotations

import pytest


def cli_here(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str]:
    """The CLI in this process (for refusals that happen before any simulation starts): exit code, stderr."""
    from sil_sumo.cli import main

    code = main(list(args))
    return code, capsys.readouterr().err


def one_line(err: str) -> str:
    """The one ``error: ...`` line of ``err``; fails on a traceback or more than one error line."""
    lines = [x for x in err.strip().splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]
