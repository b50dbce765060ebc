"""The RSS agreement study's selection and classification on synthetic rows."""
from __future__ import annotations

from sil_sumo.experiments.agreement import classify, report, select, spec_of


def _row(ep: int, collided: bool, **kw) -> dict:
    base = dict(scenario="highd_25", direction="l2r", mode="replay", protocol="strict", policy="sil", seed=0,
                episode=ep, status="ok", collided=collided, at_fault=False, collision_class="rear_ended" if collided else "",
                collision_with="v1" if collided else "", distance_m=1000.0, inputs={"protocol": "strict"})
    base.update(kw)
    return base


def test_every_collision_and_a_seeded_sample() -> None:
    rows = [_row(e, e % 10 == 0) for e in range(100)] + [_row(200, True, status="failed")]
    a, b = select(rows, 5), select(rows, 5)
    assert [r["episode"] for r in a] == [r["episode"] for r in b]
    hits = [r for r in a if r["collided"]]
    assert [r["episode"] for r in hits] == list(range(0, 100, 10))   # the failed one is left out
    assert len(a) == 15 and len({r["episode"] for r in a}) == 15
    spec = spec_of(a[0])
    assert spec.rss and spec.key() == ("highd_25", "l2r", "replay", "strict", "sil", 0, 0)


def test_classify_and_the_matrix() -> None:
    stored = _row(0, True)
    rerun = dict(stored, rss_created=1, rss_violations=3, extra={
        "rss_collision": {"violated": True, "cause": "av", "since_s": 10.0},
        "collision": {"time_s": 12.0, "geometry": {"time_since_lane_change_s": 2.0, "contact": "longitudinal",
                                                   "ego_speed_mps": 20.0, "closing_speed_mps": 1.0}}})
    c = classify(stored, rerun)
    assert c["reproduced"] and c["rss_responsible"] and c["rss_cause"] == "av" and not c["ours_at_fault"]
    moved = classify(dict(stored, collision_with="v2"), rerun)
    assert not moved["reproduced"]
    quiet = classify(_row(1, False), dict(_row(1, False), rss_created=0, rss_violations=0, extra={}))
    text = report([c, quiet], "cmd", "abc", 1.0, 1)
    assert "| ours: not at fault | 0 | 1 |" in text          # the collision: RSS responsible
    assert "| rear_ended | av | 1 | 2.0 [2.0, 2.0] | 2.0 |" in text
