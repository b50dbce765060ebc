"""Lanes of a segment: the lane of a centre, and every lane a body reaches into."""
from __future__ import annotations

import numpy as np
import pytest

from sil_sumo.sim.road import Segment


def _segment(flip: bool) -> Segment:
    """Three 3.5 m lanes; ``flip``: lane 0 at the highest y (an r2l carriageway)."""
    y = np.array([0.0, 3.5, 7.0])
    return Segment("e", 0.0, 100.0, -y if flip else y, np.full(3, 3.5), ("e_0", "e_1", "e_2"))


@pytest.mark.parametrize("flip", [False, True])
@pytest.mark.parametrize("lane", [0, 1, 2])
def test_body_lanes_are_the_lanes_each_body_overlaps_by_more_than_the_margin(flip, lane):
    seg = _segment(flip)
    rng = np.random.default_rng(1)
    y = rng.uniform(-4.0, 11.0, 400) * (-1 if flip else 1)
    w = rng.uniform(1.6, 2.6, 400)
    overlap = 0.3
    rows, rel = seg.body_lanes(lane, y, w, overlap)
    assert rows is not None
    assert rel[:400].tolist() == seg.relative_lanes(lane, y).tolist()   # centres first
    got = {(int(r), int(k)) for r, k in zip(rows.tolist(), rel.tolist()) if k != 99}
    want = set()
    for i in range(400):
        for j in range(3):
            lo = seg.lane_centre_y_m[j] - 1.75
            hi = seg.lane_centre_y_m[j] + 1.75
            inside = min(hi, y[i] + w[i] / 2) - max(lo, y[i] - w[i] / 2)
            if inside > overlap or seg.lane_at(y[i]) == j:
                want.add((i, j - lane))
    assert got == want


def test_no_extra_rows_when_every_body_is_inside_its_lane():
    seg = _segment(False)
    rows, rel = seg.body_lanes(0, np.array([0.0, 3.6, 7.4]), np.full(3, 1.9), 0.3)
    assert rows is None and rel.tolist() == [0, 1, 2]
