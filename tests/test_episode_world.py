"""World.get never converts: a scenario without its converted cache is a clear error."""
from __future__ import annotations

import pytest

from sil_sumo.core.errors import SilSumoError
from sil_sumo.episode.episode import World


def test_world_get_refuses_an_unconverted_scenario(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("SIL_SUMO_NETS", str(tmp_path))
    monkeypatch.delenv("SIL_SUMO_DATA", raising=False)
    with pytest.raises(SilSumoError, match=r"highd_25: no converted scenario .*`python -m sil_sumo run"):
        World.get("highd_25")
    assert not any(tmp_path.iterdir()), "World.get wrote into the cache"


def test_world_get_refuses_a_stale_synthetic_conversion(small_highd, monkeypatch) -> None:
    """The converted cache of another synthetic recording (here: another seed) is not used."""
    from sil_sumo import sources

    key = sources.synthetic_source_key
    monkeypatch.setattr(sources, "synthetic_source_key", lambda sc: {**key(sc), "seed": 999})
    monkeypatch.setattr(World, "_cache", {})
    with pytest.raises(SilSumoError, match="converted from another synthetic recording .*seed"):
        World.get(str(small_highd))
