"""Rerun a seeded sample of results/safety keys with the installed code and the shipped rule base,
and compare the outcome fields with the stored rows (``verify`` refuses the keys once the rule file
differs from the one the rows were made with, as after h19/h20 were added).

    python benchmarks/recheck_safety.py CELL[,CELL...] N    # e.g. ngsim_us101_replay,highd_25_hybrid 16

Per cell: every collision row (up to N/2) plus a seeded sample of the others, N in all."""
import dataclasses
import gzip
import json
import random
import sys

from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import run_episode

cells, n = sys.argv[1].split(","), int(sys.argv[2])
FIELDS = ("end_reason", "collided", "at_fault", "collision_class", "lane_changes", "distance_m", "time_s",
          "min_gap_m", "steps")
tot = same = 0
for cell in cells:
    rows = [json.loads(line) for line in gzip.open(f"results/safety/{cell}/episodes.jsonl.gz", "rt")]
    rows = [r for r in rows if r.get("status") == "ok"]
    # every collision row of the cell plus a seeded sample of the others
    pick = [r for r in rows if r.get("collided")][: n // 2]
    rest = [r for r in rows if not r.get("collided")]
    pick += random.Random(0).sample(rest, min(len(rest), n - len(pick)))
    for r in pick:
        spec = EpisodeSpec(r["scenario"], r["direction"], r["mode"], "sil", r["seed"], r["episode"], protocol="strict")
        new = dataclasses.asdict(run_episode(spec))
        d = [f for f in FIELDS if new.get(f) != r.get(f)]
        tot += 1
        same += not d
        if d:
            print(cell, r["seed"], r["episode"], {f: (r.get(f), new.get(f)) for f in d}, flush=True)
        if new.get("at_fault"):
            print("AT FAULT:", cell, r["seed"], r["episode"], new.get("collision_class"), flush=True)
    print(cell, "done", flush=True)
print(f"{same} of {tot} identical in {FIELDS}")
