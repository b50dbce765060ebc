"""The outcome-rule SIL on the critical suite beside today's SIL (results/suite/critical_v110):
collisions in preventable cases (cc has none) per family, and the cases whose outcome differs."""
from __future__ import annotations

from collections import defaultdict

from common import RESULTS, rows


def case_id(r: dict) -> str:
    return r["extra"]["case"]["id"]


old = rows(RESULTS / "suite" / "critical_v110")
new = {case_id(r): r for r in rows(RESULTS / "outcomes" / "suite_critical_v110")}
prev = {case_id(r): not r.get("collided") for r in old if r["policy"] == "cc"}
sil = {case_id(r): r for r in old if r["policy"] == "sil"}
print("cases", len(new), "of", len(sil))
for name, d in (("today's SIL", sil), ("outcome SIL", new)):
    fam: dict[str, list[float]] = defaultdict(lambda: [0, 0, 0, 0, 0.0])
    for k, r in d.items():
        if k not in new:
            continue
        f = fam[k.split("/")[0]]
        f[0] += 1
        if r.get("collided"):
            f[1 if prev.get(k) else 2] += 1
        f[3] += bool(r.get("at_fault"))
        f[4] += r.get("extra", {}).get("progress", 0.0)
    tot = [sum(v[i] for v in fam.values()) for i in range(5)]
    print(f"{name}: cases {tot[0]}, collisions in preventable {tot[1]}, in unpreventable {tot[2]}, "
          f"at fault {tot[3]}, mean progress {tot[4] / max(1, tot[0]):.3f}")
    for f, v in sorted(fam.items()):
        print(f"    {f}: cases {v[0]}, preventable {v[1]}, unpreventable {v[2]}, at fault {v[3]}, "
              f"progress {v[4] / max(1, v[0]):.3f}")
print("preventable collisions, outcome:", sorted(k for k, r in new.items() if r.get("collided") and prev.get(k)))
print("preventable collisions, today:", sorted(k for k, r in sil.items() if r.get("collided") and prev.get(k)))
diff = sorted(k for k in new if k in sil and bool(sil[k].get("collided")) != bool(new[k].get("collided")))
print("cases whose collision differs:", len(diff))
for k in diff:
    print(f"    {k}: preventable {prev.get(k)}, today {sil[k].get('collision_class') or '-'}, "
          f"outcome {new[k].get('collision_class') or '-'}")
