"""Where sil_sumo's files are: the shipped data it reads and the caches it writes.

This module is the only place that knows (docs/install.md is the user's view of it).

Shipped, read-only (package data, ``sil_sumo/_data/`` in the wheel; in a source checkout those
entries are links to the repository's own ``scenarios/`` and ``rules/``):

- scenario definitions: ``scenarios/*.toml`` -> ``scenarios_dir()``
- the SIL rule base: ``rules/sil_rules.pl`` -> ``default_rules()``

Writable, first match wins (an empty variable counts as unset):

- converted scenarios: ``$SIL_SUMO_NETS``, ``$SIL_SUMO_HOME/sumo_nets``, else ``home()/sumo_nets``
- trained models and their datasets: ``$SIL_SUMO_MODELS``, ``$SIL_SUMO_HOME/models``, else
  ``home()/models``
- results of ``run``/``experiment`` without ``--out``: ``$SIL_SUMO_RESULTS``,
  ``$SIL_SUMO_HOME/results``, else ``results/`` in the current folder (as before)

``home()`` is ``$SIL_SUMO_HOME``; else the repository root when the package runs from a source
checkout (editable install or ``python -m`` from the root: the caches stay where they always were);
else the per-user cache ``$XDG_CACHE_HOME/sil_sumo`` (default ``~/.cache/sil_sumo``), because an
installed package's own folder is not writable, or not meant to be written.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

#: Environment variables that move the writable places (see the module docstring).
HOME_ENV = "SIL_SUMO_HOME"
NETS_ENV = "SIL_SUMO_NETS"
MODELS_ENV = "SIL_SUMO_MODELS"
RESULTS_ENV = "SIL_SUMO_RESULTS"

#: Folder names of the writable places under ``home()``.
NETS_NAME = "sumo_nets"
MODELS_NAME = "models"
RESULTS_NAME = "results"

#: The shipped rule base, inside the rules data folder.
RULES_FILE = "sil_rules.pl"


def _shipped(name: str) -> Path:
    """A shipped data folder (``sil_sumo/_data/<name>``) as a real path, links resolved."""
    return Path(str(resources.files("sil_sumo") / "_data" / name)).resolve()


def scenarios_dir() -> Path:
    """Folder of the shipped scenario definitions (``<name>.toml``)."""
    return _shipped("scenarios")


def default_rules() -> Path:
    """The shipped SIL rule base, produced by ``python -m sil_sumo learn --all``."""
    return _shipped("rules") / RULES_FILE


def checkout_root() -> Path | None:
    """The repository root when the package is imported from a source checkout, else None."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "scenarios").is_dir() and (root / "rules").is_dir():
        return root
    return None


def _env_path(variable: str) -> Path | None:
    value = os.environ.get(variable, "")
    return Path(value).expanduser() if value else None


def user_cache_root() -> Path:
    """The per-user cache of an installed package: ``$XDG_CACHE_HOME/sil_sumo`` or ``~/.cache/sil_sumo``."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "sil_sumo"


def home() -> Path:
    """Root of the writable places: ``$SIL_SUMO_HOME``, the checkout, else the per-user cache."""
    return _env_path(HOME_ENV) or checkout_root() or user_cache_root()


def nets_root() -> Path:
    """Where converted scenarios (and synthetic recordings) are cached."""
    return _env_path(NETS_ENV) or home() / NETS_NAME


def models_root() -> Path:
    """Where checkpoints and extracted training datasets go."""
    return _env_path(MODELS_ENV) or home() / MODELS_NAME


def results_root() -> Path:
    """Default parent of results folders: ``$SIL_SUMO_RESULTS``, ``$SIL_SUMO_HOME/results``, else
    ``results`` relative to the current folder (the user's own output, not a hidden cache)."""
    return _env_path(RESULTS_ENV) or ((_env_path(HOME_ENV) or Path()) / RESULTS_NAME)
