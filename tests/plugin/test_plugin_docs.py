"""The plug-in page's example (docs/plugin.md) runs exactly as written (own process:
libsumo is per process)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from helpers import ROOT


def _example() -> str:
    text = (ROOT / "docs" / "plugin.md").read_text(encoding="utf-8")
    section = text.split("# Plug SIL into your SUMO study", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_example_is_short() -> None:
    lines = [ln for ln in _example().splitlines() if ln.strip()]
    assert len(lines) <= 11


def test_example_runs_as_written(tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text(_example(), encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    # It printed the lane changes SIL made, each with its explanation (the merge off the
    # on-ramp's acceleration lane at least: the learned mandatory-merge rule h15/h16, or a
    # route change where SUMO's route asks for one).
    changes = [ln for ln in done.stdout.splitlines() if "LLC" in ln or "RLC" in ln]
    assert changes and any("(h15)" in ln or "(h16)" in ln or "route" in ln for ln in changes), done.stdout[-2000:]
