"""The US-101 network built by netconvert sits where the recording's lanes are."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ngsim_small import LANE_X_FT, small_rows, vehicle_rows, write_raw

from converters import netbuild, ngsim, us101
from converters.scenario_files import lane_centre_check

FT = 0.3048


@pytest.fixture(scope="module")
def tracks(tmp_path_factory: pytest.TempPathFactory):
    # lanes 1..6 at 12 ft spacing, lane 4 shifted 1 ft right: the network must follow the data
    rows = small_rows() + vehicle_rows(5, 4, 60, y0_ft=50.0) + vehicle_rows(6, 6, 60, y0_ft=900.0)
    for r in rows:
        if r["Lane_ID"] == 4:
            r["Local_X"] += 1.0
    path = write_raw(tmp_path_factory.mktemp("net") / "t.txt", rows)
    t = ngsim.smooth_tracks(ngsim.read_raw(path)).tracks
    return t


@pytest.mark.e2e
def test_lane_centres_follow_the_data(tracks, tmp_path: Path) -> None:
    layout = us101.layout_from_tracks(tracks)
    net = netbuild.build(us101.network_spec(layout), tmp_path / "us101.net.xml")
    shapes = netbuild.lane_shapes(net)
    assert len(shapes["weave"]) == 6 and len(shapes["main_in"]) == 5
    # lane 4 (SUMO index 1 on main_in) centre at the recorded mean: -(42 + 1) ft
    for k in (1, 2, 3, 4, 5):
        sel = tracks["dataset_lane"] == k
        mean_y = float(tracks.loc[sel, "y_m"].mean())
        assert abs(float(shapes["main_in"][5 - k][:, 1].mean()) - mean_y) < 0.3
    assert abs(float(shapes["main_in"][1][:, 1].mean()) + (LANE_X_FT[4] + 1.0) * FT) < 0.3
    edge, lane = us101.assign_lanes(tracks["front_x_m"], tracks["front_y_m"], layout)
    t = tracks.assign(edge_id=edge, lane_index=lane)
    assert lane_centre_check(t, shapes)["passed"]
    assert (us101.lane_ids_of(edge, lane) == t["dataset_lane"].to_numpy()).all()


@pytest.mark.e2e
def test_lane_centre_check_fails_on_a_misplaced_road(tracks, tmp_path: Path) -> None:
    layout = us101.layout_from_tracks(tracks)
    moved = replace(layout, main_in_centre_y_m=tuple(c + 0.6 for c in layout.centres("main_in")))
    net = netbuild.build(us101.network_spec(moved), tmp_path / "moved.net.xml")
    edge, lane = us101.assign_lanes(tracks["front_x_m"], tracks["front_y_m"], layout)
    check = lane_centre_check(tracks.assign(edge_id=edge, lane_index=lane), netbuild.lane_shapes(net))
    assert not check["passed"] and check["max_abs_mean_offset_m"] == pytest.approx(0.6, abs=0.05)


def test_default_layout_geometry() -> None:
    L = us101.default_layout()
    assert L.x_end_m - L.x_start_m == pytest.approx(640.0)
    assert np.allclose(np.diff(L.main_centre_y_m), -12 * FT)
    assert L.x_start_m < L.merge_x_m < L.diverge_x_m < L.x_end_m
    ext = us101.extended(L, 300.0, 200.0)
    assert ext.x_start_m == -300.0 and ext.off_ramp_shape[-1][0] == L.x_end_m + 200.0
