"""Synthetic HighD recordings: exact format, internal consistency, determinism, and END-TO-END
synth -> convert -> check-replay through netconvert and libsumo."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from converters import highd, synth_highd
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.sim.replay import check_replay

pytestmark = pytest.mark.e2e

DURATION_S = 40.0


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("synth")
    synth_highd.write_recording(d, recording=25, seed=7, duration_s=DURATION_S)
    return d


def _read(d: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    return (pd.read_csv(d / "25_tracks.csv"), pd.read_csv(d / "25_tracksMeta.csv"),
            pd.read_csv(d / "25_recordingMeta.csv"))


def test_exact_columns_and_filled(rec: Path) -> None:
    tr, tm, rm = _read(rec)
    assert tuple(tr.columns) == highd.TRACKS_COLUMNS
    assert tuple(tm.columns) == highd.TRACKS_META_COLUMNS
    assert tuple(rm.columns) == highd.RECORDING_META_COLUMNS
    for df in (tr, tm, rm):
        assert not df.isna().any().any()
    assert tr["frame"].min() == 1 and tr["frame"].max() == int(DURATION_S * 25)
    assert set(tm["class"]) == {"Car", "Truck"} and set(tm["drivingDirection"]) == {1, 2}
    assert set(tr["laneId"]) <= {2, 3, 4, 6, 7, 8}
    r = rm.iloc[0]
    assert r["id"] == 25 and r["frameRate"] == 25 and r["numVehicles"] == len(tm)
    assert r["numCars"] + r["numTrucks"] == len(tm)
    assert len(str(r["upperLaneMarkings"]).split(";")) == 4
    marker = json.loads((rec / "25_synthetic.json").read_text())
    assert marker["synthetic"] is True and marker["seed"] == 7


def test_consistency(rec: Path) -> None:
    tr, tm, rm = _read(rec)
    meta = tm.set_index("id")
    # rows grouped by vehicle, consecutive frames, sizes constant and equal to tracksMeta
    assert (tr.groupby("id")["frame"].diff().dropna() == 1).all()
    g = tr.groupby("id")
    assert (g["frame"].min() == meta["initialFrame"]).all() and (g.size() == meta["numFrames"]).all()
    assert (g["width"].first() == meta["width"]).all()
    # direction from the sign of xVelocity (upper = 1 drives -x)
    d = tr["id"].map(meta["drivingDirection"])
    moving = tr["xVelocity"].abs() > 1
    assert ((tr["xVelocity"][moving] > 0) == (d[moving] == 2)).all()
    # laneId is the marking interval that holds the box centre
    up = [float(v) for v in str(rm.iloc[0]["upperLaneMarkings"]).split(";")]
    lo = [float(v) for v in str(rm.iloc[0]["lowerLaneMarkings"]).split(";")]
    marks = {2 + i: (up[i], up[i + 1]) for i in range(3)} | {6 + i: (lo[i], lo[i + 1]) for i in range(3)}
    cy = tr["y"] + tr["height"] / 2
    inside = [marks[lid][0] - 0.01 <= y <= marks[lid][1] + 0.01 for lid, y in zip(tr["laneId"], cy)]
    assert np.mean(inside) == 1.0
    # preceding vehicle: same frame, same lane, ahead; dhw = bumper gap; thw = dhw / |v|
    key = tr.set_index(["frame", "id"])
    has = tr[tr["precedingId"] > 0]
    assert len(has) > 100
    p = key.loc[list(zip(has["frame"], has["precedingId"]))]
    assert (p["laneId"].to_numpy() == has["laneId"].to_numpy()).all()
    sign = np.where(has["id"].map(meta["drivingDirection"]) == 2, 1.0, -1.0)
    ego_front = np.where(sign > 0, has["x"] + has["width"], -has["x"])
    prec_rear = np.where(sign > 0, p["x"].to_numpy(), -(p["x"].to_numpy() + p["width"].to_numpy()))
    assert np.allclose(prec_rear - ego_front, has["dhw"], atol=0.03)
    fast = has["xVelocity"].abs() > 5
    assert np.allclose(has["thw"][fast], (has["dhw"] / has["xVelocity"].abs())[fast], atol=0.02)
    assert np.allclose(has["precedingXVelocity"], p["xVelocity"].to_numpy())
    assert (tr.loc[tr["precedingId"] == 0, ["dhw", "thw", "ttc"]] == 0).all().all()
    # following is the mirror relation of preceding
    f = tr[tr["followingId"] > 0]
    back = key.loc[list(zip(f["frame"], f["followingId"]))]["precedingId"].to_numpy()
    assert np.mean(back == f["id"].to_numpy()) > 0.99
    # left neighbours are on the lane towards the median
    lp = tr[tr["leftPrecedingId"] > 0]
    ln = key.loc[list(zip(lp["frame"], lp["leftPrecedingId"]))]["laneId"].to_numpy()
    expect = np.where(lp["id"].map(meta["drivingDirection"]) == 2, lp["laneId"] - 1, lp["laneId"] + 1)
    assert (ln == expect).all()
    # heterogeneous traffic: trucks slower than cars, some lane changes
    mean_v = meta["meanXVelocity"]
    assert mean_v[meta["class"] == "Truck"].mean() < mean_v[meta["class"] == "Car"].mean() - 3
    assert meta["numLaneChanges"].sum() >= 1


def test_deterministic(rec: Path, tmp_path: Path) -> None:
    synth_highd.write_recording(tmp_path / "a", recording=25, seed=7, duration_s=DURATION_S)
    synth_highd.write_recording(tmp_path / "b", recording=25, seed=8, duration_s=DURATION_S)
    same = (tmp_path / "a" / "25_tracks.csv").read_bytes() == (rec / "25_tracks.csv").read_bytes()
    assert same
    assert (tmp_path / "b" / "25_tracks.csv").read_bytes() != (rec / "25_tracks.csv").read_bytes()


def test_end_to_end_synth_convert_check_replay(rec: Path, tmp_path: Path) -> None:
    files = highd.convert(rec, 25, tmp_path / "highd_25", validate=lambda f: check_replay(f.root))
    meta = json.loads(files.meta.read_text())
    assert meta["synthetic"] is True and "SYNTHETIC" in files.routes.read_text()
    assert "SYNTHETIC" in files.sumocfg.read_text() and "SYNTHETIC" in files.net.read_text()
    assert ".tmp-" not in files.net.read_text()            # no temporary path in the net's header
    import pyarrow.parquet as pq

    assert pq.read_schema(files.tracks).metadata[b"synthetic"] == b"true"
    fig = meta["replay_fidelity"]
    assert fig["passed"], fig
    assert fig["max_position_error_m"] <= 0.05 and fig["lane_agreement"] >= 0.999
    assert fig["presence_agreement"] == 1.0 and fig["extra_vehicle_frames"] == 0
    assert fig["vehicle_frames_checked"] == meta["counts"]["rows"]
    again = check_replay(ScenarioFiles(files.root).root)       # the folder as installed
    assert again["passed"] and again["vehicle_frames_checked"] == fig["vehicle_frames_checked"]
