"""Hand-edited or corrupt files give one line naming the file, row and field, everywhere:
explanation records, experiment.json, steps/*.parquet and tracks.parquet."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from helpers import cli_here, one_line

from sil_sumo.metrics import EpisodeResult

GOOD = {"t": 1.0, "lane": 1, "target_lane": 1, "speed_mps": 30.0, "accel_mps2": 0.0, "lane_action": "LK",
        "phase": "FOLLOW_UP", "scene": {}}


@pytest.mark.parametrize("record, field", [
    ({k: v for k, v in GOOD.items() if k != "t"}, "field 't': missing"),
    ({k: v for k, v in GOOD.items() if k != "lane"}, "field 'lane': missing"),
    ([1.0, 2], "not a step record"),
    (dict(GOOD, scene={"front": {"id": "x"}}), "field 'scene'"),
])
def test_a_hand_edited_explanation_record_is_one_line(tmp_path: Path, record, field: str,
                                                      capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / "explanations"
    d.mkdir()
    (d / "highd_25__l2r_replay_sil_s0_e0.jsonl").write_text(json.dumps(GOOD) + "\n" + json.dumps(record) + "\n")
    code, err = cli_here(capsys, "explain", "--run", str(tmp_path), "--episode", "0", "--time", "1")
    msg = one_line(err)
    assert code == 2 and "line 2" in msg and field in msg, msg


def _store(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    row = EpisodeResult("highd_25", "l2r", "replay", "keep", 0, 0, distance_m=10.0, time_s=1.0, wall_s=1.0).row()
    (out / "episodes.jsonl").write_text(json.dumps(row) + "\n")


def test_an_experiment_json_holding_a_list_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _store(tmp_path)
    (tmp_path / "experiment.json").write_text("[1, 2]\n")
    code, err = cli_here(capsys, "report", str(tmp_path), "--no-figures")
    assert code == 2 and "experiment.json: not a manifest" in one_line(err)


def test_a_corrupt_steps_parquet_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _store(tmp_path)
    (tmp_path / "steps").mkdir()
    (tmp_path / "steps" / "highd_25__l2r_replay_sil_s0_e0.parquet").write_bytes(b"PAR1 not really")
    code, err = cli_here(capsys, "report", str(tmp_path))
    assert code == 2 and "highd_25__l2r_replay_sil_s0_e0.parquet: corrupt or unreadable parquet" in one_line(err)


def test_a_corrupt_tracks_parquet_is_one_line_in_stats_and_check_replay(small_highd: Path, nets_dir: Path,
                                                                        tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "highd_test-synthetic"
    shutil.copytree(nets_dir / "highd_test-synthetic", folder)
    good = (folder / "tracks.parquet").read_bytes()
    (folder / "tracks.parquet").write_bytes(good[: len(good) // 2])
    for cmd in (["stats", str(folder)], ["check-replay", str(folder)]):
        code, err = cli_here(capsys, *cmd)
        assert code == 2 and "tracks.parquet: corrupt or unreadable parquet" in one_line(err), cmd
