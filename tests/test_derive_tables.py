"""The figures of results/safety.md and results/paper/README.md equal their derivation from the stores."""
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


def _caught(mod, tmp_path: Path, monkeypatch, capsys, attr: str, old: str, new: str) -> str:
    """``--check`` on a copy of ``mod.<attr>`` with ``old`` replaced by ``new``: must exit 1; its output."""
    text = getattr(mod, attr).read_text(encoding="utf-8")
    wrong = text.replace(old, new, 1)
    assert wrong != text
    bad = tmp_path / "changed.md"
    bad.write_text(wrong, encoding="utf-8")
    monkeypatch.setattr(mod, attr, bad)
    assert mod.main(["--check"]) == 1
    return capsys.readouterr().out


def test_a_changed_figure_is_caught(tmp_path: Path, monkeypatch, capsys) -> None:
    out = _caught(_module(), tmp_path, monkeypatch, capsys, "SAFETY_MD",
                  "NGSIM hybrid from 24 to 17", "NGSIM hybrid from 31 to 17")
    assert "MISSING highd replay from" in out


def test_paper_readme_tables_are_derived(tmp_path: Path, monkeypatch, capsys) -> None:
    """results/paper/README.md says every row of its SIL and baseline tables as derived from the store
    (the first test's --check), and a row with one figure changed is caught."""
    mod = _module()
    row = next(f.text for f in mod.paper_figures() if f.text.startswith("| strict protocol, replay"))
    cell = row.split(" | ")[1]
    line = next(ln for ln in mod.PAPER_MD.read_text(encoding="utf-8").splitlines()
                if ln.replace("**", "").startswith(row.split(" | ")[0]))
    out = _caught(mod, tmp_path, monkeypatch, capsys, "PAPER_MD", line, line.replace(cell, "1" + cell, 1))
    assert "MISSING | strict protocol, replay" in out
