"""The figures of results/safety.md equal their derivation from the stores."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("derive_tables", ROOT / "benchmarks" / "derive_tables.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["derive_tables"] = mod        # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_safety_md_says_every_derived_figure(capsys) -> None:
    mod = _module()
    assert mod.main(["--check"]) == 0, capsys.readouterr().out
    figs = mod.safety_figures()
    assert len(figs) >= 10 and all(f.source for f in figs)


def test_a_changed_figure_is_caught(tmp_path: Path, monkeypatch, capsys) -> None:
    mod = _module()
    text = mod.SAFETY_MD.read_text(encoding="utf-8")
    wrong = text.replace("NGSIM hybrid from 24 to 17", "NGSIM hybrid from 31 to 17")
    assert wrong != text
    bad = tmp_path / "safety.md"
    bad.write_text(wrong, encoding="utf-8")
    monkeypatch.setattr(mod, "SAFETY_MD", bad)
    assert mod.main(["--check"]) == 1
    assert "MISSING highd replay from" in capsys.readouterr().out
