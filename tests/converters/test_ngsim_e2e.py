"""End to end through the real dependencies: SUMO-made synthetic US-101 -> convert (netconvert)
-> replay in libsumo (check_replay), plus the synthetic files' format and determinism."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from converters import ngsim, synth_ngsim
from converters.scenario_files import read_tracks
from sil_sumo.sim.replay import check_replay

DURATION_S = 40.0


@pytest.fixture(scope="module")
def synth_raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return synth_ngsim.write_us101(tmp_path_factory.mktemp("synth") / "us101.txt", seed=5,
                                   duration_s=DURATION_S)


def _raw(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, sep=r"\s+", header=None, names=list(ngsim.RAW_COLUMNS))


@pytest.mark.e2e
def test_synthetic_raw_has_every_column_as_defined(synth_raw: Path) -> None:
    d = _raw(synth_raw)
    assert d.shape[1] == 18 and not d.isna().any().any()
    assert set(d["Lane_ID"]) == set(range(1, 9))  # 5 main lanes, auxiliary, both ramps
    assert set(d["v_Class"]) <= {1, 2, 3} and 3 in set(d["v_Class"])
    # Total_Frames = frames of the vehicle; Global_Time = 100 ms per frame
    assert (d.groupby("Vehicle_ID")["Frame_ID"].transform("size") == d["Total_Frames"]).all()
    assert (np.diff(d.sort_values("Frame_ID").drop_duplicates("Frame_ID")["Global_Time"]) == 100).all()
    # Preceding is the next vehicle ahead in the same lane; Space_Headway front to front
    row = d[d["Preceding"] > 0].iloc[0]
    lead = d[(d["Vehicle_ID"] == row["Preceding"]) & (d["Frame_ID"] == row["Frame_ID"])].iloc[0]
    assert lead["Lane_ID"] == row["Lane_ID"]
    assert row["Space_Headway"] == pytest.approx(lead["Local_Y"] - row["Local_Y"], abs=2e-3)
    assert row["Time_Headway"] == pytest.approx(row["Space_Headway"] / row["v_Vel"], rel=1e-3)
    f = d[d["Following"] > 0].iloc[0]
    back = d[(d["Vehicle_ID"] == f["Following"]) & (d["Frame_ID"] == f["Frame_ID"])].iloc[0]
    assert back["Preceding"] == f["Vehicle_ID"]
    # feet: a 640 m study area is ~2100 ft; lanes 12 ft apart
    assert 2000 < d["Local_Y"].max() <= 2101
    assert abs(d[d["Lane_ID"] == 2]["Local_X"].mean() - d[d["Lane_ID"] == 1]["Local_X"].mean() - 12.0) < 0.5
    marker = json.loads(ngsim.synthetic_marker(synth_raw).read_text())
    assert marker["synthetic"] is True and marker["seed"] == 5


@pytest.mark.e2e
def test_synthetic_is_deterministic(synth_raw: Path, tmp_path: Path) -> None:
    again = synth_ngsim.write_us101(tmp_path / "again.txt", seed=5, duration_s=DURATION_S)
    assert again.read_bytes() == synth_raw.read_bytes()


@pytest.mark.e2e
def test_convert_synthetic_and_replay_in_libsumo(synth_raw: Path, tmp_path: Path) -> None:
    out = tmp_path / "ngsim_us101"
    files = ngsim.convert(synth_raw, out, validate=lambda f: check_replay(f.root))
    assert files.exists()
    meta = json.loads(files.meta.read_text())
    fig = meta["replay_fidelity"]
    assert fig["passed"], fig
    assert fig["max_position_error_m"] <= 0.10 and fig["lane_agreement"] >= 0.999
    assert fig["presence_agreement"] == 1.0 and fig["extra_vehicle_frames"] == 0
    assert meta["synthetic"] is True and "SYNTHETIC" in meta["data_origin"]
    assert "SYNTHETIC" in files.routes.read_text()
    assert meta["dataset"] == "ngsim" and meta["period"] == "0750am-0805am"
    assert meta["vehicles_read"] == meta["counts"]["vehicles"] + meta["vehicles_dropped"]
    assert meta["lane_centre_check"]["passed"]
    # the built network: five main lanes, six on the weaving section, both ramps
    geo = meta["geometry"]
    assert geo["main_in"]["lane_count"] == 5 and geo["weave"]["lane_count"] == 6
    assert geo["on_ramp"]["lane_count"] == 1 and geo["off_ramp"]["lane_count"] == 1
    # every lane centre within 0.3 m of the mean recorded lateral position of its Lane_ID
    for lane in meta["us101_lane_centres_by_lane_id"].values():
        assert abs(lane["mean_recorded_y_m"] - lane["lane_centre_y_m"]) <= 0.3
    t = read_tracks(files.tracks)
    assert set(t["edge_id"]) == {"main_in", "weave", "main_out", "on_ramp", "off_ramp"}
    assert t["vehicle_id"].str.match(r"^n0750_\d+$").all()


@pytest.mark.e2e
def test_convert_combined_three_periods(tmp_path: Path) -> None:
    csv = synth_ngsim.write_us101_periods(tmp_path / "ngsim.csv", seed=2, duration_s=30.0,
                                          fmt="combined")[0]
    d = pd.read_csv(csv)
    assert list(d.columns) == list(ngsim.COMBINED_COLUMNS) and set(d["Location"]) == {"us-101"}
    recs = [ngsim.read_us101(csv, p) for p in ngsim.PERIODS]
    ids = [set(r.rows["Vehicle_ID"]) for r in recs]
    assert ids[0] & ids[1]  # ids are reused across periods ...
    tracks = [ngsim.smooth_tracks(r).tracks for r in recs]
    names = [set(t["vehicle_id"]) for t in tracks]
    assert not (names[0] & names[1]) and not (names[1] & names[2])  # ... but unique per period
    files = ngsim.convert(csv, tmp_path / "p2", period="0805am-0820am")
    meta = json.loads(files.meta.read_text())
    assert meta["period"] == "0805am-0820am" and meta["synthetic"] is True
    assert meta["sources"][0]["format"] == "combined"


@pytest.mark.e2e
def test_failed_conversion_leaves_nothing(tmp_path: Path, synth_raw: Path) -> None:
    out = tmp_path / "bad"

    def failing(_files: object) -> dict:
        raise RuntimeError("validation failed")

    with pytest.raises(RuntimeError):
        ngsim.convert(synth_raw, out, validate=failing)
    assert not out.exists() and list(tmp_path.iterdir()) == []
