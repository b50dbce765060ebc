"""SIL's one preventable suite collision, cut_in_left/049, end to end through libsumo: avoided
with the opt-in cut-in view, hit without it (the default) (docs/sil_policy.md "Cut-ins")."""
from __future__ import annotations

from dataclasses import replace

import pytest

from sil_sumo.policies.registry import make_policy
from sil_sumo.suite.critical import case_of, find_family
from sil_sumo.suite.runtime import CaseEpisode, case_scenario, case_spec

pytestmark = pytest.mark.e2e


@pytest.mark.parametrize("desired_speed_kmh", [110.0, 130.0])
def test_a_slow_drift_in_is_braked_for_before_it_reaches_the_lane(nets_dir, desired_speed_kmh) -> None:
    # cut_in_left/049: ttc 3.0 s, 0.5 m/s lateral, 20 km/h slower; cc (the careful driver) avoids it.
    case = case_of(find_family("cut_in_left"), 49, desired_speed_kmh)
    assert dict(case.params) == {"ttc_s": 3.0, "lat_speed_mps": 0.5, "dv_kmh": 20.0}
    rows = {}
    for view in (True, False):
        sc = case_scenario(case)
        sc = replace(sc, perception=replace(sc.perception, cut_in_view=view))
        rows[view] = CaseEpisode(case, case_spec(case, "sil"), make_policy("sil", sc), sc).run()
    assert not rows[True].collided and rows[True].end_reason == "time_limit"
    assert rows[True].min_gap_m > 0.0
    # Without the view SIL catches up (h8: its lane is free) until the car is in the lane.
    assert rows[False].collided and not rows[False].at_fault
