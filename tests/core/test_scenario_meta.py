"""``ScenarioMeta``: the typed meta.json, its older layout mapped, and the inputs rows record from it."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from sil_sumo import cache
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.schema import META_LAYOUT, ScenarioFiles, ScenarioMeta
from sil_sumo.experiments.inputs import run_inputs

GEN = {"synthetic": True, "generator": "converters.synth_highd", "version": "2.0.0", "seed": 25,
       "duration_s": 1020.0, "congestion": "none", "params_sha256": "ebaaebbe"}
SOURCES = [{"path": "/d/25_tracks.csv", "file": "25_tracks.csv", "bytes": 10, "sha256": "aa"},
           {"path": "/d/25_tracksMeta.csv", "file": "25_tracksMeta.csv", "bytes": 5, "sha256": "bb"}]

#: A HighD meta.json as the converters wrote it before layout 2 (the keys the readers use).
HIGHD_LAYOUT_1 = {
    "name": "highd_25-synthetic", "dataset": "highd", "synthetic": True, "sources": SOURCES,
    "source": {"recording": 25, "data_dir": "/d", "synthetic_generator": GEN},
    "recording_meta": {"id": 25, "frameRate": 25.0}, "frame_rate_hz": 25.0,
    "dropped_vehicles": {"count": 2, "reasons": {"gap": 2}},
    "geometry": {"l2r": {"lane_widths_m": [3.9, 3.8]}, "r2l": {"lane_widths_m": [3.7]}},
    "converter_version": "1.0.0", "step_length_s": 0.04, "counts": {"vehicles": 7, "rows": 70},
    "duration_s": 1019.96, "replay_fidelity": {"passed": True, "max_position_error_m": 0.0},
}


def _folder(tmp_path: Path, meta: dict) -> ScenarioFiles:
    files = ScenarioFiles(tmp_path / "highd_25-synthetic")
    files.root.mkdir(parents=True)
    files.meta.write_text(json.dumps(meta))
    return files


def test_layout_1_maps_onto_the_typed_fields(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, "sil_sumo")
    files = _folder(tmp_path, HIGHD_LAYOUT_1)
    before = files.meta.read_bytes()
    m = cache.read_meta(files)
    assert m.meta_layout == 1 and m.recording == 25 and dict(m.synthetic_generator) == GEN
    assert m.vehicles_dropped == 2 and dict(m.vehicles_dropped_by_reason) == {"gap": 2}
    assert m.vehicles_read == 9 and m.extra["data_dir"] == "/d" and m.extra["frame_rate_hz"] == 25.0
    assert m.lane_widths_m() == [3.9, 3.8, 3.7] and m.replay_check == "passed"
    assert [s.sha256 for s in m.sources] == ["aa", "bb"]
    cache.read_meta(files)
    err = [r.getMessage() for r in caplog.records]
    assert len(err) == 1 and "older layout 1" in err[0] and str(files.root) in err[0]   # said once
    assert files.meta.read_bytes() == before            # never rewritten
    assert cache._stale_synthetic(files, GEN | {"duration_s": 1020.0}) == ""


def test_layout_2_round_trips_and_rows_record_the_same_inputs(tmp_path: Path) -> None:
    old = ScenarioMeta.from_json(HIGHD_LAYOUT_1)
    new_json = old.to_json()
    assert new_json["meta_layout"] == META_LAYOUT and "source" not in new_json and "dropped_vehicles" not in new_json
    assert new_json["synthetic_generator"] == GEN and new_json["recording"] == 25
    new = ScenarioMeta.from_json(json.loads(json.dumps(new_json)))
    assert new.to_json() == new_json and new.meta_layout == META_LAYOUT
    sc = load_scenario("highd_25")
    a, b = run_inputs(sc, old, "keep", {}), run_inputs(sc, new, "keep", {})
    assert a == b and a["converter_version"] == "1.0.0" and a["replay_check"] == "passed"
    real = ScenarioMeta.from_json({**HIGHD_LAYOUT_1, "synthetic": False})
    assert run_inputs(sc, real, "keep", {})["data"] == "real: /d"


def test_a_field_of_the_wrong_type_is_one_line(tmp_path: Path) -> None:
    files = _folder(tmp_path, {**HIGHD_LAYOUT_1, "step_length_s": "fast"})
    with pytest.raises(SilSumoError, match=r"meta.json: a field has the wrong type"):
        ScenarioMeta.read(files)
    files.meta.write_text("[1, 2]")
    with pytest.raises(SilSumoError, match="corrupt"):
        ScenarioMeta.read(files)
    with pytest.raises(ValueError, match="shadow"):
        ScenarioMeta(extra={"dataset": "x"}).to_json()
