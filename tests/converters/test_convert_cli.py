"""``python -m sil_sumo convert|synth|check-replay`` through the real CLI entry point."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from highd_small import write_small

from converters.scenario_files import read_tracks, write_tracks
from sil_sumo import cli

pytestmark = pytest.mark.e2e


@pytest.fixture(autouse=True)
def no_data_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SIL_SUMO_DATA", raising=False)


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cli") / "data"
    assert cli.main(["synth", "highd", "--recording", "25", "--out", str(d), "--duration-s", "20",
                     "--seed", "2"]) == 0
    return d


def test_synth_convert_check(synth_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "highd_25"
    assert cli.main(["convert", "highd", "--data-dir", str(synth_dir), "--recording", "25",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "SYNTHETIC" in text and "PASSED" in text and "p95" in text
    meta = json.loads((out / "meta.json").read_text())
    assert meta["replay_fidelity"]["passed"] and meta["synthetic"] is True
    assert cli.main(["check-replay", str(out), "--json"]) == 0
    fig = json.loads(capsys.readouterr().out)
    assert fig["lane_agreement"] >= 0.999


def test_env_data_dir(synth_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIL_SUMO_DATA", str(synth_dir))
    out = tmp_path / "env_25"
    assert cli.main(["convert", "highd", "--recording", "25", "--out", str(out), "--no-check"]) == 0
    assert (out / "tracks.parquet").is_file()


def test_no_data_dir(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert cli.main(["convert", "highd", "--recording", "25", "--out", str(tmp_path / "x")]) == 2
    assert "SIL_SUMO_DATA" in capsys.readouterr().err


def test_bad_input_exit_2_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    write_small(tmp_path / "data", n=3, frames=20)
    p = tmp_path / "data" / "25_tracks.csv"
    lines = p.read_text().splitlines()
    cells = lines[4].split(",")
    cells[2] = "oops"
    lines[4] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    out = tmp_path / "nets" / "highd_25"
    assert cli.main(["convert", "highd", "--data-dir", str(tmp_path / "data"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert "25_tracks.csv" in err[0] and "line 5" in err[0] and "'x'" in err[0]
    assert "Traceback" not in err[0]
    assert not out.exists() and (not out.parent.exists() or list(out.parent.iterdir()) == [])


def test_check_replay_fails_on_tampered_tracks(synth_dir: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "highd_25"
    assert cli.main(["convert", "highd", "--data-dir", str(synth_dir), "--out", str(out), "--no-check"]) == 0
    t = read_tracks(out / "tracks.parquet")
    t.loc[t.index[::50], "x_m"] += 0.3
    write_tracks(t, out / "tracks.parquet")
    assert cli.main(["check-replay", str(out)]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_check_replay_not_a_scenario(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["check-replay", str(tmp_path)]) == 2
    assert "not a converted scenario" in capsys.readouterr().err


def test_copy_of_scenario_still_replays(synth_dir: Path, tmp_path: Path) -> None:
    """Scenario folders are relocatable (relative paths in the .sumocfg)."""
    out = tmp_path / "a" / "highd_25"
    assert cli.main(["convert", "highd", "--data-dir", str(synth_dir), "--out", str(out), "--no-check"]) == 0
    moved = tmp_path / "b" / "highd_25"
    shutil.copytree(out, moved)
    shutil.rmtree(out)
    assert cli.main(["check-replay", str(moved)]) == 0
