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
    from sil_sumo import cache as sources

    key = sources.synthetic_source_key
    monkeypatch.setattr(sources, "synthetic_source_key", lambda sc: {**key(sc), "seed": 999})
    monkeypatch.setattr(World, "_cache", {})
    with pytest.raises(SilSumoError, match="converted from another synthetic recording .*seed"):
        World.get(str(small_highd))


def test_recorded_vtypes_made_on_demand_have_their_element_s_parameters(small_highd) -> None:
    """SUMO loads one template per group of vTypes; a type made from it on first use has the
    length, width and every other parameter its element in the route file gives."""
    from lxml import etree

    world = World.get(str(small_highd))
    conn = world.start(seed=0, begin_s=10.0, extra=[])
    make = world.demand.type_maker(conn)
    loaded = set(conn.vehicletype.getIDList())
    assert len(world.demand.made) > 10 * sum(1 for t in loaded if t.startswith("__sil_sumo_vtype_"))
    checked = 0
    for _, el in etree.iterparse(str(world.files.routes), tag="vType"):
        tid = el.get("id")
        if checked >= 5 or tid not in world.demand.made:
            continue
        assert tid not in loaded
        make(tid)
        vt = conn.vehicletype
        assert vt.getLength(tid) == float(el.get("length")) and vt.getWidth(tid) == float(el.get("width"))
        assert vt.getMinGap(tid) == float(el.get("minGap")) and vt.getAccel(tid) == float(el.get("accel"))
        assert vt.getDecel(tid) == float(el.get("decel")) and vt.getTau(tid) == float(el.get("tau"))
        assert vt.getVehicleClass(tid) == el.get("vClass") and vt.getSpeedFactor(tid) == 3.0
        assert vt.getMaxSpeed(tid) == float(el.get("maxSpeed"))
        checked += 1
    assert checked == 5
