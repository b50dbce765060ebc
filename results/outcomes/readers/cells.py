"""Markdown rows of results/outcomes/README.md: the outcome-rule SIL per safety cell beside
today's SIL (the rows of results/safety with the same seed, episode and direction)."""
from __future__ import annotations

from collections import Counter

from common import RESULTS, rows

CELLS = [("highd_25", "replay", "highd_25_replay", "l2r"), ("highd_25", "replay", "highd_25_replay", "r2l"),
         ("highd_25", "hybrid", "highd_25_hybrid_l2r", "l2r"), ("highd_25", "hybrid", "highd_25_hybrid_r2l", "r2l"),
         ("highd_25", "reactive", "highd_25_reactive_l2r", "l2r"),
         ("highd_25", "reactive", "highd_25_reactive_r2l", "r2l"),
         ("ngsim_us101", "replay", "ngsim_us101_replay", "l2r"), ("ngsim_us101", "hybrid", "ngsim_us101_hybrid", "l2r"),
         ("ngsim_us101", "reactive", "ngsim_us101_reactive", "l2r")]


def fmt(c: Counter) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items())) or "-"


def line(sc: str, mode: str, d: str, name: str, rs: list[dict]) -> str:
    coll = [r for r in rs if r.get("end_reason") == "collision"]
    af = Counter(r["collision_class"] for r in coll if r.get("at_fault"))
    naf = Counter(r["collision_class"] for r in coll if not r.get("at_fault"))
    n = max(1, len(rs))
    lc = sum(r["lane_changes"] for r in rs) / n
    v = sum(r["mean_speed_mps"] for r in rs) / n * 3.6
    classes = f" ({fmt(af)})" if af else ""
    return (f"| {sc} | {mode} | {d.upper()} | {len(rs)} | {name} | {len(coll)} | **{sum(af.values())}**{classes} "
            f"| {fmt(naf)} | {lc:.2f} | {v:.1f} |")


for sc, mode, store, d in CELLS:
    new = [r for r in rows(RESULTS / "outcomes" / "runs" / store) if r["direction"] == d]
    if not new:
        print(f"| {sc} | {mode} | {d.upper()} | not run | | | | | | |")
        continue
    keys = {(r["seed"], r["episode"]) for r in new}
    old = [r for r in rows(RESULTS / "safety" / f"{sc}_{mode}")
           if r["direction"] == d and (r["seed"], r["episode"]) in keys]
    print(line(sc, mode, d, "outcome-learned", new))
    print(line(sc, mode, d, "today's SIL", old))
