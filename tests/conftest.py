"""Shared fixtures: a small synthetic HighD scenario converted once per test session."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
from helpers import scenario_variant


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
    path = scenario_variant(nets_dir / "highd_test.toml", scenario={"name": "highd_test"},
                            data={"synthetic_duration_s": 150.0},
                            episode={"time_limit_s": 40.0, "track_length_m": 900.0})
    from sil_sumo.cache import ensure_converted
    from sil_sumo.core.scenario import load_scenario

    ensure_converted(load_scenario(path), None, quiet=True)
    return path
