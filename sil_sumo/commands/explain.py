"""``explain``: the decision of a stored episode at a moment, with the scene around the AV.

Reads what ``run --explain`` stored (``DIR/explanations/<scenario>__<direction>_<mode>_<policy>_s<seed>_e<k>.jsonl``,
one JSON line per step) and prints the step nearest the asked time.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.predicates import SECTORS

_NAME = re.compile(r"^(?:(?P<scenario>[A-Za-z0-9_.-]+)__)?(?P<direction>l2r|r2l)_(?P<mode>[A-Za-z]+(?:-[A-Za-z]+)?)"
                   r"_(?P<policy>\w+)_s(?P<seed>\d+)_e(?P<episode>\d+)\.jsonl$")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("explain", help=help_of("explain"),
                       description="Print the AV's decision at time T of episode K of a run made with "
                                   "--explain: the chosen action, the rules that fired and what they "
                                   "removed, the longitudinal phase, and the vehicles in each sector.")
    p.add_argument("--run", type=Path, required=True, help="the run's output folder (run --out)")
    p.add_argument("--episode", type=int, required=True)
    p.add_argument("--time", type=float, required=True, help="simulation time, s")
    p.add_argument("--direction", choices=("l2r", "r2l"), default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--json", action="store_true", help="print the stored record as JSON")
    p.set_defaults(func=cmd_explain)


def find_record_file(run: Path, episode: int, direction: str | None, seed: int | None) -> Path:
    folder = run / "explanations"
    if not folder.is_dir():
        raise SilSumoError(f"{run}: no explanations stored (run it with --explain)")
    hits = []
    for f in sorted(folder.glob("*.jsonl")):
        m = _NAME.match(f.name)
        if not m or int(m["episode"]) != episode:
            continue
        if direction and m["direction"] != direction or seed is not None and int(m["seed"]) != seed:
            continue
        hits.append(f)
    if not hits:
        raise SilSumoError(f"{folder}: no explanations for episode {episode}"
                           + (f" direction {direction}" if direction else "") + (f" seed {seed}" if seed is not None else ""))
    if len(hits) > 1:
        raise SilSumoError(f"{folder}: episode {episode} is ambiguous ({', '.join(h.name for h in hits)}); "
                           "give --direction and/or --seed")
    return hits[0]


#: Fields of a stored step record and their types (``format_record`` prints them).
RECORD_FIELDS: dict[str, type | tuple[type, ...]] = {
    "t": (int, float), "lane": int, "target_lane": int, "speed_mps": (int, float),
    "accel_mps2": (int, float), "lane_action": str, "phase": str,
}


def check_record(rec: object, where: str) -> dict:
    """``rec`` if it is a step record (an object with every field of its type), else a
    ``SilSumoError`` naming ``where`` (file and line) and the field."""
    if not isinstance(rec, dict):
        raise SilSumoError(f"{where}: not a step record (a JSON object), got {type(rec).__name__}")
    for name, kind in RECORD_FIELDS.items():
        if name not in rec:
            raise SilSumoError(f"{where}, field {name!r}: missing")
        if not isinstance(rec[name], kind) or isinstance(rec[name], bool):
            raise SilSumoError(f"{where}, field {name!r}: wrong type {type(rec[name]).__name__}")
    scene = rec.get("scene", {})
    if not isinstance(scene, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("gap_m"), (int, float))
            and isinstance(v.get("rel_speed_mps"), (int, float)) for v in scene.values()):
        raise SilSumoError(f"{where}, field 'scene': not a map of sector -> {{id, gap_m, rel_speed_mps}}")
    return rec


def nearest(path: Path, time_s: float) -> dict:
    best, best_dt = None, float("inf")
    with open(path, "rb") as f:
        for lineno, raw in enumerate(f, 1):
            where = f"{path}: line {lineno}"
            try:
                rec = check_record(json.loads(raw.decode("utf-8")), where)
            except UnicodeDecodeError as exc:
                raise SilSumoError(f"{where}: not UTF-8 text (byte {exc.start})") from None
            except json.JSONDecodeError as exc:
                raise SilSumoError(f"{where}: not JSON ({exc})") from None
            dt = abs(rec["t"] - time_s)
            if dt < best_dt:
                best, best_dt = rec, dt
    if best is None:
        raise SilSumoError(f"{path}: empty")
    return best


def format_record(rec: dict) -> str:
    lines = [f"t = {rec['t']:.2f} s   AV lane {rec['lane']} -> target {rec['target_lane']}   "
             f"speed {rec['speed_mps']:.2f} m/s   a_x {rec['accel_mps2']:+.2f} m/s^2",
             f"decision: {rec.get('explanation', rec['lane_action'] + ', ' + rec['phase'])}",
             "scene (sector: vehicle, bumper gap, speed relative to the AV):"]
    scene = rec.get("scene", {})
    for sector in SECTORS:
        if sector in scene:
            v = scene[sector]
            lines.append(f"  {sector:>10}: {str(v.get('id') or '?'):<14} gap {v['gap_m']:7.2f} m   dv {v['rel_speed_mps']:+6.2f} m/s")
        else:
            lines.append(f"  {sector:>10}: -")
    preds = rec.get("predicates", [])
    lines.append("true predicates: " + ", ".join(map(str, preds if isinstance(preds, list) else [preds])))
    return "\n".join(lines)


def cmd_explain(args: argparse.Namespace) -> int:
    """``explain``: print a stored decision and its scene (needs ``run --explain``).
    ``args``: the parsed command line; returns the exit code."""
    path = find_record_file(args.run, args.episode, args.direction, args.seed)
    rec = nearest(path, args.time)
    print(json.dumps(rec, indent=2) if args.json else f"{path.name}\n{format_record(rec)}")
    return 0
