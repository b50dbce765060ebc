"""NGSIM US-101 readers on small hand-made raw and combined files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ngsim_small import LANE_X_FT, T0805_MS, small_rows, vehicle_rows, write_combined, write_raw

from converters import ngsim, us101
from sil_sumo.core.schema import TRACK_COLUMN_NAMES

FT = 0.3048


def test_raw_units_front_to_centre_and_schema(tmp_path: Path) -> None:
    rec = ngsim.read_raw(write_raw(tmp_path / "trajectories-0750am-0805am.txt", small_rows()))
    assert rec.period == "0750am-0805am" and rec.fmt == "raw"
    sm = ngsim.smooth_tracks(rec)
    t = sm.tracks
    assert list(t.columns) == list(TRACK_COLUMN_NAMES)
    v1 = t[t["source_id"] == 1].sort_values("frame")
    assert v1["vehicle_id"].iloc[0] == "n0750_1"
    # front centre: Local_Y -> +x, Local_X -> -y, feet -> metres; straight lines survive smoothing
    k = np.arange(30)
    np.testing.assert_allclose(v1["front_x_m"], (100.0 + 3.0 * k) * FT, atol=1e-9)
    np.testing.assert_allclose(v1["front_y_m"], -LANE_X_FT[1] * FT, atol=1e-9)
    # centre = front - length/2 along the heading (+x, 90 deg)
    np.testing.assert_allclose(v1["heading_deg"], 90.0)
    np.testing.assert_allclose(v1["x_m"], v1["front_x_m"] - 7.5 * FT, atol=1e-9)
    np.testing.assert_allclose(v1["speed_mps"], 30.0 * FT, atol=1e-9)
    np.testing.assert_allclose(v1["accel_mps2"], 0.0, atol=1e-9)
    assert v1["length_m"].iloc[0] == pytest.approx(15.0 * FT)
    assert v1["width_m"].iloc[0] == pytest.approx(6.0 * FT)
    # frames start at 1 (frame 0 is the state before the first SUMO step), 10 Hz
    assert int(t["frame"].min()) == 1
    np.testing.assert_allclose(t["time_s"], t["frame"] * 0.1)
    assert set(t["direction"]) == {"l2r"}
    classes = t.drop_duplicates("source_id").set_index("source_id")["vclass"]
    assert classes[3] == "truck" and classes[1] == "car"


def test_combined_filters_location_and_accepts_spellings(tmp_path: Path) -> None:
    rows = small_rows()
    raw = ngsim.smooth_tracks(ngsim.read_raw(write_raw(tmp_path / "a.txt", rows))).tracks
    path = write_combined(tmp_path / "ngsim.csv", rows,
                          rename={"v_Length": "v_length", "Global_Time": "global_time",
                                  "v_Width": "V_Width"})
    rec = ngsim.read_us101(path)
    assert rec.fmt == "combined"
    comb = ngsim.smooth_tracks(rec).tracks
    assert len(comb) == len(raw)
    np.testing.assert_allclose(comb["x_m"].to_numpy(), raw["x_m"].to_numpy())
    np.testing.assert_allclose(comb["y_m"].to_numpy(), raw["y_m"].to_numpy())


def test_ids_unique_across_periods(tmp_path: Path) -> None:
    # vehicle id 7 appears in both periods (NGSIM reuses ids)
    rows = vehicle_rows(7, 2, 20) + vehicle_rows(7, 4, 20, t0_ms=T0805_MS, y0_ft=500.0)
    path = write_combined(tmp_path / "ngsim.csv", rows)
    a = ngsim.smooth_tracks(ngsim.read_combined(path, "0750am-0805am")).tracks
    b = ngsim.smooth_tracks(ngsim.read_combined(path, "0805am-0820am")).tracks
    assert set(a["vehicle_id"]) == {"n0750_7"} and set(b["vehicle_id"]) == {"n0805_7"}
    assert set(a["dataset_lane"]) == {2} and set(b["dataset_lane"]) == {4}
    assert ngsim.read_combined(path).period == "0750am-0805am"  # default: the first period


def test_smoothing_reduces_noise(tmp_path: Path) -> None:
    rows = vehicle_rows(1, 3, 120, noise_ft=1.0, seed=3)
    t = ngsim.smooth_tracks(ngsim.read_raw(write_raw(tmp_path / "n.txt", rows))).tracks
    k = np.arange(120)
    true_x, true_y = (100.0 + 3.0 * k) * FT, -LANE_X_FT[3] * FT
    raw_x = np.array([r["Local_Y"] for r in rows]) * FT
    raw_err = np.sqrt(np.mean((raw_x - true_x) ** 2))
    sm_err = np.sqrt(np.mean((t["front_x_m"].to_numpy() - true_x) ** 2))
    assert sm_err < 0.6 * raw_err
    raw_speed = np.diff(raw_x) / 0.1
    assert np.std(t["speed_mps"].to_numpy()) < 0.3 * np.std(raw_speed)
    raw_y = -np.array([r["Local_X"] for r in rows]) * FT
    assert np.sqrt(np.mean((t["front_y_m"].to_numpy() - true_y) ** 2)) < 0.6 * np.sqrt(
        np.mean((raw_y - true_y) ** 2))


def test_broken_tracks_dropped_and_counted(tmp_path: Path) -> None:
    gap = [r for r in vehicle_rows(2, 2, 40) if r["Frame_ID"] != 20]
    short = vehicle_rows(3, 3, 10)
    jump = vehicle_rows(4, 4, 40)
    for r in jump[25:]:
        r["Local_Y"] += 60.0  # an 18 m teleport
    rows = vehicle_rows(1, 1, 40) + gap + short + jump
    sm = ngsim.smooth_tracks(ngsim.read_raw(write_raw(tmp_path / "b.txt", rows)))
    assert sm.vehicles_read == 4
    assert sm.dropped == {"frame_gap": 1, "too_short": 1, "jump": 1}
    assert set(sm.tracks["source_id"]) == {1}


def test_lane_widths_put_centres_exactly() -> None:
    centres = np.array([-1.8, -5.6, -9.2, -12.9, -16.5, -20.1])
    w = us101.lane_widths_from_centres(centres, 3.66)
    edges = centres[0] + w[0] / 2 - np.r_[0.0, np.cumsum(w)]
    np.testing.assert_allclose(0.5 * (edges[:-1] + edges[1:]), centres, atol=1e-9)
    assert np.all((w > 3.0) & (w < 4.5))


def test_lane_assignment_matches_default_layout() -> None:
    L = us101.default_layout()
    lane5_y, aux_y = L.main_centre_y_m[4], L.aux_centre_y_m
    x = np.array([50.0, 200.0, 200.0, 500.0, 10.0, 600.0])
    y = np.array([lane5_y, aux_y, L.main_centre_y_m[0], lane5_y,
                  L.on_ramp_shape[0][1], L.off_ramp_shape[-1][1]])
    edge, idx = us101.assign_lanes(x, y, L)
    assert list(edge) == ["main_in", "weave", "weave", "main_out", "on_ramp", "off_ramp"]
    assert list(idx) == [0, 0, 5, 0, 0, 0]
    for e, i in zip(edge, idx):
        assert us101.sumo_lane_of(e, us101.lane_id_of(e, int(i))) == i


def test_raw_file_is_one_period_even_if_a_track_starts_early(tmp_path: Path) -> None:
    # vehicle 1 starts 2 s before 08:05 in the 08:05 file: it belongs to that file's period
    early = vehicle_rows(1, 2, 40, t0_ms=T0805_MS - 2000)
    rows = early + vehicle_rows(2, 3, 40, t0_ms=T0805_MS)
    path = write_raw(tmp_path / "trajectories-0805am-0820am.txt", rows)
    rec = ngsim.read_raw(path)
    assert rec.period == "0805am-0820am" and len(rec.rows) == 80
    t = ngsim.smooth_tracks(rec).tracks
    assert set(t["vehicle_id"]) == {"n0805_1", "n0805_2"}
    # frames follow Global_Time: vehicle 2 starts 20 frames (2 s) after vehicle 1
    first = t.groupby("vehicle_id")["frame"].min()
    assert first["n0805_1"] == 1 and first["n0805_2"] == 21
    # without the period in the file name: the period most vehicles start in
    more = rows + vehicle_rows(3, 4, 40, t0_ms=T0805_MS + 5000)
    assert ngsim.read_raw(write_raw(tmp_path / "x.txt", more)).period == "0805am-0820am"


def test_combined_rows_in_any_order(tmp_path: Path) -> None:
    # the combined CSV is a database export: its row order is not meaningful
    rows = small_rows()
    shuffled = [rows[i] for i in np.random.default_rng(1).permutation(len(rows))]
    a = ngsim.smooth_tracks(ngsim.read_us101(write_combined(tmp_path / "a.csv", rows))).tracks
    b = ngsim.smooth_tracks(ngsim.read_us101(write_combined(tmp_path / "b.csv", shuffled))).tracks
    np.testing.assert_allclose(a["x_m"].to_numpy(), b["x_m"].to_numpy())
    assert a["vehicle_id"].tolist() == b["vehicle_id"].tolist()
