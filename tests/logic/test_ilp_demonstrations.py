"""Rules from demonstrations: converted tracks -> labelled states -> Popper tasks -> MDL rules."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sil_sumo.cli import main as cli_main
from sil_sumo.core.schema import TRACK_COLUMN_NAMES
from sil_sumo.logic.demonstrations import DemoParams, extract_samples, learn_from_tracks
from sil_sumo.logic.task import load_task

STEP = 0.04


def _tracks(folder: Path) -> Path:
    """Three lanes (index 0 = right), 10 s at 25 Hz: an ego that changes left at t = 5 s behind
    a slow leader, a leader 30 m ahead in its lane, a car alongside on the right."""
    rows = []
    frames = np.arange(0, 250)
    for vid, lane0, x0, v, lc_frame in (("ego", 1, 0.0, 30.0, 125), ("lead", 1, 30.0, 25.0, None),
                                        ("side", 0, 0.5, 30.0, None)):
        for f in frames:
            lane = lane0 if lc_frame is None or f < lc_frame else lane0 + 1
            x = x0 + v * f * STEP
            y = -10.0 + 3.75 * lane
            accel = -2.0 if vid == "ego" and 50 <= f < 60 else 0.0
            rows.append({"vehicle_id": vid, "source_id": 1, "frame": int(f), "time_s": f * STEP,
                         "x_m": x, "y_m": y, "front_x_m": x + 2.25, "front_y_m": y,
                         "heading_deg": 90.0, "speed_mps": v, "accel_mps2": accel,
                         "length_m": 4.5, "width_m": 1.9, "vclass": "car", "direction": "l2r",
                         "edge_id": "l2r", "lane_index": lane, "dataset_lane": lane})
    folder.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)[list(TRACK_COLUMN_NAMES)]
    df.to_parquet(folder / "tracks.parquet")
    (folder / "meta.json").write_text(json.dumps({"step_length_s": STEP, "synthetic": True,
                                                  "geometry": {"l2r": {"lane_widths_m": [3.75] * 3}}}))
    return folder


def test_extract_samples_perception_and_labels(tmp_path):
    folder = _tracks(tmp_path / "demo")
    samples, labels, info = extract_samples(folder, DemoParams(sample_period_s=0.4))
    assert info["samples"] == len(samples) > 0
    # ego at frame 100 (sampled: every 10 frames), before its change at frame 125
    ego_rows = [i for i, s in enumerate(samples) if s["front_isBusy"] and s["right_isBusy"]]
    assert ego_rows, "the ego's leader and right neighbour must be perceived"
    s = samples[ego_rows[0]]
    assert s["frontVel_isLower"] and s["right_isValid"] and s["left_isValid"]
    assert sum(labels["llc_taken"]) >= 1 and not any(labels["rlc_taken"])
    assert sum(labels["brake_taken"]) >= 1


def test_learn_from_tracks_writes_popper_tasks(tmp_path):
    folder = _tracks(tmp_path / "demo")
    results, info = learn_from_tracks(folder, tmp_path / "tasks", DemoParams(sample_period_s=0.2))
    heads = {r.head for r in results}
    assert "llc_taken" in heads
    task = load_task(tmp_path / "tasks" / "llc_taken")
    assert task.n_examples == info["samples"]
    for r in results:
        assert r.learned.noisy and r.learned.cost == (r.learned.hypothesis.size if
                                                       r.learned.hypothesis else 0) \
            + r.learned.fp + r.learned.fn


@pytest.mark.e2e
def test_from_tracks_cli_on_converted_scenario(capsys, small_highd, nets_dir):
    # The session's converted synthetic scenario (tests/conftest.py), through the real CLI.
    folder = nets_dir / "highd_test-synthetic"
    assert (folder / "tracks.parquet").is_file()
    assert cli_main(["learn", "--from-tracks", str(folder), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["info"]["samples"] > 1000
    assert {r["head"] for r in rep["results"]} >= {"brake_taken"}
