"""Re-derive the figures that results/*.md and README.md cite, from their result stores.

Each figure is printed with the file and cell it comes from. ``--check`` exits 1 when a figure's
text is not in the markdown file that cites it: results/safety.md and the tables of
results/paper/README.md (the README's comparison with the paper; ``**`` emphasis is ignored).
``tests/test_derive_tables.py`` runs the check.

    python benchmarks/derive_tables.py            # every figure, with its source
    python benchmarks/derive_tables.py --check    # and whether the markdown files say it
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

from sil_sumo.experiments.paper_results import PAPER_RESULTS
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import aggregate

ROOT = Path(__file__).resolve().parents[1]
SAFETY_MD = ROOT / "results" / "safety.md"
SAFETY_DIR = ROOT / "results" / "safety"
PAPER_DIR = ROOT / "results" / "paper"
PAPER_MD = PAPER_DIR / "README.md"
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


#: Columns of results/paper/README.md's comparison: (scenario, direction, header, PAPER_RESULTS key).
PAPER_COLUMNS: tuple[tuple[str, str, str, tuple[str, str]], ...] = (
    ("highd_25", "l2r", "HighD L2R", ("l2r", "sil")), ("highd_25", "r2l", "HighD R2L", ("r2l", "sil")),
    ("ngsim_us101", "l2r", "NGSIM", ("ngsim", "sil")))
#: Rows of that comparison: (label, mode, protocol, what the cells say).
PAPER_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("paper protocol, replay", "replay", "paper", "sr"), ("— SR_c,AV / V̄ / lane changes per episode", "replay", "paper", "detail"),
    ("strict protocol, replay", "replay", "strict", "sr"), ("— SR_c,AV / V̄ / lane changes per episode", "replay", "strict", "detail"),
    ("strict, reactive", "reactive", "strict", "all"), ("strict, hybrid", "hybrid", "strict", "all"))
#: Cells of the baselines' table in results/paper/README.md, in its order: (mode, protocol).
BASELINE_CELLS: tuple[tuple[str, str], ...] = (("replay", "paper"), ("replay", "strict"), ("reactive", "strict"),
                                               ("hybrid", "strict"))
BASELINES: tuple[str, ...] = ("keep", "dnnil", "bcmdn", "gail")


def paper_cells() -> dict[tuple[str, str, str, str, str], dict[str, Any]]:
    """aggregate() of results/paper per (mode, protocol, scenario, direction, policy)."""
    return {(a["mode"], a.get("protocol", "strict"), a["scenario"], a["direction"], a["policy"]): a
            for a in aggregate(_rows(PAPER_DIR))}


def _size(a: dict[str, Any]) -> str:
    return f"{a['seeds']} × {a['episodes'] // a['seeds']}"


def paper_figures() -> list[Figure]:
    """The rows of results/paper/README.md's tables, derived from results/paper (aggregate(): mean
    ± 95 % CI over seeds; V̄ in km/h). Checked against that file with its ``**`` emphasis removed."""
    cells = paper_cells()
    src = "results/paper/episodes.jsonl.gz"
    figs = [Figure("| SIL | " + " | ".join(c[2] for c in PAPER_COLUMNS) + " |", "header")]
    ref = [PAPER_RESULTS[c[3]] for c in PAPER_COLUMNS]
    figs.append(Figure("| paper (real recordings) SR_c / V̄ / lane changes per episode | "
                       + " | ".join(f"{p['SR_c']:.0f} % / {p['V_kmh']:.1f} km/h / {p['N_LC'] / 100:.2f}" for p in ref)
                       + " |", "sil_sumo.metrics.PAPER_RESULTS (the paper's Table 'tabresults'; N_LC read per 100 episodes)"))
    for label, mode, proto, kind in PAPER_ROWS:
        row = [cells[(mode, proto, scen, d, "sil")] for scen, d, _, _ in PAPER_COLUMNS if (mode, proto, scen, d, "sil") in cells]
        if len(row) != len(PAPER_COLUMNS):
            continue
        if kind == "sr":
            head, vals = f"{label} ({_size(row[0])}) SR_c", [f"{a['SR_c']:.1f} ± {a['SR_c_ci']:.1f}" for a in row]
        elif kind == "detail":
            head, vals = label, [f"{a['SR_c_AV']:.1f} / {a['V_kmh']:.1f} / {a['LC_per_episode']:.2f}" for a in row]
        else:
            head = f"{label} ({_size(row[0])}) SR_c / SR_c,AV / V̄ / lane changes per episode"
            vals = [f"{a['SR_c']:.1f} / {a['SR_c_AV']:.1f} / {a['V_kmh']:.1f} / {a['LC_per_episode']:.2f}" for a in row]
        figs.append(Figure(f"| {head} | " + " | ".join(vals) + " |", f"{src}, cells {mode} {proto} sil, every column"))
    # The baselines (HighD only: the paper runs them on HighD).
    for pol in BASELINES:
        for mode, proto in BASELINE_CELLS:
            pair = [cells.get((mode, proto, "highd_25", d, pol)) for d in ("l2r", "r2l")]
            if None in pair:
                continue
            vals = [f"{a['SR_c']:.1f} / {a['SR_c_AV']:.1f} / {a['V_kmh']:.1f} / {a['LC_per_episode']:.2f}" for a in pair]
            figs.append(Figure(f"| {pol} | {proto}, {mode} ({_size(pair[0])}) | " + " | ".join(vals) + " |",
                               f"{src}, cells {mode} {proto} highd_25 L2R and R2L {pol}"))
    # Collisions of SIL by class, per cell.
    rows = [r for r in _rows(PAPER_DIR) if r["policy"] == "sil" and r["status"] == "ok"]
    for _label, mode, proto, kind in PAPER_ROWS:
        if kind == "detail":
            continue
        for scen, d, head, _ in PAPER_COLUMNS:
            rs = [r for r in rows if r["mode"] == mode and r.get("protocol", "strict") == proto
                  and r["scenario"] == scen and r["direction"] == d]
            if not rs:
                continue
            coll = sum(1 for r in rs if r.get("collided"))
            fault = sum(1 for r in rs if r.get("collided") and r.get("at_fault"))
            off = sum(1 for r in rs if r.get("end_reason") == "off_road")
            figs.append(Figure(f"| {proto}, {mode} | {head} | {len(rs)} | {coll} | {fault}"
                               + (f" ({_classes(rs, True)})" if fault else "") + f" | {_classes(rs, False)} | {off} |",
                               f"{src}, cell {mode} {proto} {scen} {d.upper()} sil"))
    return figs


def _rel(p: Path) -> str:
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def _said(md: Path) -> str:
    """``md``'s text with whitespace runs as one space and without ``**`` emphasis."""
    return " ".join(md.read_text(encoding="utf-8").replace("**", "").split())


def check(md: Path, figs: list[Figure]) -> int:
    """Print each figure with ok/MISSING and its source; return how many ``md`` does not say."""
    text = _said(md)
    missing = 0
    print(f"## {_rel(md)}")
    for f in figs:
        said = " ".join(f.text.replace("**", "").split()) in text
        missing += not said
        print(f"{'ok ' if said else 'MISSING'} {f.text}\n        from {f.source}")
    print()
    return missing


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="exit 1 when results/safety.md or results/paper/README.md does not say a figure")
    args = ap.parse_args(argv)
    missing = {md: check(md, figs()) for md, figs in ((SAFETY_MD, safety_figures), (PAPER_MD, paper_figures))}
    if args.check and any(missing.values()):
        for md, n in missing.items():
            if n:
                print(f"{n} figure(s) not in {_rel(md)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
