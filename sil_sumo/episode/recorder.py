"""What an episode writes besides its result row: explanations, collision traces, FCD output.

Nothing is formatted in the hot loop. The last ``TRACE_S`` of decisions live in a ring buffer
and are formatted only when a collision ends the episode (its trace in the row's
``extra['collision']``); every step's decision is kept only with ``--explain`` and written to
``RECORD_DIR/explanations/`` at the end (temp file, then rename); FCD is SUMO's own output.
"""
from __future__ import annotations

import json
from collections import deque
from pathlib import Path
from typing import Any

from sil_sumo.core.decision import Decision
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import SECTORS
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.manoeuvre import AVState
from sil_sumo.metrics import section_key

#: How long before a collision the explanation trace is kept, s.
TRACE_S = 3.0

#: One step as kept: (t, decision, perception, lane, target lane, speed, x, y).
Item = tuple[float, Decision, Perception, int, int, float, float, float]


def episode_stem(spec: EpisodeSpec, protocol: str) -> str:
    """The file-name stem of one episode's records."""
    return (f"{spec.direction}_{section_key(spec.mode, protocol)}_{spec.policy}"
            f"_s{spec.seed}_e{spec.episode}")


def fcd_args(spec: EpisodeSpec, protocol: str) -> list[str]:
    """SUMO options writing this episode's FCD output into ``spec.record_dir`` (none unless asked)."""
    if not (spec.fcd and spec.record_dir):
        return []
    fcd = Path(spec.record_dir) / (f"fcd_{spec.direction}_{section_key(spec.mode, protocol)}_{spec.policy}"
                                   f"_s{spec.seed}_e{spec.episode}.xml")
    fcd.parent.mkdir(parents=True, exist_ok=True)
    return ["--fcd-output", str(fcd)]


class Recorder:
    """The ring buffer of recent decisions and, with ``spec.explain``, every decision."""

    def __init__(self, spec: EpisodeSpec, protocol: str, dt_s: float) -> None:
        self.spec = spec
        self.protocol = protocol
        self.trace: deque[Item] = deque(maxlen=int(TRACE_S / dt_s) + 1)
        self.records: list[Item] = []
        self.explain = bool(spec.explain)

    def keep(self, t: float, decision: Decision, perc: Perception, av: AVState) -> None:
        """Keep this step's decision (raw; formatted only when a trace is written)."""
        item = (t, decision, perc, av.lane, av.target_lane, av.speed, av.x, av.y)
        self.trace.append(item)
        if self.explain:
            self.records.append(item)

    def formatted_trace(self) -> list[dict[str, Any]]:
        """The ring buffer's steps, formatted (for a collision's record)."""
        return [format_item(x) for x in self.trace]

    def write(self) -> None:
        """Write every kept step to RECORD_DIR/explanations/<episode>.jsonl (with --explain)."""
        if not (self.explain and self.spec.record_dir):
            return
        out = Path(self.spec.record_dir) / "explanations"
        out.mkdir(parents=True, exist_ok=True)
        name = episode_stem(self.spec, self.protocol) + ".jsonl"
        tmp = out / (name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            for item in self.records:
                f.write(json.dumps(format_item(item)) + "\n")
        tmp.replace(out / name)


def format_item(item: Item) -> dict[str, Any]:
    """One kept step as a JSON-able dict (time, decision, lanes, speed, place, predicates, scene)."""
    t, decision, perc, lane, target, speed, x, y = item
    entry: dict[str, Any] = {
        "t": round(t, 3), "lane_action": decision.lane_action, "phase": decision.phase,
        "accel_mps2": round(float(decision.accel_mps2), 3), "lane": lane, "target_lane": target,
        "speed_mps": round(speed, 3), "x": round(float(x), 2), "y": round(float(y), 2),
        "predicates": list(perc.true_predicates()),
        "scene": {sector: {"id": perc.vehicle_id(sector), "gap_m": round(float(perc.gap_m[i]), 2),
                           "rel_speed_mps": round(float(perc.rel_speed_mps[i]), 2)}
                  for i, sector in enumerate(SECTORS) if perc.present[i]},
    }
    if decision.explanation is not None:
        entry["explanation"] = str(decision.explanation)
        if hasattr(decision.explanation, "as_dict"):
            entry["decision"] = decision.explanation.as_dict()
    return entry
