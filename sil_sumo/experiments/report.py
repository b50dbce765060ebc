"""The experiment's report from stored rows only: ``table.md``, ``table.csv``, figures, ``report.md``.

The table is shaped like the paper's Table 'tabresults': metrics as rows (N_LC, T, V, SR_d,
SR_c, plus lane changes per episode, at-fault collisions, SR_c,AV, SR_c by the traffic regime
at the start and the surrogate safety measures), columns per direction x policy for HighD and
SIL on NGSIM, one table per traffic mode and protocol (strict, then the paper's); each cell is the mean +- 95 % CI over
seeds with the paper's figure beside it. Failed episodes are counted in a footnote, never dropped
silently. Nothing here runs a simulation.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import PAPER_POLICIES
from sil_sumo.core.params import SafetyParams, SurrogateParams
from sil_sumo.core.provenance import UNKNOWN, code_provenance, describe_code
from sil_sumo.experiments.benchmark import highway_section
from sil_sumo.experiments.paper import Manifest, config_from_dict
from sil_sumo.experiments.paper_results import PAPER_RESULTS
from sil_sumo.experiments.plots import make_figures
from sil_sumo.experiments.store import EPISODES_FILE, ResultStore
from sil_sumo.experiments.tables import OTHERS_ROWS, ROWS, metric_table, table_rows
from sil_sumo.metrics import aggregate, section_key

#: Order of the report's sections (traffic mode, then the paper protocol's variant of it).
SECTION_ORDER: tuple[str, ...] = ("replay", "replay-paper", "reactive", "reactive-paper", "hybrid", "hybrid-paper")


def section_title(section: str) -> str:
    """'replay' -> 'replay traffic, strict protocol'; 'replay-paper' -> '..., paper protocol'."""
    mode, _, protocol = section.partition("-")
    return f"{mode} traffic, {protocol or 'strict'} protocol"


@dataclass(frozen=True)
class Column:
    """One column of the table: dataset ('highd' / 'ngsim'), scenario, direction, policy."""

    dataset: str
    scenario: str
    direction: str
    policy: str

    @property
    def label(self) -> str:
        head = "NGSIM" if self.dataset == "ngsim" else f"HighD {self.direction.upper()}"
        return f"{head} {self.policy.upper()}"

    @property
    def paper_key(self) -> tuple[str, str]:
        return ("ngsim" if self.dataset == "ngsim" else self.direction, self.policy)


def open_store(out: str | Path, readonly: bool = True) -> ResultStore:
    """The store of ``out`` under a shared lock (``readonly``: never modified) or the writer's
    lock; a clear error when there is none."""
    out = Path(out)
    if not (out / EPISODES_FILE).is_file() and not (out / (EPISODES_FILE + ".gz")).is_file():
        raise SilSumoError(f"{out / EPISODES_FILE}: no such file (run 'experiment paper --out {out}' first)")
    store = ResultStore(out, readonly=readonly)
    if readonly:
        store.lock_shared()
    else:
        store.lock()
    return store


def load_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every stored episode row of ``out``, read under a shared lock (the store is not modified)."""
    return open_store(out).all_rows()


def _dataset_of(scenario: str, manifest: Manifest | None) -> str:
    if manifest and scenario in manifest.sources:
        return manifest.sources[scenario]["dataset"]
    return "ngsim" if Path(scenario).stem.startswith("ngsim") else "highd"


def columns(rows: Sequence[dict[str, Any]], manifest: Manifest | None) -> list[Column]:
    """The table's columns present in ``rows``: HighD L2R policies, R2L policies, then NGSIM."""
    order = list(config_from_dict(manifest.config).policies) if manifest else list(PAPER_POLICIES)
    seen = {(r["scenario"], r["direction"], r["policy"]) for r in rows}
    for _, _, p in sorted(seen):
        if p not in order:
            order.append(p)
    cols = [Column(_dataset_of(s, manifest), s, d, p) for s, d, p in seen]
    rank = {"highd": 0, "ngsim": 1}
    dir_rank = {"l2r": 0, "r2l": 1}
    return sorted(cols, key=lambda c: (rank.get(c.dataset, 2), dir_rank.get(c.direction, 2), order.index(c.policy), c.scenario))


def table_data(rows: Sequence[dict[str, Any]], manifest: Manifest | None = None) -> dict[str, list[dict[str, Any]]]:
    """Per section (traffic mode, or mode-protocol for a protocol other than strict, see
    ``section_key``): one aggregate dict per column (with 'column'), in column order."""
    agg = aggregate(rows)
    for a in agg:
        a["section"] = section_key(a["mode"], a.get("protocol", "strict"))
    order = list(SECTION_ORDER)
    modes = sorted({a["section"] for a in agg}, key=lambda m: order.index(m) if m in order else len(order))
    out: dict[str, list[dict[str, Any]]] = {}
    for mode in modes:
        by = {(a["scenario"], a["direction"], a["policy"]): a for a in agg if a["section"] == mode}
        out[mode] = [dict(by[(c.scenario, c.direction, c.policy)], column=c)
                     for c in columns(rows, manifest) if (c.scenario, c.direction, c.policy) in by]
    return out


def header_lines(rows: Sequence[dict[str, Any]], manifest: Manifest | None) -> list[str]:
    """Data-source lines: which scenarios are SYNTHETIC stand-ins for the real recordings."""
    lines = []
    scen = sorted({r["scenario"] for r in rows})
    for s in scen:
        src = manifest.sources.get(s) if manifest else None
        synthetic = src["synthetic"] if src else any(r.get("synthetic") for r in rows if r["scenario"] == s)
        name = src["name"] if src else Path(s).stem
        if synthetic:
            lines.append(f"**{name}: SYNTHETIC traffic** — a seeded stand-in in the dataset's file format "
                         "(no real recording configured); figures are not comparable to the paper's.")
        else:
            lines.append(f"{name}: real recording ({src['folder'] if src else 'see rows'}).")
    return lines


def footnotes(rows: Sequence[dict[str, Any]], manifest: Manifest | None) -> list[str]:
    """Failed episodes per cell (count, first error), unavailable policies, metric definitions."""
    notes = []
    sp, su = SafetyParams(), SurrogateParams()
    failed: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        if r["status"] != "ok":
            failed.setdefault((r["scenario"], r["direction"], section_key(r["mode"], r.get("protocol", "strict")),
                               r["policy"]), []).append(r)
    if failed:
        total = sum(len(v) for v in failed.values())
        notes.append(f"Failed episodes: {total} (excluded from the metrics, listed here):")
        for (s, d, m, p), fs in sorted(failed.items()):
            eps = ", ".join(f"s{f['seed']}/e{f['episode']}" for f in fs[:8]) + (" …" if len(fs) > 8 else "")
            notes.append(f"  - {Path(s).stem} {d.upper()} {m} {p}: {len(fs)} failed ({eps}); first: {fs[0]['error']}")
    else:
        notes.append("Failed episodes: none.")
    if manifest and manifest.unavailable:
        for p, why in manifest.unavailable.items():
            notes.append(f"Policy {p} not run (not available): {why}")
    notes.append("Mean ± 95 % CI (Student t) over seeds; (paper x) = the paper's Table 'tabresults'. "
                 "N_LC = lane changes in the N episodes of one seed (the paper's scale: compare per "
                 "episode counts when N differs); SR_c = episodes without a collision; SR_d = distance "
                 "covered / track length; at-fault = collisions the AV caused (sil_sumo.sim.collision).")
    notes.append("SR_c,AV = episodes without an at-fault collision. Regime at the start (RegimeParams): "
                 "congested when the recorded vehicles on the AV's carriageway within the recorded road "
                 "have a space-mean speed below 60 km/h or a density above 28 veh/km/lane, else free flow. "
                 "Episodes cut short by the end of the recording are not failed missions: they are left "
                 "out of N of every metric and counted in the episodes row. min TTC / min THW: per "
                 "episode the smallest time-to-collision (closing only) and time headway (gap / own "
                 "speed) to the leader; median over episodes (∞ = never closing in) and share below "
                 f"{sp.critical_ttc_s:g} s / {sp.critical_headway_s:g} s (SafetyParams). Protocols: docs/protocols.md.")
    if any(r.get("tet_s") is not None or r.get("rss_created") is not None for r in rows):
        notes.append("What the AV does to others (docs/rss.md): TET/TIT (Minderhoud & Bovy 2001, FHWA "
                     f"SSAM) over the AV's pairs with its leader and its follower, TTC* = {su.ttc_threshold_s:g} s; induced "
                     f"braking = runs of a SUMO-driven follower's deceleration above {su.induced_decel_mps2:g} / "
                     f"{su.induced_severe_decel_mps2:g} m/s² within "
                     f"{su.induced_window_s:g} s of an AV lane change or brake; RSS (ad-rss, with --rss) = safe-to-dangerous "
                     "transitions the AV's own action caused, and steps outside its proper response. "
                     "Per km = the cell's total over its distance.")
    return notes


def render_table_md(rows: Sequence[dict[str, Any]], manifest: Manifest | None = None) -> str:
    """``table.md``: data-source header, one paper-shaped table per traffic mode, footnotes."""
    data = table_data(rows, manifest)
    out = ["# Results: the paper's Table (tabresults) in SUMO", ""]
    out += [f"> {line}" for line in header_lines(rows, manifest)] + [""]
    for mode, cells in data.items():
        out.append(f"## {section_title(mode)}")
        out.append("")
        out += metric_table(cells, [c["column"].label for c in cells], lambda c: c["column"].paper_key)
        out.append("")
    out += footnotes(rows, manifest)
    return "\n".join(out) + "\n"


def render_table_csv(rows: Sequence[dict[str, Any]], manifest: Manifest | None = None) -> str:
    """``table.csv``: one line per (mode, column, metric) with mean, CI, the paper's figure, counts."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["mode", "protocol", "dataset", "scenario", "direction", "policy", "metric", "mean", "ci95",
                "paper", "seeds", "episodes", "failed", "data_end"])
    for mode, cells in table_data(rows, manifest).items():
        for c in cells:
            col = c["column"]
            for metric, _, _, compare in table_rows(cells):
                v, ci = c.get(metric, math.nan), c.get(metric + "_ci", math.nan)
                ref = PAPER_RESULTS.get(col.paper_key, {}).get(metric) if compare else None
                w.writerow([c["mode"], c.get("protocol", "strict"), col.dataset, Path(col.scenario).stem,
                            col.direction, col.policy, metric,
                            "inf" if v == math.inf else "" if not math.isfinite(v) else round(v, 4),
                            "" if ci is None or not math.isfinite(ci) else round(ci, 4),
                            "" if ref is None else ref, c["seeds"], c["episodes"], c["failed"],
                            c.get("N_data_end", 0)])
    return buf.getvalue()


def _cell_of(r: dict[str, Any]) -> tuple[str, ...]:
    return (r["mode"], r.get("protocol", "strict"), Path(r["scenario"]).stem, r["direction"], r["policy"])


def code_cells(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, ...], dict[str, int]]:
    """Per cell (mode, protocol, scenario, direction, policy): how many rows each code made,
    by code hash ('' for rows from before code hashes were recorded)."""
    out: dict[tuple[str, ...], dict[str, int]] = {}
    for r in rows:
        h = str((r.get("inputs") or {}).get("code_sha256") or "")
        by = out.setdefault(_cell_of(r), {})
        by[h] = by.get(h, 0) + 1
    return out


def code_lines(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[str]]:
    """Markdown saying which code made each cell, and the warnings (one line each) for cells
    not made by the installed code (``core.provenance.code_provenance``)."""
    mine = code_provenance()
    label = {str((r.get("inputs") or {}).get("code_sha256") or ""): describe_code(r.get("inputs") or {})
             for r in rows}
    cells = code_cells(rows)
    warn: list[str] = []
    lines = ["## Code that made the rows", "",
             f"Installed code: {describe_code(mine)}, package {mine['package_version']}.", "",
             "| mode | protocol | scenario | dir | policy | rows by code | installed code? |",
             "|---|---|---|---|---|---|---|"]
    for cell, by in sorted(cells.items()):
        same = set(by) == {mine["code_sha256"]}
        made = "; ".join(f"{label[h]}: {n}" for h, n in sorted(by.items()))
        lines.append(f"| {' | '.join(cell)} | {made} | {'yes' if same else '**no**'} |")
        if not same:
            warn.append(f"{' '.join(cell)}: rows made by {made}, not by the installed code")
    lines.append("")
    if warn:
        old = all(set(by) == {""} for by in cells.values())
        what = f"made before code hashes were recorded ({UNKNOWN})" if old else "not made by the installed code"
        lines += [f"**Warning: {len(warn)} of {len(cells)} cells were {what}.** Their figures may not be "
                  f"what the installed code gives: `python -m sil_sumo verify DIR --sample 40` reruns a "
                  f"sample of stored keys and says per field whether they reproduce.", ""]
    return lines, warn


def _write(path: Path, text: str) -> None:
    safe_io.write_text(path, text)


def render_report(out: str | Path, figures: bool = True) -> dict[str, Any]:
    """Write ``table.md``, ``table.csv``, the figures and ``report.md`` into ``out`` from its rows."""
    out = Path(out)
    store = open_store(out)
    rows = store.all_rows()
    if not rows:
        raise SilSumoError(f"{out / EPISODES_FILE}: no episode rows yet")
    manifest = Manifest.read(out)
    table_md = render_table_md(rows, manifest)
    _write(out / "table.md", table_md)
    _write(out / "table.csv", render_table_csv(rows, manifest))
    figs: list[tuple[str, Path]] = []
    fig_notes: list[str] = []
    if figures:
        figs, fig_notes = make_figures(out, rows, manifest, table_data(rows, manifest))
    elif (out / "figures").is_dir():
        # Table only: keep linking the figures rendered before (they may predate these rows).
        figs = [(f"{p.stem} (rendered earlier)", p) for p in sorted((out / "figures").glob("*.png"))]
    code_md, code_warn = code_lines(rows)
    verified = out / "verify.md"
    if verified.is_file():
        body = verified.read_text(encoding="utf-8")
        last = [ln for ln in body.splitlines() if "rerun rows identical" in ln]
        code_md = code_md + [f"Last verification ([verify.md](verify.md)): {last[-1] if last else 'see the file'}.", ""]
    _write(out / "report.md", _report_md(out, rows, manifest, table_md, figs, fig_notes, code_md))
    return {"rows": len(rows), "report": out / "report.md", "figures": [str(p) for _, p in figs], "notes": fig_notes,
            "code": code_md, "warnings": code_warn}


def compact_store(out: str | Path, keep_steps: int = 1) -> int:
    """Shorten each stored collision trace to its last ``keep_steps`` decisions (rewritten
    atomically, same rows and order); returns how many rows were shortened."""
    path = Path(out) / EPISODES_FILE
    store = open_store(out, readonly=False)
    rows = store.all_rows()
    n = 0
    for r in rows:
        trace = (r.get("extra") or {}).get("collision", {}).get("trace")
        if trace and len(trace) > keep_steps:
            r["extra"]["collision"]["trace"] = trace[-keep_steps:]
            r["extra"]["collision"]["trace_shortened_from"] = len(trace)
            n += 1
    _write(path, "".join(json.dumps(r, sort_keys=True, allow_nan=False) + "\n" for r in rows))
    return n


def _report_md(out: Path, rows: Sequence[dict[str, Any]], manifest: Manifest | None, table_md: str,
               figs: Sequence[tuple[str, Path]], notes: Sequence[str], code_md: Sequence[str] = ()) -> str:
    lines = ["# The paper's experiment in SUMO — report", ""]
    lines += list(code_md)
    if manifest:
        cfg = manifest.config
        cmds = [r["command"] for r in manifest.runs if r.get("command")]
        if manifest.command and manifest.command not in cmds:
            cmds.insert(0, manifest.command)
        if cmds:
            lines += ["Made by (each invocation adds to the same result store):", "", "```",
                      *dict.fromkeys(cmds), "```", ""]
        lines.append(f"Config of the latest invocation: episodes per seed and cell {cfg['episodes']}, seeds {cfg['seeds']}, policies "
                     f"{', '.join(cfg['policies'])}, modes {', '.join(cfg['modes'])}, protocols "
                     f"{', '.join(cfg.get('protocols') or ['strict'])}, HighD scenario "
                     f"`{Path(cfg['highd']).stem}`, NGSIM scenario `{Path(cfg['ngsim']).stem if cfg['ngsim'] else '—'}`"
                     + (", fewer episodes per seed for " + ", ".join(f"{p} ({n})" for p, n in cfg["policy_episodes"])
                        if cfg.get("policy_episodes") else "") + ".")
        wall = sum(r["wall_s"] for r in manifest.runs)
        ran = sum(r["episodes_run"] for r in manifest.runs)
        if ran:
            lines.append(f"Wall time over {len(manifest.runs)} invocation(s): {wall:.0f} s for {ran} episodes "
                         f"({ran / wall * 3600:.0f} episodes/h; workers: "
                         f"{', '.join(str(r['workers']) + ' ' + r['backend'] for r in manifest.runs)}).")
        lines.append("")
    if manifest and manifest.renders:
        lines += ["Table, figures and this report rendered from the stored rows by:", "", "```",
                  *manifest.renders, "```", ""]
    ok = [r for r in rows if r["status"] == "ok"]
    if ok:
        per: dict[str, list[float]] = {}
        for r in ok:
            wall = r.get("wall_s")
            per.setdefault(r["policy"], []).append(float(wall) if isinstance(wall, (int, float)) else 0.0)
        lines.append("Per-episode simulation wall time in its worker (mean; episodes/h per process): "
                     + "; ".join(f"{p} {sum(v) / len(v):.2f} s ("
                                 + (f"{3600 * len(v) / sum(v):.0f}/h" if sum(v) > 0 else "n/a") + ")"
                                 for p, v in per.items())
                     + ".")
        lines.append("")
    lines += [table_md.replace("# Results: the paper's Table (tabresults) in SUMO", "## Table").strip(), ""]
    bench = highway_section([r for r in rows if len({x["policy"] for x in rows}) > 1])
    if bench:
        lines += ["## Benchmark: the policies side by side", "",
                  "Per traffic mode and column, a line per policy; the metrics that can separate them "
                  "(docs/benchmark.md).", "", *bench]
    lines += incident_lines(rows)
    if figs:
        lines += ["## Figures", ""]
        for caption, path in figs:
            rel = path.relative_to(out).as_posix()
            lines += [f"### {caption}", "", f"![{caption}]({rel})", ""]
    for n in notes:
        lines.append(f"- {n}")
    lines += ["", f"Re-render from the stored rows (no simulation): `python -m sil_sumo report {out}`", ""]
    return "\n".join(lines)


def incident_lines(rows: Sequence[dict[str, Any]], listed_policy: str = "sil") -> list[str]:
    """Markdown on at-fault collisions and off-road ends: a count per cell and class for every
    policy and protocol, then each one of ``listed_policy`` under the strict protocol, with its
    class and the AV's last decision and explanation (the end of the stored 3 s trace)."""
    ok = [r for r in rows if r["status"] == "ok"]
    bad = [r for r in ok if r.get("at_fault") or r.get("end_reason") == "off_road"]
    lines = ["## At-fault collisions and off-road ends", ""]
    if not bad:
        return lines + [f"None in {len(ok)} episodes.", ""]
    cell = lambda r: (r["mode"], r.get("protocol", "strict"), r["scenario"], r["direction"], r["policy"])  # noqa: E731
    n_cell: dict[tuple, int] = {}
    for r in ok:
        n_cell[cell(r)] = n_cell.get(cell(r), 0) + 1
    counts: dict[tuple, dict[str, int]] = {}
    for r in bad:
        what = r.get("collision_class") if r.get("at_fault") else "off_road"
        counts.setdefault(cell(r), {}).setdefault(str(what), 0)
        counts[cell(r)][str(what)] += 1
    lines += [f"{len(bad)} in {len(ok)} episodes.", "",
              "| mode | protocol | scenario | dir | policy | episodes | at fault / off road, by class |",
              "|---|---|---|---|---|---|---|"]
    for k in sorted(counts):
        lines.append(f"| {' | '.join(k)} | {n_cell[k]} | "
                     + ", ".join(f"{c} {n}" for c, n in sorted(counts[k].items())) + " |")
    mine = sorted((r for r in bad if r["policy"] == listed_policy and r.get("protocol", "strict") == "strict"),
                  key=lambda r: (cell(r), r["seed"], r["episode"]))
    lines += ["", f"Each one of `{listed_policy}` under the strict protocol"
              + (":" if mine else ": none."), ""]
    if mine:
        lines += ["| mode | scenario | dir | seed/episode | t (s) | end | class | last decision |",
                  "|---|---|---|---|---|---|---|---|"]
    for r in mine:
        col = (r.get("extra") or {}).get("collision") or {}
        trace = col.get("trace")
        last = trace[-1] if isinstance(trace, list) and trace else (trace if isinstance(trace, dict) else {})
        expl = str(last.get("explanation", "")).replace("|", "\\|")
        t = col.get("time_s", r.get("time_s"))
        lines.append(f"| {r['mode']} | {r['scenario']} | {r['direction']} | s{r['seed']}/e{r['episode']} "
                     f"| {t if t is None else round(float(t), 2)} | {r['end_reason']} "
                     f"| {r.get('collision_class') or '—'} | {expl or '—'} |")
    return lines + [""]


__all__ = ["Column", "ROWS", "OTHERS_ROWS", "table_rows", "incident_lines", "columns", "table_data", "render_table_md", "render_table_csv",
           "render_report", "compact_store", "load_rows", "footnotes", "header_lines", "code_cells", "code_lines"]
