"""HighD reader: columns, coordinate transforms, lane indices in both directions, every bad input."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from highd_small import LANE_Y, vehicles, write_small

from converters import highd
from converters.errors import DatasetError
from sil_sumo.core.schema import TRACK_COLUMN_NAMES


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    write_small(tmp_path, n=6, frames=50)
    return tmp_path


def _tracks(data: Path) -> "object":
    return highd.normalise(highd.read_recording(data, 25))


def test_columns_order_and_ids(data: Path) -> None:
    t = _tracks(data)
    assert tuple(t.columns) == TRACK_COLUMN_NAMES
    assert set(t["vehicle_id"]) == {f"h25_{i}" for i in range(1, 7)}
    assert t["frame"].min() == 1                       # the recording's first frame is step 1
    np.testing.assert_allclose(t["time_s"], t["frame"] / 25.0)
    first = t.groupby("vehicle_id")["frame"].min()
    assert first["h25_2"] - first["h25_1"] == 3        # HighD frame offsets are kept
    assert (t.groupby(["vehicle_id", "frame"]).size() == 1).all()


def test_coordinate_transform(data: Path) -> None:
    raw = highd.read_recording(data, 25).tracks
    t = _tracks(data).set_index(["source_id", "frame"]).sort_index()
    r = raw.iloc[10]
    row = t.loc[(int(r["id"]), int(r["frame"]) - int(raw["frame"].min()) + 1)]
    assert row["x_m"] == pytest.approx(r["x"] + r["width"] / 2)
    assert row["y_m"] == pytest.approx(-(r["y"] + r["height"] / 2))
    assert row["length_m"] == r["width"] and row["width_m"] == r["height"]
    speed = np.hypot(r["xVelocity"], r["yVelocity"])
    assert row["speed_mps"] == pytest.approx(speed)
    # heading from the velocity: vehicle 1 drives -x (direction 1) -> about 270 deg, SUMO y up
    expect = np.degrees(np.arctan2(r["xVelocity"], -r["yVelocity"])) % 360
    assert row["heading_deg"] == pytest.approx(expect)
    h = np.radians(row["heading_deg"])
    assert row["front_x_m"] == pytest.approx(row["x_m"] + row["length_m"] / 2 * np.sin(h))
    assert row["front_y_m"] == pytest.approx(row["y_m"] + row["length_m"] / 2 * np.cos(h))


def test_directions_and_lane_indices_both_ways(tmp_path: Path) -> None:
    write_small(tmp_path, n=6, frames=30, wander_m=0.0)
    t = highd.normalise(highd.read_recording(tmp_path, 25))
    per = t.groupby("source_id").first()
    expected = {2: 0, 3: 1, 4: 2, 8: 0, 7: 1, 6: 2}       # 0 = rightmost in the driving direction
    for v in vehicles(6):
        row = per.loc[v["id"]]
        assert row["direction"] == ("r2l" if v["direction"] == 1 else "l2r")
        assert row["edge_id"] == row["direction"]
        assert row["dataset_lane"] == v["lane"]
        assert row["lane_index"] == expected[v["lane"]]
        assert row["heading_deg"] == pytest.approx(270.0 if v["direction"] == 1 else 90.0)
        assert row["y_m"] == pytest.approx(-LANE_Y[v["lane"]])
        assert row["vclass"] == v["cls"].lower()
    moving = t.groupby("source_id")["x_m"].agg(lambda s: s.iloc[-1] - s.iloc[0])
    assert (moving[per["direction"] == "l2r"] > 0).all() and (moving[per["direction"] == "r2l"] < 0).all()


def test_heading_near_standstill_and_yaw_clamp(data: Path) -> None:
    p = data / "25_tracks.csv"
    _edit_line(p, 2, "xVelocity", "-0.3")           # vehicle 1 (drives -x), almost stopped
    _edit_line(p, 2, "yVelocity", "0.4")
    _edit_line(p, 3, "xVelocity", "-3.0")           # implausible 45 deg yaw from noise
    _edit_line(p, 3, "yVelocity", "3.0")
    t = _tracks(data).set_index(["source_id", "frame"]).sort_index()
    assert t.loc[(1, 1), "heading_deg"] == pytest.approx(270.0)
    assert abs(t.loc[(1, 2), "heading_deg"] - 270.0) == pytest.approx(highd.MAX_YAW_DEG)


def test_lane_layout_from_markings() -> None:
    lay = highd.LaneLayout((1.0, 5.0, 9.0), (12.0, 16.0, 20.0))       # a 2 x 2 location
    lanes = lay.lanes()
    assert sorted(lanes) == [2, 3, 5, 6]
    assert lanes[2][:2] == ("r2l", 0) and lanes[3][:2] == ("r2l", 1)
    assert lanes[6][:2] == ("l2r", 0) and lanes[5][:2] == ("l2r", 1)
    assert lay.carriageway_centre_y("l2r") == -16.0
    np.testing.assert_array_equal(lay.sumo_lane_index("l2r", np.array([-13.0, -19.0, -30.0])), [1, 0, 0])


def test_speed_limit_default_and_given(tmp_path: Path) -> None:
    write_small(tmp_path / "a", speed_limit=-1)
    write_small(tmp_path / "b", speed_limit=33.33)
    assert highd.read_recording(tmp_path / "a", 25).speed_limit_mps == highd.DEFAULT_SPEED_LIMIT_MPS
    assert highd.read_recording(tmp_path / "b", 25).speed_limit_mps == 33.33


# ---------------------------------------------------------------------------- bad input, one each

def _edit_line(path: Path, line: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[line - 1].split(",")
    cells[header.index(column)] = value
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def _raises(data: Path, recording: int = 25) -> DatasetError:
    with pytest.raises(DatasetError) as exc:
        highd.read_recording(data, recording)
    return exc.value


def test_bad_missing_file(data: Path) -> None:
    (data / "25_tracksMeta.csv").unlink()
    e = _raises(data)
    assert e.file.endswith("25_tracksMeta.csv") and "not found" in str(e)


def test_bad_missing_or_renamed_column(data: Path) -> None:
    p = data / "25_tracks.csv"
    p.write_text(p.read_text().replace("xVelocity", "xVel", 1))
    e = _raises(data)
    assert e.file.endswith("25_tracks.csv") and e.line == 1 and e.column == "xVelocity"


def test_bad_non_numeric_cell(data: Path) -> None:
    _edit_line(data / "25_tracks.csv", 7, "x", "12,5abc".replace(",", ""))
    e = _raises(data)
    assert (e.line, e.column) == (7, "x") and "not a number" in str(e)


def test_bad_nan_cell(data: Path) -> None:
    _edit_line(data / "25_tracks.csv", 9, "yVelocity", "")
    e = _raises(data)
    assert (e.line, e.column) == (9, "yVelocity") and "NaN" in str(e)


def test_bad_frames_out_of_order(data: Path) -> None:
    p = data / "25_tracks.csv"
    lines = p.read_text().splitlines()
    lines[4], lines[5] = lines[5], lines[4]           # lines 5 and 6 (same vehicle) swapped
    p.write_text("\n".join(lines) + "\n")
    e = _raises(data)
    assert (e.line, e.column) == (6, "frame") and "out of order" in str(e)


def test_bad_duplicate_id_frame(data: Path) -> None:
    p = data / "25_tracks.csv"
    lines = p.read_text().splitlines()
    lines.insert(8, lines[7])                           # line 8 repeated as line 9
    p.write_text("\n".join(lines) + "\n")
    e = _raises(data)
    assert e.line == 9 and "duplicate (id, frame)" in str(e)


def test_bad_vehicle_with_one_frame(data: Path) -> None:
    p = data / "25_tracks.csv"
    lines = p.read_text().splitlines()
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.split(",")[1] != "3"]
    one = next(ln for ln in lines[1:] if ln.split(",")[1] == "3")
    keep.append(one)
    p.write_text("\n".join(keep) + "\n")
    e = _raises(data)
    assert e.line == len(keep) and e.column == "id" and "fewer than 2 frames" in str(e)


def test_bad_unknown_lane_id(data: Path) -> None:
    _edit_line(data / "25_tracks.csv", 12, "laneId", "5")        # the median between carriageways
    e = _raises(data)
    assert (e.line, e.column) == (12, "laneId") and "unknown lane id 5" in str(e)


def test_bad_lane_of_other_carriageway(data: Path) -> None:
    _edit_line(data / "25_tracks.csv", 3, "laneId", "7")         # vehicle 1 drives on the upper side
    e = _raises(data)
    assert (e.line, e.column) == (3, "laneId")


def test_bad_empty_file(data: Path) -> None:
    (data / "25_tracks.csv").write_text("")
    e = _raises(data)
    assert e.file.endswith("25_tracks.csv") and "empty file" in str(e)


def test_bad_header_only(data: Path) -> None:
    p = data / "25_tracks.csv"
    p.write_text(p.read_text().splitlines()[0] + "\n")
    e = _raises(data)
    assert e.line == 2 and "no data rows" in str(e)


def test_bad_recording_does_not_exist(data: Path) -> None:
    e = _raises(data, recording=7)
    assert "recording 7 does not exist" in str(e) and "25" in str(e)


def test_bad_markings(data: Path) -> None:
    p = data / "25_recordingMeta.csv"
    p.write_text(p.read_text().replace("8.0;11.9;15.8;19.7", "8.0;x;15.8"))
    e = _raises(data)
    assert e.column == "upperLaneMarkings" and e.line == 2


def test_bad_id_not_in_tracks_meta(data: Path) -> None:
    p = data / "25_tracksMeta.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-1]) + "\n")                   # drop vehicle 6's meta row
    e = _raises(data)
    assert e.column == "id" and "has no row" in str(e)
