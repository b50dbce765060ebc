"""The synthetic stand-in's cache key: a recording or conversion made by another generator
version, seed, duration or congestion level is never reused."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from helpers import ROOT

from converters import synth_highd_params, synth_ngsim_params
from sil_sumo import cache
from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.schema import ScenarioFiles


def _with_congestion(name: str, level: str):
    sc = load_scenario(name)
    return dataclasses.replace(sc, data=dataclasses.replace(sc.data, synthetic_congestion=level))


def test_key_names_generator_version_and_congestion() -> None:
    h = cache.synthetic_source_key(load_scenario("highd_25"))
    assert h == {"generator": "converters.synth_highd", "version": synth_highd_params.GENERATOR_VERSION,
                 "seed": 25, "duration_s": 1020.0, "congestion": "none",
                 "params_sha256": synth_highd_params.params_digest(synth_highd_params.SynthHighDParams())}
    n = cache.synthetic_source_key(load_scenario("ngsim_us101"))
    assert n["version"] == synth_ngsim_params.GENERATOR_VERSION and n["congestion"] == "none"
    jam = cache.synthetic_source_key(_with_congestion("highd_25", "jam"))
    stems = {cache._synthetic_stem(k) for k in (h, jam)}
    assert len(stems) == 2 and all(synth_highd_params.GENERATOR_VERSION in s for s in stems)


#: A marker as the current generator writes it for highd_25 (the tests change one field).
def _current() -> dict:
    key = cache.synthetic_source_key(load_scenario("highd_25"))
    return {k: key[k] for k in ("version", "seed", "duration_s", "congestion", "params_sha256")}


@pytest.mark.parametrize("change, why", [
    ({"version": "1.0.0", "congestion": None}, "version"),       # the old jammy generator
    ({"congestion": "jam"}, "congestion"),
    ({"seed": 7}, "seed"),
    ({"duration_s": 600.0}, "duration_s"),
    ({"params_sha256": "0" * 64}, "params_sha256"),              # a parameter changed
])
def test_stale_conversion_is_detected(tmp_path: Path, change: dict, why: str) -> None:
    key = cache.synthetic_source_key(load_scenario("highd_25"))
    files = ScenarioFiles(tmp_path / "highd_25-synthetic")
    files.root.mkdir()
    old = {k: v for k, v in {**_current(), **change}.items() if v is not None}
    files.meta.write_text(json.dumps({"source": {"synthetic_generator": old}}))
    assert why in cache._stale_synthetic(files, key)
    files.meta.write_text(json.dumps({"source": {"synthetic_generator": _current()}}))
    assert cache._stale_synthetic(files, key) == ""
    files.meta.write_text(json.dumps({"synthetic_generator": _current()}))     # NGSIM's place in meta.json
    assert cache._stale_synthetic(files, key) == ""


def test_unknown_congestion_in_scenario_is_an_error(tmp_path: Path) -> None:
    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('synthetic_congestion = "none"', 'synthetic_congestion = "heavy"'))
    with pytest.raises(ScenarioError, match="synthetic_congestion"):
        load_scenario(bad)


@pytest.mark.e2e
def test_ensure_converted_regenerates_a_stale_conversion(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("SIL_SUMO_NETS", str(tmp_path))
    sc = load_scenario("highd_25")
    sc = dataclasses.replace(sc, info=dataclasses.replace(sc.info, name="highd_stale"),
                             data=dataclasses.replace(sc.data, synthetic_duration_s=20.0))
    files = cache.ensure_converted(sc, None, quiet=True)
    meta = json.loads(files.meta.read_text())
    assert meta["synthetic_generator"]["congestion"] == "none"
    meta["synthetic_generator"]["version"] = "1.0.0"          # as if made by the old generator
    files.meta.write_text(json.dumps(meta))
    again = cache.ensure_converted(sc, None, quiet=True)
    assert json.loads(again.meta.read_text())["synthetic_generator"]["version"] == \
        synth_highd_params.GENERATOR_VERSION
    digest = synth_highd_params.params_digest(synth_highd_params.SynthHighDParams())[:8]
    assert sorted(p.name for p in (tmp_path / "_synthetic").iterdir()) == \
        [f"highd_25_seed25_20s_none_v{synth_highd_params.GENERATOR_VERSION}_{digest}"]
