"""Running a scenario suite into a result store, and its report (tables, pass maps).

The rows go to the same ``ResultStore`` as ``run`` (resume, lock, inputs refused when they
differ) through the same ``execute`` (one process per simulation). Each row's inputs: the suite,
the family file's hash, the AV parameter set's scenario file hash, the desired speed, and the
rules / checkpoint hash. A case is preventable when the ``cc`` driver (UN R157's reference) has
no collision in it; the report counts every policy's collisions against that classification:
per family a pass map (PNG, the family's two main parameters as axes) and per policy a summary.
Nothing in the report runs a simulation.
"""
from __future__ import annotations

import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sil_sumo.core.names import NEURAL_POLICIES
from sil_sumo.core.params import SurrogateParams
from sil_sumo.core.provenance import code_provenance
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.inputs import file_hash, policy_inputs
from sil_sumo.suite.case import Case
from sil_sumo.suite.critical import SUITE, Family
from sil_sumo.suite.runtime import case_spec

#: The judge of preventability.
REFERENCE_POLICY = "cc"
#: Order of the policies in the tables.
POLICY_ORDER: tuple[str, ...] = ("keep", "idm", "sil", "dnnil", "bcmdn", "gail", "cc")
REPORT_FILE = "suite_report.md"
SUMMARY_FILE = "suite_summary.csv"


def suite_inputs(family: Family, case: Case, policy: str, desired_speed_kmh: float,
                 options: dict[str, Any], checkpoint: str | Path | None = None) -> dict[str, Any]:
    """What a suite row is made from besides its key (``ResultStore.check_inputs``)."""
    inputs: dict[str, Any] = {**code_provenance(), "suite": SUITE,
                              "family_sha256": file_hash(family.source) if family.source else "",
                              "desired_speed_kmh": float(desired_speed_kmh)}
    av = load_scenario(case.av_scenario)
    if av.source is not None:
        inputs["scenario_sha256"] = file_hash(av.source)
    inputs.update(policy_inputs(policy, options, checkpoint))
    return inputs


def suite_specs(fams: Sequence[Family], cases: dict[str, list[Case]], policy: str, desired_speed_kmh: float,
                options: dict[str, Any], checkpoint: str | Path | None = None, record_dir: str = "",
                explain: bool = False, rss: bool = True) -> list[EpisodeSpec]:
    """The specs of every case of ``fams`` for ``policy`` (one row each; the RSS judge on by
    default, the surrogate measures always)."""
    out = []
    for fam in fams:
        for case in cases[fam.name]:
            inputs = suite_inputs(fam, case, policy, desired_speed_kmh, options, checkpoint)
            out.append(case_spec(case, policy, policy_options=tuple(sorted(options.items())),
                                 record_dir=record_dir, explain=explain, inputs=tuple(sorted(inputs.items())),
                                 rss=rss))
    return out


# --- the report ---------------------------------------------------------------------------------
def case_id(row: dict[str, Any]) -> str:
    """A suite row's case id, e.g. 'cut_in_left/049' (its family and index in the grid)."""
    return ((row.get("extra") or {}).get("case") or {}).get("id") or f"{row['scenario'].split('/')[-1]}/{row['episode']:03d}"


def classify(rows: Sequence[dict[str, Any]]) -> dict[str, bool]:
    """Case id -> preventable (the reference driver has no collision in it)."""
    return {case_id(r): not r["collided"] for r in rows
            if r["policy"] == REFERENCE_POLICY and r.get("status") == "ok"}


def summarise(rows: Sequence[dict[str, Any]], preventable: dict[str, bool]) -> dict[str, Any]:
    """The summary of one policy's rows (optionally one family's)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    dist_km = sum(r["distance_m"] for r in ok) / 1000.0
    coll = [r for r in ok if r["collided"]]
    in_prev = [r for r in coll if preventable.get(case_id(r)) is True]
    in_unprev = [r for r in coll if preventable.get(case_id(r)) is False]
    ttc = [r["min_ttc_s"] for r in ok if r.get("min_ttc_s") is not None]
    prog = [(r.get("extra") or {}).get("progress") for r in ok]
    prog = [p for p in prog if p is not None]

    def per_km(field: str) -> float:
        """Sum of a per-episode count over the rows that measured it, per km of those rows."""
        got = [r for r in ok if r.get(field) is not None]
        km = sum(r["distance_m"] for r in got) / 1000.0
        return sum(float(r[field]) for r in got) / km if got and km > 0 else math.nan

    tet = [r["tet_s"] for r in ok if r.get("tet_s") is not None]
    return {
        "cases": len(ok), "failed": len(rows) - len(ok), "km": dist_km, "collisions": len(coll),
        "at_fault": sum(1 for r in coll if r["at_fault"]),
        "collisions_preventable": len(in_prev), "collisions_unpreventable": len(in_unprev),
        "unclassified": sum(1 for r in ok if case_id(r) not in preventable),
        "preventable_missed": sorted(case_id(r) for r in in_prev),
        "off_road": sum(1 for r in ok if r["end_reason"] == "off_road"),
        "min_ttc_s": min(ttc) if ttc else math.inf,
        "median_min_ttc_s": float(np.median(ttc)) if ttc else math.inf,
        "progress": float(np.mean(prog)) if prog else math.nan,
        "V_kmh": 3.6 * float(np.mean([r["mean_speed_mps"] for r in ok])) if ok else math.nan,
        "rss_created_per_km": per_km("rss_created"),
        "rss_violations_per_km": per_km("rss_violations"),
        "induced_hard_braking_per_km": per_km("induced_hard_brakes"),
        "induced_severe_braking_per_km": per_km("induced_severe_brakes"),
        "tet_s_per_case": float(np.mean(tet)) if tet else math.nan,
    }


def _by(rows: Sequence[dict[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _policies(rows: Sequence[dict[str, Any]]) -> list[str]:
    seen = {r["policy"] for r in rows}
    return [p for p in POLICY_ORDER if p in seen] + sorted(seen - set(POLICY_ORDER))


def _f(v: float, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def summary_columns(sur: SurrogateParams | None = None) -> tuple[tuple[str, str, str], ...]:
    """(summary key, label, format) of the summary table; threshold labels from ``sur``."""
    sur = sur or SurrogateParams()
    return (
        ("cases", "cases", "{:d}"),
        ("collisions_preventable", "collisions in preventable cases", "{:d}"),
        ("collisions_unpreventable", "collisions in unpreventable cases", "{:d}"),
        ("at_fault", "at-fault collisions", "{:d}"),
        ("off_road", "off-road ends", "{:d}"),
        ("rss_created_per_km", "RSS: dangerous situations the AV created / km", "{:.2f}"),
        ("rss_violations_per_km", "RSS: proper-response violations / km", "{:.2f}"),
        ("induced_hard_braking_per_km", f"induced braking > {sur.induced_decel_mps2:g} m/s2 / km", "{:.2f}"),
        ("induced_severe_braking_per_km", f"induced braking > {sur.induced_severe_decel_mps2:g} m/s2 / km", "{:.2f}"),
        ("tet_s_per_case", f"TET (TTC < {sur.ttc_threshold_s:g} s) per case (s)", "{:.2f}"),
        ("min_ttc_s", "min TTC (s)", "{:.2f}"),
        ("median_min_ttc_s", "median per-case min TTC (s)", "{:.2f}"),
        ("progress", "progress (vs alone)", "{:.3f}"),
        ("V_kmh", "V (km/h)", "{:.1f}"),
    )


SUMMARY_COLUMNS: tuple[tuple[str, str, str], ...] = summary_columns()


def summary_table(rows: Sequence[dict[str, Any]], preventable: dict[str, bool]) -> str:
    """Markdown: one row per policy (all families), the summary columns."""
    head = "| policy | " + " | ".join(label for _, label, _ in SUMMARY_COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(SUMMARY_COLUMNS) + 1)]
    for pol in _policies(rows):
        s = summarise([r for r in rows if r["policy"] == pol], preventable)
        lines.append(f"| {pol} | " + " | ".join(_f(s[k], fmt) for k, _, fmt in SUMMARY_COLUMNS) + " |")
    return "\n".join(lines)


def family_table(rows: Sequence[dict[str, Any]], preventable: dict[str, bool]) -> str:
    """Markdown: per family, the preventable / unpreventable split and each policy's collisions."""
    pols = _policies(rows)
    lines = ["| family | cases | preventable | " + " | ".join(f"{p}: coll. (prev./unprev.)" for p in pols) + " |",
             "|" + "---|" * (3 + len(pols))]
    by_fam = _by(rows, "scenario")
    for (scen,), fam_rows in sorted(by_fam.items()):
        ids = {case_id(r) for r in fam_rows}
        n_prev = sum(1 for i in ids if preventable.get(i) is True)
        cells = []
        for pol in pols:
            s = summarise([r for r in fam_rows if r["policy"] == pol], preventable)
            cells.append(f"{s['collisions']} ({s['collisions_preventable']}/{s['collisions_unpreventable']})"
                         if s["cases"] else "-")
        lines.append(f"| {scen.split('/')[-1]} | {len(ids)} | {n_prev} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pass_map(family: Family, rows: Sequence[dict[str, Any]], policy: str, preventable: dict[str, bool],
             path: Path) -> Path:
    """One PNG: the family's two main parameters as axes, one panel per combination of the
    others; background green = preventable, grey = unpreventable (white: not classified);
    marker red X = collision (filled: at fault), black dot = none, orange triangle = off road."""
    from sil_sumo.experiments.plots import _save, plt  # lazy: matplotlib, only for the figures

    keys = [k for k, _ in family.grid]
    others = [k for k in keys if k not in (family.map_x, family.map_y)]
    values = dict(family.grid)
    combos = [()] if not others else list(np.ndindex(*[len(values[k]) for k in others]))
    mine = {case_id(r): r for r in rows if r["policy"] == policy}
    n = len(combos)
    cols = min(n, 4)
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(3.6 * cols, 3.2 * ((n + cols - 1) // cols)),
                             squeeze=False)
    xs, ys = list(values[family.map_x]), list(values[family.map_y])
    points = family.points()
    for ax, combo in zip(axes.flat, combos):
        want = {k: values[k][i] for k, i in zip(others, combo)}
        for idx, point in enumerate(points):
            if any(point[k] != v for k, v in want.items()):
                continue
            cid = f"{family.name}/{idx:03d}"
            x, y = xs.index(point[family.map_x]), ys.index(point[family.map_y])
            prev = preventable.get(cid)
            ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1, color={True: "#c8ecc8", False: "#d0d0d0",
                                                                        None: "white"}[prev], zorder=0))
            r = mine.get(cid)
            if r is None or r.get("status") != "ok":
                ax.text(x, y, "?", ha="center", va="center", fontsize=8)
            elif r["collided"]:
                ax.scatter([x], [y], marker="X", s=70, color="red" if r["at_fault"] else "white",
                           edgecolors="red", zorder=2)
            elif r["end_reason"] == "off_road":
                ax.scatter([x], [y], marker="^", s=50, color="orange", zorder=2)
            else:
                ax.scatter([x], [y], marker="o", s=18, color="black", zorder=2)
        ax.set_xticks(range(len(xs)), [f"{v:g}" if not isinstance(v, str) else v for v in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{v:g}" if not isinstance(v, str) else v for v in ys], fontsize=7)
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xlabel(family.map_x, fontsize=8)
        ax.set_ylabel(family.map_y, fontsize=8)
        ax.set_title(", ".join(f"{k}={v:g}" for k, v in want.items()) or family.name, fontsize=8)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(f"{family.name}: {policy} (green: preventable by cc, grey: not; X: collision, "
                 f"red = at fault; dot: none)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def render_suite_report(out: Path, rows: Sequence[dict[str, Any]], fams: Sequence[Family],
                        figures: bool = True, notes: Sequence[str] = (), benchmark: Sequence[str] = ()) -> Path:
    """``OUT/suite_report.md`` (summary per policy, per family, the misses), the pass maps in
    ``OUT/figures/`` and ``OUT/suite_summary.csv``; returns the report's path."""
    rows = [r for r in rows if str(r.get("scenario", "")).startswith(SUITE + "/")]
    preventable = classify(rows)
    lines = [f"# Critical-scenario suite ({len(preventable)} cases classified by the {REFERENCE_POLICY} driver)", ""]
    speeds = sorted({(r.get("inputs") or {}).get("desired_speed_kmh") for r in rows} - {None})
    lines += [f"Desired speed V_d: {', '.join(f'{v:g}' for v in speeds)} km/h (lead_braking and tailgater: "
              f"the ego cruises at its case speed). A case is **preventable** when {REFERENCE_POLICY} "
              f"(UN R157's competent and careful driver, docs/benchmark.md) has no collision in it.", ""]
    lines += ["## Summary per policy", "", summary_table(rows, preventable), ""]
    lines += list(benchmark)
    lines += ["## Collisions per family: total (in preventable / in unpreventable cases)", "",
              family_table(rows, preventable), ""]
    lines += ["## Collisions in preventable cases", ""]
    for pol in _policies(rows):
        if pol == REFERENCE_POLICY:
            continue
        s = summarise([r for r in rows if r["policy"] == pol], preventable)
        lines.append(f"- **{pol}**: {len(s['preventable_missed'])}"
                     + (": " + ", ".join(s["preventable_missed"]) if s["preventable_missed"] else ""))
    lines += ["", *notes]
    if figures:
        lines += ["", "## Pass maps", ""]
        by_name = {f.name: f for f in fams}
        for fam_name in sorted({r["scenario"].split("/")[-1] for r in rows}):
            fam = by_name.get(fam_name)
            if fam is None:
                continue
            fam_rows = [r for r in rows if r["scenario"] == f"{SUITE}/{fam_name}"]
            for pol in _policies(fam_rows):
                p = pass_map(fam, fam_rows, pol, preventable, out / "figures" / f"passmap_{fam_name}_{pol}.png")
                lines.append(f"![{fam_name} {pol}](figures/{p.name})")
    path = out / REPORT_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    csv_lines = ["policy," + ",".join(k for k, _, _ in SUMMARY_COLUMNS)]
    for pol in _policies(rows):
        s = summarise([r for r in rows if r["policy"] == pol], preventable)
        csv_lines.append(pol + "," + ",".join("" if isinstance(s[k], float) and not math.isfinite(s[k]) else str(s[k])
                                               for k, _, _ in SUMMARY_COLUMNS))
    cpath = out / SUMMARY_FILE
    tmp = cpath.with_name(cpath.name + ".tmp")
    tmp.write_text("\n".join(csv_lines) + "\n", encoding="utf-8")
    os.replace(tmp, cpath)
    return path


def needs_checkpoint(policy: str) -> bool:
    return policy in NEURAL_POLICIES
