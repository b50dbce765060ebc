"""``python -m sil_sumo synth ngsim`` / ``convert ngsim``: exit codes, messages, nothing half-written."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from ngsim_small import small_rows, write_raw

from sil_sumo.cli import main


@pytest.mark.e2e
def test_synth_convert_check_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "us101.txt"
    assert main(["synth", "ngsim", "--out", str(src), "--duration-s", "20", "--seed", "4"]) == 0
    assert "SYNTHETIC" in capsys.readouterr().out
    out = tmp_path / "ngsim_us101"
    assert main(["convert", "ngsim", "--source", str(src), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "SYNTHETIC" in text and "PASSED" in text
    assert json.loads((out / "meta.json").read_text())["replay_fidelity"]["passed"]
    assert main(["check-replay", str(out)]) == 0
    assert "PASSED" in capsys.readouterr().out


@pytest.mark.parametrize("mutate", ["nan", "lane", "missing"])
def test_bad_input_exits_2_one_line_no_output(tmp_path: Path, mutate: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    src = write_raw(tmp_path / "trajectories-0750am-0805am.txt", small_rows())
    lines = src.read_text().splitlines()
    cells = lines[4].split()
    if mutate == "nan":
        cells[4] = "nan"
    elif mutate == "lane":
        cells[13] = "12"
    lines[4] = " ".join(cells)
    src.write_text("\n".join(lines) + "\n")
    if mutate == "missing":
        src = tmp_path / "nothing.txt"
    out = tmp_path / "scenario"
    assert main(["convert", "ngsim", "--source", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and str(src) in err
    if mutate != "missing":
        assert "line 5" in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [src.name] if mutate != "missing" else ["trajectories-0750am-0805am.txt"])


def test_period_that_does_not_exist_is_rejected(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = write_raw(tmp_path / "t.txt", small_rows())
    out = tmp_path / "scenario"
    assert main(["convert", "ngsim", "--source", str(src), "--period", "0900am-0915am",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0900am-0915am" in err and "does not exist" in err
    assert not out.exists()
