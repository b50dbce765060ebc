"""What an episode writes besides its result row: explanations, collision traces, FCD output.

Nothing is formatted in the hot loop. The last ``TRACE_S`` of decisions live in a ring buffer
and are formatted only when a collision ends the episode (its trace in the row's
``extra['collision']``); every step's decision is kept only with ``--explain`` and written to
``RECORD_DIR/explanations/`` at the end (temp file, then rename); FCD is SUMO's own output.
"""
from __future__ import annotations

import errno
import hashlib
import json
import re
from collections import deque
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from sil_sumo.core import safe_io
from sil_sumo.core.decision import Decision
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import SECTORS
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.metrics import section_key

#: How long before a collision the explanation trace is kept, s.
TRACE_S = 3.0

#: One step as kept: (t, decision, perception, lane, target lane, speed, x, y).
Item = tuple[float, Decision, Perception, int, int, float, float, float]


#: A scenario key usable as it is in a file name (a shipped name, ``highd_NN``).
_TOKEN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def scenario_token(scenario: str) -> str:
    """``scenario`` as one file-name word: itself when it is a name; a .toml path becomes its
    stem, any other key (a suite's ``alks/4.6_2``) its characters with '/' as '-', plus 8 hex
    digits of the whole key's sha256 (two files with one stem stay apart)."""
    if _TOKEN.fullmatch(scenario) and ".." not in scenario:
        return scenario
    base = Path(scenario).stem if scenario.endswith(".toml") else scenario
    stem = re.sub(r"[^A-Za-z0-9_.-]", "-", base).strip(".-")[:40] or "scenario"
    return f"{stem}-{hashlib.sha256(scenario.encode()).hexdigest()[:8]}"


def episode_stem(spec: EpisodeSpec, protocol: str) -> str:
    """The file-name stem of one episode's records: the whole key, scenario included
    (``SCEN__DIR_SECTION_POLICY_sS_eE``; SECTION is the mode, ``-paper`` for that protocol)."""
    return (f"{scenario_token(spec.scenario)}__{spec.direction}_{section_key(spec.mode, protocol)}"
            f"_{spec.policy}_s{spec.seed}_e{spec.episode}")


def fcd_path(spec: EpisodeSpec, protocol: str) -> Path:
    """Where this episode's FCD output ends up (``RECORD_DIR/fcd_<stem>.xml``)."""
    return Path(spec.record_dir) / f"fcd_{episode_stem(spec, protocol)}.xml"


def _fcd_part(spec: EpisodeSpec, protocol: str) -> Path:
    final = fcd_path(spec, protocol)
    return final.with_name("." + final.name + ".part")


def fcd_args(spec: EpisodeSpec, protocol: str) -> list[str]:
    """SUMO options writing this episode's FCD output (none unless asked): to a temporary file
    beside its final name (never a link), which ``finish_fcd`` checks and renames."""
    if not (spec.fcd and spec.record_dir):
        return []
    part = _fcd_part(spec, protocol)
    part.parent.mkdir(parents=True, exist_ok=True)
    safe_io.check_target(fcd_path(spec, protocol))
    safe_io.check_target(part)
    part.unlink(missing_ok=True)
    return ["--fcd-output", str(part)]


def finish_fcd(spec: EpisodeSpec, protocol: str) -> Path | None:
    """Once SUMO closed it: check the episode's FCD file parses to its end, then rename it to its
    final name. A file SUMO could not write completely (full disk, file size limit) is an
    ``OSError`` (EIO, naming the file): the episode fails outside the policy, exit 1."""
    if not (spec.fcd and spec.record_dir):
        return None
    part, final = _fcd_part(spec, protocol), fcd_path(spec, protocol)
    if not part.exists():
        return None
    try:
        for _ in ElementTree.iterparse(part):
            pass
    except ElementTree.ParseError as exc:
        part.unlink(missing_ok=True)
        raise OSError(errno.EIO, f"SUMO's FCD output is incomplete ({exc}); nothing was kept",
                      str(final)) from None
    safe_io.commit(part, final)
    return final


class Recorder:
    """The ring buffer of recent decisions and, with ``spec.explain``, every decision."""

    def __init__(self, spec: EpisodeSpec, protocol: str, dt_s: float) -> None:
        self.spec = spec
        self.protocol = protocol
        self.trace: deque[Item] = deque(maxlen=int(TRACE_S / dt_s) + 1)
        self.records: list[Item] = []
        self.explain = bool(spec.explain)

    def keep(self, t: float, decision: Decision, perc: Perception, av: AVMotion) -> None:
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
        with safe_io.atomic_open(out / (episode_stem(self.spec, self.protocol) + ".jsonl")) as f:
            for item in self.records:
                f.write(json.dumps(format_item(item)) + "\n")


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
