"""Shared fixtures: a small synthetic HighD scenario converted once per test session."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def private_dir(tmp_path_factory, variable: str, name: str):
    """A fresh folder put in environment ``variable`` while the fixture lives (then restored)."""
    d = tmp_path_factory.mktemp(name)
    old = os.environ.get(variable)
    os.environ[variable] = str(d)
    yield d
    if old is None:
        os.environ.pop(variable, None)
    else:
        os.environ[variable] = old


@pytest.fixture(scope="session")
def nets_dir(tmp_path_factory) -> Path:
    """A private SIL_SUMO_NETS for the session (the repository's cache is never touched)."""
    yield from private_dir(tmp_path_factory, "SIL_SUMO_NETS", "sumo_nets")


@pytest.fixture(scope="session")
def small_highd(nets_dir) -> Path:
    """A scenario file: highd_25's protocol on a 150 s synthetic recording, 40 s episodes."""
    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    text = text.replace('name = "highd_25"', 'name = "highd_test"')
    text = text.replace("synthetic_duration_s = 1020.0", "synthetic_duration_s = 150.0")
    text = text.replace("time_limit_s = 150.0", "time_limit_s = 40.0")
    text = text.replace("track_length_m = 2100.0", "track_length_m = 900.0")
    path = nets_dir / "highd_test.toml"
    path.write_text(text)
    from sil_sumo.cache import ensure_converted
    from sil_sumo.core.scenario import load_scenario

    ensure_converted(load_scenario(path), None, quiet=True)
    return path
