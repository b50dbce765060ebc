"""The collision monitor's cut-in attribution: a leader that came from the side too close for the
AV to avoid it at its braking limits is the other's fault (ngsim_us101 replay s2/e0)."""
from __future__ import annotations

import numpy as np
import pytest

from sil_sumo.core.params import AVParams, LongitudinalParams, PerceptionParams
from sil_sumo.core.perception import Ego, Neighbours, perceive
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.episode.monitor import CollisionMonitor, unavoidable_gap_m
from sil_sumo.sim.traffic import VehiclesAround

AV = AVParams()
LON = LongitudinalParams()
DT = 0.1


def _hit_after_a_cut_in(gap_m: float, closing_mps: float) -> str:
    """A car in the front-right sector moves into the AV's lane ``gap_m`` ahead, ``closing_mps``
    slower, and is hit 1 s later: the class of record."""
    perc_p = PerceptionParams()
    mon = CollisionMonitor(AV, perc_p.safe_distance_m, LON, 1.0, None, 0.0, DT)
    v = 30.0
    ds = gap_m + AV.length_m
    ego = Ego(v, AV.length_m, AV.width_m, left_valid=True, right_valid=True)
    for t, rel in ((0.0, -1), (DT, 0)):          # front-right, then in the AV's lane
        nb = Neighbours(np.array([ds]), np.array([-3.5 * (rel != 0)]), np.array([rel]),
                        np.array([v - closing_mps]), np.array([AV.length_m]), np.array([AV.width_m]), ("car",))
        mon.track_front(perceive(ego, nb, perc_p), nb.ids, t)
    av = AVMotion(x=0.0, y=0.0, speed=v, v_lat=0.0, accel=-8.0, lane=1, origin_lane=1, target_lane=1, changing=False)
    cols = (4.4, 0.1, 90.0, v - closing_mps, 0.0, AV.length_m, AV.width_m)   # x, y, heading, speed, ...
    hit = VehiclesAround(("car",), *(np.array([c], float) for c in cols), np.ones(1, bool))
    rec = mon.record(av, hit, 0, 90.0, 1.0, [])
    assert rec.other_id == "car" and rec.detail["class"] == rec.kind and rec.at_fault == (rec.kind != "other_cut_in")
    return rec.kind


@pytest.mark.parametrize("closing", [2.0, 8.0, 16.4])
def test_a_cut_in_the_av_could_not_avoid_is_the_other_s_fault(closing: float) -> None:
    need = unavoidable_gap_m(closing, LON, DT)
    gap = max(PerceptionParams().safe_distance_m, need)
    assert _hit_after_a_cut_in(gap - 0.5, closing) == "other_cut_in"
    assert _hit_after_a_cut_in(gap + 0.5, closing) == "into_leader"


def test_the_case_of_record() -> None:
    # ngsim_us101 replay s2/e0: cut in 17.4 m ahead, 16.4 m/s slower; the AV needed 22.7 m.
    assert unavoidable_gap_m(16.4, LON, DT) > 17.4
    assert _hit_after_a_cut_in(17.4, 16.4) == "other_cut_in"
