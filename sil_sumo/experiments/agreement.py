"""RSS responsibility against our own at-fault classifier, on the stored strict SIL episodes.

The stores under ``results/safety/*/episodes.jsonl.gz`` hold SIL episodes with their keys.
Every collision episode, plus a seeded sample of the others, is run again with the RSS judge on
(``EpisodeSpec.rss``; the same spec otherwise, so the same episode) into a result store of its
own (resume, lock, inputs as for ``run``). Then, per collision:

- ours: ``at_fault`` from ``sil_sumo.episode.monitor`` / ``sil_sumo.sim.collision``;
- RSS: the pair with the vehicle hit (``extra['rss_collision']``): responsible when the AV left
  the proper response in the dangerous period that ended in the collision (``violated``; RSS's
  rule: the accident is the fault of whoever did not respond properly), and who caused that
  dangerous period (``cause``: the AV's own action, the other's, both, or unknown).

    python -m sil_sumo.experiments.agreement [--sample 150] [--workers 2] [--out results/rss_agreement]

writes ``results/rss_agreement.md``: the matrices, each disagreement listed, the command and
the commit.
"""
from __future__ import annotations

import argparse
import gzip
import json
import shlex
import subprocess
import sys
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sil_sumo.core.paths import results_root
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.batch import execute
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import episode_key

#: Seed of the sample of episodes without a collision.
SAMPLE_SEED = 21


def stored_rows(root: Path) -> list[dict[str, Any]]:
    """Every row of ``root/*/episodes.jsonl.gz`` (read only: the stores are left as they are)."""
    rows = []
    for path in sorted(root.glob("*/episodes.jsonl.gz")):
        with gzip.open(path, "rt", encoding="utf-8") as f:
            rows += [json.loads(line) for line in f if line.strip()]
    return rows


def select(rows: Sequence[dict[str, Any]], sample: int, seed: int = SAMPLE_SEED) -> list[dict[str, Any]]:
    """Every ok collision row, then ``sample`` other ok rows drawn with ``seed`` (key order)."""
    ok = sorted((r for r in rows if r["status"] == "ok"), key=episode_key)
    hits = [r for r in ok if r["collided"]]
    rest = [r for r in ok if not r["collided"]]
    rng = np.random.default_rng(seed)
    pick = sorted(rng.choice(len(rest), size=min(sample, len(rest)), replace=False).tolist())
    return hits + [rest[i] for i in pick]


def spec_of(row: dict[str, Any]) -> EpisodeSpec:
    """The rerun of a stored row: its key and inputs, with the RSS judge on."""
    return EpisodeSpec(row["scenario"], row["direction"], row["mode"], row["policy"], int(row["seed"]),
                       int(row["episode"]), protocol=row.get("protocol", "strict"),
                       inputs=tuple(sorted((row.get("inputs") or {}).items())), rss=True)


def classify(stored: dict[str, Any], rerun: dict[str, Any]) -> dict[str, Any]:
    """One rerun against its stored row: reproduced?, ours, RSS's verdict on the collision."""
    same = all(stored.get(k) == rerun.get(k) for k in ("collided", "collision_class", "collision_with", "at_fault"))
    rec = (rerun.get("extra") or {}).get("rss_collision") or {}
    geo = (((rerun.get("extra") or {}).get("collision") or {}).get("geometry")) or {}
    return {"since_lane_change_s": geo.get("time_since_lane_change_s"), "av_changing": geo.get("ego_changing_lanes"),
            "other_replayed": geo.get("other_replayed"), "contact": geo.get("contact", ""),
            "av_speed_mps": geo.get("ego_speed_mps"), "closing_mps": geo.get("closing_speed_mps"),
            "key": episode_key(rerun), "reproduced": same, "collided": bool(rerun["collided"]),
            "ours_at_fault": bool(rerun["at_fault"]), "class": rerun.get("collision_class", ""),
            "rss_responsible": bool(rec.get("violated", False)), "rss_cause": rec.get("cause", ""),
            "rss_dangerous_since_s": rec.get("since_s"),
            "collision_time_s": ((rerun.get("extra") or {}).get("collision") or {}).get("time_s"),
            "rss_created": rerun.get("rss_created"), "rss_violations": rerun.get("rss_violations"),
            "distance_m": rerun["distance_m"], "mode": rerun["mode"], "scenario": rerun["scenario"]}


def _s(seconds: float | None) -> str:
    """'12.3 s', or 'never' for no (or an infinite) time."""
    return f"{seconds:.1f} s" if seconds is not None and seconds != float("inf") else "never"


def _matrix(items: Sequence[dict[str, Any]], row_key: str, col_key: str, row_labels: tuple[str, str],
            col_labels: tuple[str, str]) -> list[str]:
    c = Counter((bool(i[row_key]), bool(i[col_key])) for i in items)
    lines = [f"| | {col_labels[0]} | {col_labels[1]} |", "|---|---|---|"]
    for v, lab in ((False, row_labels[0]), (True, row_labels[1])):
        lines.append(f"| {lab} | {c[(v, False)]} | {c[(v, True)]} |")
    return lines


def report(items: Sequence[dict[str, Any]], command: str, commit: str, wall_s: float, n_sample: int) -> str:
    """``results/rss_agreement.md``."""
    hits = [i for i in items if i["collided"]]
    out = ["# RSS responsibility vs our at-fault classifier", "",
           f"Command: `{command}`  ", f"Commit: `{commit}`  ",
           f"Reruns: {len(items)} ({len(hits)} collision episodes, {len(items) - len(hits)} sampled without, "
           f"seed {SAMPLE_SEED}, {n_sample} asked); the episodes' wall time summed: {wall_s:.0f} s (2 worker "
           f"processes on a shared 2-core machine). Reproduced exactly (same collision, "
           f"class, vehicle, blame as stored): {sum(i['reproduced'] for i in items)} of {len(items)}.", "",
           "RSS parameters: `RSSParams` (sil_sumo/core/params.py; docs/rss.md). RSS responsible = the AV left "
           "the proper response in the dangerous period with the vehicle it hit; cause = whose action "
           "turned that pair from safe to dangerous (counterfactual, sil_sumo/episode/rss.py).", "",
           "## Collisions: our at-fault classifier against RSS", ""]
    out += _matrix(hits, "ours_at_fault", "rss_responsible", ("ours: not at fault", "ours: at fault"),
                   ("RSS: not responsible", "RSS: responsible"))
    out += ["", "Who made the pair dangerous (RSS cause) per collision class (ours):", "",
            "| class (ours) | at fault (ours) | n | RSS responsible | cause av | cause other | cause both | unknown/never dangerous |",
            "|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, bool], list[dict[str, Any]]] = {}
    for i in hits:
        groups.setdefault((i["class"], i["ours_at_fault"]), []).append(i)
    for (cls, af), g in sorted(groups.items()):
        cc = Counter(i["rss_cause"] for i in g)
        out.append(f"| {cls} | {af} | {len(g)} | {sum(i['rss_responsible'] for i in g)} | {cc['av']} | "
                   f"{cc['other']} | {cc['both']} | {cc['unknown'] + cc['']} |")
    out += ["", "## All reruns: an at-fault collision (ours) against RSS flagging the AV", "",
            "RSS flags the AV in an episode when it created a dangerous situation (`rss_created` > 0) "
            "or left a proper response (`rss_violations` > 0).", ""]
    for it in items:
        it["rss_flag"] = bool((it["rss_created"] or 0) > 0 or (it["rss_violations"] or 0) > 0)
    out += _matrix(items, "ours_at_fault", "rss_flag", ("ours: no at-fault collision", "ours: at-fault collision"),
                   ("RSS: AV not flagged", "RSS: AV flagged"))
    km = sum(i["distance_m"] for i in items) / 1000.0
    out += ["", f"Over the {len(items)} reruns ({km:.0f} km): RSS dangers created by the AV "
            f"{sum(i['rss_created'] or 0 for i in items) / km:.2f} /km, proper-response violations "
            f"{sum(i['rss_violations'] or 0 for i in items) / km:.1f} steps/km.", "",
            "## Disagreements (collisions where ours and RSS differ)", ""]
    dis = [i for i in hits if i["ours_at_fault"] != i["rss_responsible"]]
    if not dis:
        out.append("None.")
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for i in dis:
        by.setdefault((i["class"], i["rss_cause"] or "never dangerous"), []).append(i)
    out += ["Per class (ours) and RSS cause: how long the pair had been dangerous before the contact, "
            "the time since the AV's last lane change, and whether the AV was changing lanes at contact.", "",
            "| class (ours) | RSS cause | n | dangerous for (s), median [min, max] | since AV lane change (s), median | AV changing lanes | other replayed |",
            "|---|---|---|---|---|---|---|"]
    for (cls, cause), g in sorted(by.items()):
        dur = sorted(i["collision_time_s"] - i["rss_dangerous_since_s"] for i in g
                     if i["collision_time_s"] is not None and i["rss_dangerous_since_s"] is not None)
        lc = sorted(i["since_lane_change_s"] for i in g if i["since_lane_change_s"] is not None)
        med = lambda v: f"{v[len(v) // 2]:.1f}" if v else "–"  # noqa: E731
        out.append(f"| {cls} | {cause} | {len(g)} | {med(dur)} [{dur[0]:.1f}, {dur[-1]:.1f}] | {med(lc)} | "
                   f"{sum(bool(i['av_changing']) for i in g)} | {sum(bool(i['other_replayed']) for i in g)} |"
                   if dur else f"| {cls} | {cause} | {len(g)} | – | {med(lc)} | – | – |")
    out += ["", "Each disagreement:", ""]
    for i in dis:
        s, d, m, pr, p, seed, e = i["key"]
        out.append(f"- {s} {m} {d} s{seed}/e{e}: ours {i['class']} (at fault: {i['ours_at_fault']}), RSS "
                   f"responsible: {i['rss_responsible']}, cause {i['rss_cause'] or 'never dangerous'}, dangerous "
                   f"since {i['rss_dangerous_since_s']} s, contact at {i['collision_time_s']} s "
                   f"({i['contact']}, AV {i['av_speed_mps']:.1f} m/s, closing {i['closing_mps']:.1f} m/s, "
                   f"last AV lane change {_s(i['since_lane_change_s'])} before"
                   + (f"; AV left: {', '.join(i['components']) or 'none'}" if i.get("components") is not None else "")
                   + ")")
    not_rep = [i for i in items if not i["reproduced"]]
    if not_rep:
        out += ["", f"Not reproduced exactly ({len(not_rep)}): " + ", ".join(
            f"{i['key'][0]} {i['key'][2]} {i['key'][1]} s{i['key'][5]}/e{i['key'][6]}" for i in not_rep[:40])]
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stores", type=Path, default=Path("results/safety"))
    ap.add_argument("--sample", type=int, default=150, help="episodes without a collision to rerun (seeded)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=results_root() / "rss_agreement")
    ap.add_argument("--report", type=Path, default=Path("results/rss_agreement.md"))
    ap.add_argument("--detail", type=Path, default=None,
                    help="rerun the disagreements into this store too (with this code) for the response "
                         "components the AV left; their verdicts are checked against the main store's")
    args = ap.parse_args(argv)
    stored = select(stored_rows(args.stores), args.sample)
    by_key = {episode_key(r): r for r in stored}
    specs = [spec_of(r) for r in stored]
    store = ResultStore(args.out)
    execute(specs, store, workers=args.workers)
    # The episodes' own wall time, summed (the store may have been filled over several invocations).
    wall = sum(float(r.get("wall_s") or 0.0) for k, r in store.rows.items() if k in by_key)
    items = [classify(by_key[k], r) for k, r in sorted(store.rows.items()) if k in by_key and r["status"] == "ok"]
    failed = [r for k, r in store.rows.items() if k in by_key and r["status"] != "ok"]
    detail_note = ""
    if args.detail is not None:
        dis = [i for i in items if i["collided"] and i["ours_at_fault"] != i["rss_responsible"]]
        dstore = ResultStore(args.detail)
        execute([spec_of(by_key[i["key"]]) for i in dis], dstore, workers=args.workers)
        same = 0
        for i in dis:
            rec = ((dstore.rows.get(i["key"]) or {}).get("extra") or {}).get("rss_collision") or {}
            i["components"] = rec.get("components")
            same += (bool(rec.get("violated")), rec.get("cause", "")) == (i["rss_responsible"], i["rss_cause"])
        detail_note = (f"\nThe {len(dis)} disagreements were run again (`--detail {args.detail}`) to record which "
                       f"response components the AV left; {same} of {len(dis)} gave the same verdict and cause.\n")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    command = "python -m sil_sumo.experiments.agreement " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    text = report(items, command, commit or "unknown", wall, args.sample) + detail_note
    if failed:
        text += f"\nFailed reruns: {len(failed)}; first: {failed[0]['error']}\n"
    tmp = args.report.with_name(args.report.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(args.report)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
