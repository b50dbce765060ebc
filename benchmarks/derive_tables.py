"""Re-derive the figures that results/*.md and README.md cite, from their result stores.

Each figure is printed with the file and cell it comes from. ``--check`` exits 1 when a figure's
text is not in the markdown file that cites it (``tests/test_derive_tables.py`` runs the check
on results/safety.md); README figures are printed for the README's author to compare.

    python benchmarks/derive_tables.py            # every figure, with its source
    python benchmarks/derive_tables.py --check    # and whether results/safety.md says it
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import aggregate

ROOT = Path(__file__).resolve().parents[1]
SAFETY_MD = ROOT / "results" / "safety.md"
SAFETY_DIR = ROOT / "results" / "safety"
PAPER_DIR = ROOT / "results" / "paper"
#: The commit whose results/safety.md holds the earlier run of the same commands ("the earlier
#: run" that results/safety.md compares with); its stores were not committed, its table was.
EARLIER_RUN_COMMIT = "6933743"
#: Cells of results/safety.md's tables, in its order: (mode, scenario, direction).
SAFETY_CELLS: tuple[tuple[str, str, str], ...] = tuple(
    (m, s, d) for m in ("replay", "reactive", "hybrid")
    for s, d in (("highd_25", "l2r"), ("highd_25", "r2l"), ("ngsim_us101", "l2r")))


@dataclass(frozen=True)
class Figure:
    """One figure as its markdown file must say it, and where it comes from."""

    text: str
    source: str


def _rows(store: Path) -> list[dict[str, Any]]:
    return ResultStore(store).all_rows()


def _n(x: int) -> str:
    return f"{x:,}"


def _classes(rows: list[dict[str, Any]], at_fault: bool) -> str:
    c = Counter(r["collision_class"] for r in rows if r.get("collided") and bool(r.get("at_fault")) == at_fault)
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items()))


def safety_cells() -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """The rows of each cell of results/safety (one store per mode and scenario)."""
    out: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for mode, scen, d in SAFETY_CELLS:
        rows = _rows(SAFETY_DIR / f"{scen}_{mode}")
        out[(mode, scen, d)] = [r for r in rows if r["direction"] == d]
    return out


def earlier_run() -> dict[tuple[str, str, str], tuple[int, int]]:
    """The earlier run's (collisions, at fault) per cell, from results/safety.md at EARLIER_RUN_COMMIT."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{EARLIER_RUN_COMMIT}:results/safety.md"],
                          capture_output=True, text=True, check=True).stdout
    out = {}
    for m in re.finditer(r"^\| (\w+) \| (\w+) \| (L2R|R2L) \| [^|]+\| \d+ \| (\d+) \| \*\*(\d+)\*\*", text, re.M):
        out[(m[1], m[2], m[3].lower())] = (int(m[4]), int(m[5]))
    return out


def safety_figures() -> list[Figure]:
    """Every figure of results/safety.md that its stores (or the earlier run's table) decide."""
    figs: list[Figure] = []
    cells = safety_cells()
    tot = Counter()
    for (mode, scen, d), rows in cells.items():
        src = f"results/safety/{scen}_{mode}/episodes.jsonl.gz, cell {mode} {scen} {d.upper()}"
        seeds = sorted({r["seed"] for r in rows})
        ok = [r for r in rows if r["status"] == "ok"]
        coll = [r for r in ok if r.get("collided")]
        fault = [r for r in coll if r.get("at_fault")]
        off = [r for r in ok if r.get("end_reason") == "off_road"]
        fault_txt = f"**{len(fault)}**" + (f" ({_classes(ok, True)})" if fault else "")
        figs.append(Figure(f"| {mode} | {scen} | {d.upper()} | {len(rows)} ({len(seeds)} × {len(rows) // len(seeds)}) "
                           f"| {len(rows) - len(ok)} | {len(coll)} | {fault_txt} | {len(off)} | {_classes(ok, False)} |", src))
        tot.update(episodes=len(rows), failed=len(rows) - len(ok), collisions=len(coll), fault=len(fault), off=len(off))
    figs.append(Figure(f"Total: {_n(tot['episodes'])} episodes, {tot['failed']} failed, {tot['fault']} at fault, "
                       f"{tot['off']} off road; {tot['collisions']} collisions"
                       + (", none the AV's." if not tot["fault"] else "."), "sum of the cells above"))
    # Non-at-fault collisions now against the earlier run (collisions minus at fault).
    before = earlier_run()

    def other(cell: tuple[str, str, str]) -> tuple[int, int]:
        b = before[cell]
        now = sum(1 for r in cells[cell] if r.get("collided") and not r.get("at_fault"))
        return b[0] - b[1], now

    hl, hr, nr, nh = (other(("replay", "highd_25", "l2r")), other(("replay", "highd_25", "r2l")),
                      other(("replay", "ngsim_us101", "l2r")), other(("hybrid", "ngsim_us101", "l2r")))
    figs.append(Figure(f"highd replay from {hl[0]} + {hr[0]} to {hl[1]} + {hr[1]}, NGSIM replay from {nr[0]} to "
                       f"{nr[1]}, NGSIM hybrid from {nh[0]} to {nh[1]}",
                       f"collisions minus at-fault ones: git {EARLIER_RUN_COMMIT}:results/safety.md (before) and "
                       "results/safety/{highd_25,ngsim_us101}_{replay,hybrid} (now)"))
    # Behaviour now (the 'after' side of "Behaviour cost"; the 'before' side is the earlier run's stores,
    # which were not committed: not re-derived).
    for mode, scen, d in (("replay", "highd_25", "l2r"), ("replay", "highd_25", "r2l"),
                          ("replay", "ngsim_us101", "l2r"), ("hybrid", "ngsim_us101", "l2r")):
        a = aggregate(cells[(mode, scen, d)])[0]
        ok = [r for r in cells[(mode, scen, d)] if r["status"] == "ok"]
        src = f"results/safety/{scen}_{mode}, cell {mode} {d.upper()}"
        figs.append(Figure(f"→ {sum(r['mean_speed_mps'] for r in ok) / len(ok):.2f}",
                           src + " (V: mean of the episodes' mean_speed_mps, m/s)"))
        if mode == "replay":
            figs.append(Figure(f"→ {a['LC_per_episode']:.2f}", src + " (aggregate() LC_per_episode)"))
        if scen == "ngsim_us101":
            figs.append(Figure(f"→ {a['SR_c']:.1f} %", src + " (aggregate() SR_c)"))
    return figs


def paper_figures() -> list[Figure]:
    """The README's comparison cells (SIL, results/paper): SR_c ± CI, SR_c,AV, V̄ and lane changes
    per episode per mode, protocol and column (the README text is the lead's; printed only)."""
    rows = _rows(PAPER_DIR)
    figs = []
    for a in aggregate([r for r in rows if r["policy"] == "sil"]):
        col = f"{a['scenario']} {a['direction'].upper()}"
        src = f"results/paper/episodes.jsonl.gz, cell {a['mode']} {a.get('protocol', 'strict')} {col} sil"
        figs.append(Figure(f"SR_c {a['SR_c']:.1f} ± {a.get('SR_c_ci', float('nan')):.1f} / SR_c,AV {a['SR_c_AV']:.1f} "
                           f"/ V̄ {a['V_kmh']:.1f} / {a['LC_per_episode']:.2f} lane changes per episode "
                           f"({a['episodes']} episodes)", src))
    return figs


def _rel(p: Path) -> str:
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when results/safety.md does not say a figure")
    args = ap.parse_args(argv)
    text = " ".join(SAFETY_MD.read_text(encoding="utf-8").split())
    missing = 0
    print(f"## {_rel(SAFETY_MD)}")
    for f in safety_figures():
        said = " ".join(f.text.split()) in text
        missing += not said
        print(f"{'ok ' if said else 'MISSING'} {f.text}\n        from {f.source}")
    print("\n## README.md (results/paper; printed, not checked)")
    for f in paper_figures():
        print(f"{f.text}\n        from {f.source}")
    if args.check and missing:
        print(f"\n{missing} figure(s) not in {_rel(SAFETY_MD)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
