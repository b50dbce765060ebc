"""Read a result store's rows (episodes.jsonl.gz or episodes.jsonl) for the readers here."""
from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

#: The repository's results folder.
RESULTS = Path(__file__).resolve().parents[2]


def rows(store: Path) -> list[dict[str, Any]]:
    """Every row of a store folder (empty when it has none yet)."""
    for name in ("episodes.jsonl.gz", "episodes.jsonl"):
        f = store / name
        if f.exists():
            with (gzip.open(f, "rt") if name.endswith(".gz") else f.open()) as fh:
                return [json.loads(line) for line in fh]
    return []
