"""Labels of the same rollouts with the TTC surrogate and with RSS as the danger criterion
(a states file written with ``--danger rss``, path as the argument): counts and agreement."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from sil_sumo.episode.outcomes import OUTCOME_HEADS, OutcomeParams, Rollout, label_state
from sil_sumo.experiments.outcome_rules import read_states


def rollout(d: dict) -> Rollout:
    kw = {k: (math.inf if v is None and k.startswith("min_") else v) for k, v in d.items()}
    return Rollout(**kw)


states, info = read_states(Path(sys.argv[1]))
ttc = OutcomeParams(**{**info["params"], "danger_by": "ttc"})
rss = OutcomeParams(**{**info["params"], "danger_by": "rss"})
where = ", ".join(f"{k}: {v['states']}" for k, v in info["scenarios"].items())
print(f"{len(states)} states ({where})")
created = sum(1 for s in states for r in s["rollouts"].values() if (r.get("rss_created") or 0) > 0)
print(f"rollouts in which the AV created an RSS-dangerous situation: {created} of "
      f"{sum(len(s['rollouts']) for s in states)}")
for head in OUTCOME_HEADS:
    a = [label_state(s["predicates"], {k: rollout(v) for k, v in s["rollouts"].items()}, ttc)[head] for s in states]
    b = [label_state(s["predicates"], {k: rollout(v) for k, v in s["rollouts"].items()}, rss)[head] for s in states]
    both = sum(x == y for x, y in zip(a, b, strict=True))
    print(f"{head}: TTC label positive {sum(a)}, RSS label positive {sum(b)}, agree on {both} of {len(a)}; "
          f"TTC-only {sum(x and not y for x, y in zip(a, b, strict=True))}, "
          f"RSS-only {sum(y and not x for x, y in zip(a, b, strict=True))}")
