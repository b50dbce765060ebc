"""Step suite cases (ids as arguments, e.g. cut_in_left/049) with the hand and the outcome rule
base; print each run's end and the first two steps where their decisions differ."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from sil_sumo.core.paths import default_rules
from sil_sumo.policies import make_policy
from sil_sumo.suite.critical import case_for_spec
from sil_sumo.suite.runtime import CaseEpisode, case_scenario, case_spec

OUTCOME_RULES = Path(__file__).resolve().parents[3] / "rules" / "outcome_rules.pl"


def trace(case: Any, rules: str) -> tuple[list[tuple], Any]:
    """(time s, lane action, phase, accel m/s^2, explanation, perception) per step, and the row."""
    sc = case_scenario(case)
    pol = make_policy("sil", sc, rules=rules)
    ep = CaseEpisode(case, case_spec(case, "sil"), pol, sc)
    obs = ep.start()
    out = []
    while obs is not None:
        d = pol.decide(obs.perception, obs.ego)
        ex = d.explanation.get("explanation") if isinstance(d.explanation, dict) else str(d.explanation)
        out.append((round(obs.time_s, 2), d.lane_action, d.phase, round(d.accel_mps2, 2), ex,
                    obs.perception.describe().replace("\n", "; ")))
        ep.act(d)
        obs = ep.observe()
    return out, ep.finish()


for cid in sys.argv[1:]:
    fam, idx = cid.split("/")
    case = case_for_spec(fam, int(idx), {})
    a, ra = trace(case, str(default_rules()))
    b, rb = trace(case, str(OUTCOME_RULES))
    print(f"== {cid} {dict(case.params)}: hand {ra.end_reason} {ra.collision_class} | "
          f"outcome {rb.end_reason} {rb.collision_class}")
    shown = 0
    for x, y in zip(a, b, strict=False):
        if (x[1], x[2]) != (y[1], y[2]):
            print(f"  t={x[0]} s  {x[5][:220]}")
            print(f"    hand:    {x[1]} {x[2]} a={x[3]}: {x[4]}")
            print(f"    outcome: {y[1]} {y[2]} a={y[3]}: {y[4]}")
            shown += 1
            if shown >= 2:
                break
