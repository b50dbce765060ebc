"""``stats``: the traffic statistics on a hand-built track table with known answers, the CLI on
the session's converted scenario, and the synthetic HighD generator's congestion levels."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pandas as pd
import pytest

from converters import traffic_stats
from sil_sumo.cli import main


def _rows(vid: str, direction: str, vclass: str, frames: range, xs: list[float], speed_mps: float,
          lanes: list[int]) -> list[dict]:
    return [{"vehicle_id": vid, "frame": f, "time_s": float(f), "x_m": x, "speed_mps": speed_mps,
             "vclass": vclass, "direction": direction, "lane_index": 0, "dataset_lane": ln}
            for f, x, ln in zip(frames, xs, lanes)]


@pytest.fixture()
def table() -> pd.DataFrame:
    """Step 1 s, frames 0..9. l2r over x 0..90 (section at 45 m): car a at 10 m/s in lane 6 the
    whole time; truck b at 10 m/s from frame 2; car c at 20 m/s, frames 0..4, lane 7 -> 6 at
    frame 2. r2l: car d at 5 m/s from x 90 to 0 in lane 2."""
    rows = (_rows("a", "l2r", "car", range(0, 10), [10.0 * k for k in range(10)], 10.0, [6] * 10)
            + _rows("b", "l2r", "truck", range(2, 10), [10.0 * (k - 2) for k in range(2, 10)], 10.0, [6] * 8)
            + _rows("c", "l2r", "car", range(0, 5), [20.0 * k for k in range(5)], 20.0, [7, 7, 6, 6, 6])
            + _rows("d", "r2l", "car", range(0, 10), [90.0 - 10.0 * k for k in range(10)], 5.0, [2] * 10))
    return pd.DataFrame(rows).sample(frac=1.0, random_state=3)  # order must not matter


def test_known_answers(table: pd.DataFrame) -> None:
    s = traffic_stats.compute(table, step_length_s=1.0)
    assert s["duration_s"] == 10.0 and s["vehicles"] == 4 and s["vehicle_frames"] == 33
    assert s["truck_share"] == 0.25
    assert s["lane_changes"] == 1 and s["lane_changes_per_vehicle"] == 0.25
    # a (36 km/h, 10 frames), b (36, 8) and d (18, 10) are under 60 km/h; c (72, 5) is not
    assert s["slow_share"] == round(28 / 33, 4)
    assert s["vehicles_per_frame"] == {"mean": 3.3, "max": 4}
    l2r, r2l = s["directions"]["l2r"], s["directions"]["r2l"]
    assert l2r["section_x_m"] == 45.0 and r2l["section_x_m"] == 45.0
    # crossings of x = 45 m: c at 2.25 s, a at 4.5 s, b at 6.5 s (all in lane 6); d at 4.5 s
    assert l2r["crossings"] == 3 and l2r["flow_vph"] == 3 / 10 * 3600
    assert r2l["crossings"] == 1 and r2l["flow_vph"] == 360.0
    h = l2r["headway_s"]
    assert h["n"] == 2 and h["p50"] == pytest.approx((2.25 + 2.0) / 2) and h["share_below"] == 0.0
    assert h["mean"] == pytest.approx(2.125, abs=1e-3)
    assert h["p5"] == pytest.approx(2.0 + 0.05 * 0.25, abs=1e-3) and r2l["headway_s"]["n"] == 0
    lane6 = l2r["lanes"]["6"]
    assert lane6["vehicle_frames"] == 21
    assert lane6["speed_mean_kmh"] == pytest.approx((18 * 36 + 3 * 72) / 21, abs=1e-3)
    assert lane6["speed_p5_kmh"] == 36.0 and lane6["speed_p95_kmh"] == 72.0
    assert l2r["lanes"]["7"]["vehicle_frames"] == 2 and l2r["lanes"]["7"]["speed_mean_kmh"] == 72.0
    assert lane6["truck_share_of_frames"] == round(8 / 21, 4)
    assert "flow" in traffic_stats.format_stats(s)


@pytest.mark.e2e
def test_cli_on_converted_scenario(small_highd: Path, nets_dir: Path, capsys: pytest.CaptureFixture) -> None:
    folder = nets_dir / "highd_test-synthetic"
    assert main(["stats", str(folder), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    meta = json.loads((folder / "meta.json").read_text())
    assert s["synthetic"] is True and s["vehicles"] == meta["counts"]["vehicles"]
    assert s["vehicle_frames"] == meta["counts"]["rows"]
    assert set(s["directions"]) == {"l2r", "r2l"}
    assert s["synthetic_generator"]["congestion"] == "none"
    # by scenario file (already converted: no regeneration) and as a table
    assert main(["stats", str(small_highd)]) == 0
    assert "veh/h" in capsys.readouterr().out


def test_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["stats", "no_such_scenario"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err
    (tmp_path / "meta.json").write_text("{}")
    assert main(["stats", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "tracks.parquet" in err and len(err.strip().splitlines()) == 1


def _synthetic_stats(congestion: str, duration_s: float) -> dict:
    from converters import highd, synth_highd
    from converters.scenario_files import read_tracks

    with tempfile.TemporaryDirectory() as d:
        synth_highd.write_recording(Path(d) / "data", recording=25, seed=25, duration_s=duration_s,
                                    congestion=congestion)
        files = highd.convert(Path(d) / "data", 25, Path(d) / "scen", validate=None)
        return traffic_stats.compute(read_tracks(files.tracks), 1 / 25)


@pytest.mark.e2e
def test_synthetic_default_is_free_flow_and_jam_is_congested() -> None:
    free = _synthetic_stats("none", 120.0)
    assert free["slow_share"] < 0.05
    for d in ("l2r", "r2l"):
        assert 2300 <= free["directions"][d]["flow_vph"] <= 4300  # published highD: ~3,300
    assert free["lane_changes_per_vehicle"] < 0.12
    # the bottleneck holds 12 % of the recording (22 s of 180 s; measured 16 % slow frames)
    jam = _synthetic_stats("jam", 180.0)
    assert jam["slow_share"] > 0.08 and jam["slow_share"] > free["slow_share"] + 0.06
    assert jam["speed_mean_kmh"] < free["speed_mean_kmh"]
