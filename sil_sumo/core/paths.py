"""Where things live: shipped data and the writable caches (docs/install.md)."""
from __future__ import annotations

import os
from pathlib import Path


def models_root() -> Path:
    """Where checkpoints and extracted datasets go: ``$SIL_SUMO_MODELS`` or the repository's models/."""
    return Path(os.environ.get("SIL_SUMO_MODELS") or Path(__file__).resolve().parents[2] / "models")
