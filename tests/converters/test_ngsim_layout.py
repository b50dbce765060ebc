"""US-101 layout from evidence: the auxiliary lane and ramps are placed from the data
only with enough rows AND vehicles, else the documented default; vehicles whose Local_X drifts
off every lane are dropped and counted, not fatal; the lane check speaks NGSIM's terms."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from ngsim_small import small_rows, vehicle_rows, write_raw

from converters import ngsim, us101
from converters.errors import DatasetError
from sil_sumo.cli import main

FT = 0.3048


def _main_traffic() -> list[dict]:
    """Three vehicles on each main lane over the whole area (enough for every main lane)."""
    rows: list[dict] = []
    vid = 100
    for lane in range(1, 6):
        for k in range(3):
            rows += vehicle_rows(vid, lane, 200, f0=1 + 5 * k, y0_ft=20.0 + 40.0 * k, speed_ftps=95.0)
            vid += 1
    return rows


def _tracks(rows: list[dict], tmp_path: Path):
    return ngsim.smooth_tracks(ngsim.read_raw(write_raw(tmp_path / "t.txt", rows))).tracks


def test_a_one_vehicle_auxiliary_lane_is_not_evidence(tmp_path: Path) -> None:
    # 11 rows of one vehicle in Lane_ID 6 (the real sample that made a 15.9 m stub): it
    # drives on lane 5 and its last 11 frames are labelled Lane_ID 6.
    one = vehicle_rows(7, 5, 40, y0_ft=500.0)
    for r in one[-11:]:
        r["Lane_ID"], r["Local_X"] = 6, r["Local_X"] + 12.0
    rows = _main_traffic() + one
    t = _tracks(rows, tmp_path)
    src = us101.layout_evidence(t)
    assert src["aux_lane"] == {"lane_id": 6, "rows": 11, "vehicles": 1, "source": "default"}
    assert src["min_rows"] == us101.LAYOUT_EVIDENCE.min_rows and src["min_vehicles"] == 3
    L = us101.layout_from_tracks(t)
    D = us101.default_layout()
    assert (L.merge_x_m, L.diverge_x_m) == (D.merge_x_m, D.diverge_x_m)
    assert L.diverge_x_m - L.merge_x_m == pytest.approx(290.0)


def test_rows_of_many_vehicles_place_the_auxiliary_lane(tmp_path: Path) -> None:
    aux = []
    for k in range(4):        # 4 vehicles x 60 rows on Lane_ID 6 between ~250 and ~400 ft
        aux += vehicle_rows(200 + k, 6, 60, f0=1 + 10 * k, y0_ft=800.0 + 30.0 * k)
    t = _tracks(_main_traffic() + aux, tmp_path)
    assert us101.layout_evidence(t)["aux_lane"]["source"] == "data"
    L = us101.layout_from_tracks(t)
    assert L.merge_x_m == pytest.approx(800.0 * FT, abs=8.0)
    assert L.diverge_x_m > (800.0 + 90.0 + 30 * 6) * FT - 10.0
    # Too few vehicles, however many rows: the default again.
    few = _tracks(_main_traffic() + vehicle_rows(300, 6, 400, y0_ft=300.0) + vehicle_rows(301, 6, 400, y0_ft=350.0),
                  tmp_path)
    src = us101.layout_evidence(few)["aux_lane"]
    assert src["rows"] == 800 and src["vehicles"] == 2 and src["source"] == "default"


@pytest.mark.e2e
def test_drifting_vehicles_are_dropped_and_counted(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # Vehicle 9 drifts from lane 5 steadily right (0.5 ft per frame) to 30 ft beyond it, where
    # neither a lane nor a ramp is: its Local_X says it left the road, its Lane_ID stays 5.
    drifter = vehicle_rows(9, 5, 100, y0_ft=1000.0)
    for i, r in enumerate(drifter[40:]):
        r["Local_X"] += 0.5 * (i + 1)
    src = write_raw(tmp_path / "trajectories-0750am-0805am.txt", _main_traffic() + small_rows() + drifter)
    with caplog.at_level(logging.WARNING, logger="converters.ngsim"):
        files = ngsim.convert(src, tmp_path / "out")
    meta = json.loads(files.meta.read_text())
    assert meta["vehicles_dropped_by_reason"]["off_every_lane"] == 1
    assert 0 < meta["rows_dropped_off_every_lane"] < 60
    assert meta["counts"]["vehicles"] == 15 + 4
    assert meta["us101_layout_source"]["aux_lane"]["source"] == "default"
    text = caplog.text
    assert "drifts off every lane" in text and "aux lane (Lane_ID 6) placed from the default layout" in text
    assert meta["vehicles_dropped"] == 1     # it alone was removed


@pytest.mark.e2e
def test_lane_check_error_in_ngsim_terms_and_tolerance_flag(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    # Lane 3 vehicles 1.5 ft off their lane centre on one half of the road, so the lane's
    # placed centre (one per edge) misses the rows of one edge by ~0.2 m.
    rows = _main_traffic() + small_rows()
    for r in rows:
        if r["Lane_ID"] == 3 and r["Local_Y"] > 700.0:
            r["Local_X"] += 2.0
    src = write_raw(tmp_path / "trajectories-0750am-0805am.txt", rows)
    with pytest.raises(DatasetError, match=r"Lane_ID 3 \(SUMO lane \d of edge \w+\): the mean Local_X .* ft\) "
                                           r"from the lane centre .*--lane-tolerance-m"):
        ngsim.convert(src, tmp_path / "strict", lane_tolerance_m=0.01)
    assert not (tmp_path / "strict").exists()
    files = ngsim.convert(src, tmp_path / "relaxed", lane_tolerance_m=1.0)
    assert json.loads(files.meta.read_text())["counts"]["vehicles"] == 19
    assert main(["convert", "ngsim", "--source", str(src), "--out", str(tmp_path / "cli"),
                 "--no-check", "--lane-tolerance-m", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "Lane_ID 3" in err and "lane markings" not in err
    assert main(["convert", "ngsim", "--source", str(src), "--out", str(tmp_path / "cli"),
                 "--no-check", "--lane-tolerance-m", "-1"]) == 2
