"""The ALKS set (UN R157 test scenarios, ASAM OpenSCENARIO): run it with policies, classify with cc.

``run_alks`` builds each scenario's cases (``sil_sumo.suite.alks.select``: the concrete file and
a seeded sample of its variation grid, or the full grid), runs them with each policy (the
suite's runtime, through ``batch.execute``: one or more worker processes), and stores one
row per case and policy in the result store of ``run`` (``ResultStore``: resume, one writer,
inputs checked). The ``cc`` driver (UN R157's competent and careful driver) always runs too: a
case whose collision cc avoids is
*preventable*, one where cc collides is *unpreventable* (the cut-in file: its unavoidable
cases, 4.4_2, must not count as failures; cc decides which they are). ``alks_table`` is the
ALKS table: per scenario, the cases run, what could not run and why, and per policy the
collisions, split into preventable and unpreventable.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from converters.scenario_files import sha256_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import POLICY_NAMES
from sil_sumo.core.provenance import code_provenance
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.batch import execute
from sil_sumo.experiments.inputs import policy_inputs
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import EpisodeResult
from sil_sumo.policies.neural import default_checkpoint
from sil_sumo.suite.alks import AlksParams, AlksScenario, Selection, catalogue, select
from sil_sumo.suite.runtime import case_spec, run_spec

#: The reference driver that classifies the cases.
JUDGE = "cc"
#: Neural policies: run only when their checkpoint exists (the ALKS run never trains).
NEURAL = ("dnnil", "bcmdn", "gail")
TABLE_FILE = "alks_table.md"
#: The scenario of an ALKS row is this prefix + the scenario's key, e.g. 'alks/4.4_1'.
ALKS_PREFIX = "alks/"
SUMMARY_FILE = "alks_summary.json"


@dataclass(frozen=True)
class ScenarioFacts:
    """What the ALKS table says of one scenario besides its rows: its grid, the valid and the
    discarded combinations, the case indices run, and what could not run (count and reasons,
    by kind and in detail)."""

    key: str
    name: str
    grid: int
    discarded: int
    valid: int
    cases: tuple[int, ...]
    not_runnable: int
    why: str
    why_detail: str

    @classmethod
    def of(cls, sel: Selection) -> "ScenarioFacts":
        return cls(sel.scenario.key, sel.scenario.name, sel.grid, sel.discarded, sel.valid,
                   tuple(c.index for c in sel.cases), len(sel.unsupported), _reasons(sel), _reasons(sel, detail=True))


@dataclass
class AlksReport:
    """What one ALKS run produced: each scenario's facts, the policies run (and skipped, with the
    reason), the rows by (scenario key, case index, policy), and the wall time, s."""

    facts: list[ScenarioFacts]
    policies: list[str]
    skipped: dict[str, str] = field(default_factory=dict)
    rows: dict[tuple[str, int, str], dict[str, Any]] = field(default_factory=dict)
    wall_s: float = 0.0


def runnable_policies(policies: Sequence[str], av_scenario: str) -> tuple[list[str], dict[str, str]]:
    """The policies to run (cc added last) and those skipped with the reason (a neural policy
    without its checkpoint)."""
    sc = load_scenario(av_scenario)
    out, skipped = [], {}
    for p in policies:
        if p not in POLICY_NAMES:
            raise SilSumoError(f"unknown policy {p!r} (known: {', '.join(POLICY_NAMES)})")
        if p in NEURAL and not default_checkpoint(p, sc, None).is_file():
            skipped[p] = f"no checkpoint at {default_checkpoint(p, sc, None)}"
            continue
        if p not in out:
            out.append(p)
    if JUDGE not in out:
        out.append(JUDGE)
    return out, skipped


def _inputs(sc: AlksScenario, policy: str) -> dict[str, Any]:
    """What a row is made from besides its key: the code, the scenario files' hashes and the
    policy's inputs (SIL's rules)."""
    out: dict[str, Any] = {**code_provenance(), "alks_template": sha256_of(sc.template)}
    if sc.variation is not None:
        out["alks_variation"] = sha256_of(sc.variation)
    out.update(policy_inputs(policy, {}))
    return out


def run_alks(policies: Sequence[str], out_dir: str | Path, seed: int = 0, full_grid: bool = False,
             keys: Sequence[str] | None = None, params: AlksParams = AlksParams(),
             progress: Callable[[str], None] | None = None, explain: bool = False,
             rss: bool = True, workers: int = 1) -> AlksReport:
    """Run the ALKS set (module docstring); rows already in ``out_dir``'s store are reused. The
    cases run through ``batch.execute`` (``workers`` processes, each rebuilding its cases from
    the files: ``runtime.run_spec``). With ``explain``, each step's decision goes to
    ``out_dir/traces/KEY/POLICY/explanations/``; with ``rss`` (the suite's default) every step is
    judged by RSS (ad-rss), the rows' ``rss_*`` fields."""
    t0 = time.perf_counter()
    todo, skipped = runnable_policies(policies, params.av_scenario)
    store = ResultStore(out_dir)
    store.lock("suite alks")
    report = AlksReport([], todo, skipped)
    try:
        specs: list[tuple[str, int, EpisodeSpec]] = []
        for sc in catalogue():
            if keys and sc.key not in keys:
                continue
            sel = select(sc, seed, full_grid, params)
            report.facts.append(ScenarioFacts.of(sel))
            for case in sel.cases:
                for pol in todo:
                    traces = Path(out_dir).resolve() / "traces" / sc.key / pol
                    trace = {"explain": True, "record_dir": str(traces)} if explain else {}
                    specs.append((sc.key, case.index, case_spec(
                        case, pol, inputs=tuple(sorted(_inputs(sc, pol).items())), rss=rss, **trace)))
            if progress:
                progress(f"{sc.key}: {len(sel.cases)} cases, {len(sel.unsupported)} not runnable")

        def done(res: EpisodeResult) -> None:
            if progress:
                progress(f"{res.scenario} {res.episode} {res.policy}: {res.status} {res.end_reason}"
                         + (" collision" if res.collided else ""))

        execute([s for _, _, s in specs], store, workers=workers, runner=run_spec, on_result=done)
        for key, index, spec in specs:
            report.rows[(key, index, spec.policy)] = store.rows[spec.key()]
    finally:
        store.unlock()
    report.wall_s = time.perf_counter() - t0
    return report


def _reasons(sel: Selection, detail: bool = False) -> str:
    """Why the tried combinations of ``sel`` could not run, with counts: by kind (the reason's
    text before its first ':'), or each distinct reason with ``detail``."""
    counts: dict[str, int] = {}
    for _, why in sel.unsupported:
        k = why if detail else why.split(":")[0]
        counts[k] = counts.get(k, 0) + 1
    return "; ".join(f"{n} x {why}" for why, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def summary(report: AlksReport) -> list[dict[str, Any]]:
    """Per scenario and policy: cases, failed runs, cases without a row (a store whose run was
    stopped), collisions and how cc classes them."""
    out = []
    for sf in report.facts:
        key, idx = sf.key, sf.cases
        judge = {i: report.rows.get((key, i, JUDGE)) for i in idx}
        preventable = {i for i, r in judge.items() if r and r.get("status") == "ok" and not r.get("collided")}
        unpreventable = {i for i, r in judge.items() if r and r.get("status") == "ok" and r.get("collided")}
        for pol in report.policies:
            rows = {i: report.rows.get((key, i, pol)) for i in idx}
            ok = {i: r for i, r in rows.items() if r and r.get("status") == "ok"}
            missing = sum(1 for r in rows.values() if r is None)
            coll = {i for i, r in ok.items() if r.get("collided")}
            out.append({"scenario": key, "name": sf.name, "policy": pol,
                        "grid": sf.grid, "discarded": sf.discarded, "valid": sf.valid,
                        "cases": len(idx), "failed": len(idx) - len(ok) - missing, "missing": missing,
                        "not_runnable": sf.not_runnable, "not_runnable_why": sf.why,
                        "not_runnable_detail": sf.why_detail,
                        "preventable_cases": len(preventable), "unpreventable_cases": len(unpreventable),
                        "collisions": len(coll), "collisions_preventable": len(coll & preventable),
                        "collisions_unpreventable": len(coll & unpreventable),
                        "at_fault": sum(1 for i in coll if ok[i].get("at_fault")),
                        "preventable_collision_cases": sorted(coll & preventable)})
    return out


def _per_km(rows: list[dict[str, Any]], field: str) -> float:
    """A per-case count summed over the rows that measured it, per km they drove."""
    got = [r for r in rows if r.get(field) is not None]
    km = sum(r["distance_m"] for r in got) / 1000.0
    return sum(float(r[field]) for r in got) / km if got and km > 0 else math.nan


def totals(report: AlksReport) -> list[dict[str, Any]]:
    """Per policy over the whole ALKS set: cases, collisions (preventable / unpreventable, at
    fault), RSS-dangerous situations the AV created and proper-response violations per km."""
    per = summary(report)
    out = []
    for pol in report.policies:
        rows = [r for (_, _, p), r in report.rows.items() if p == pol and r.get("status") == "ok"]
        mine = [x for x in per if x["policy"] == pol]
        out.append({"policy": pol, "cases": len(rows), "km": sum(r["distance_m"] for r in rows) / 1000.0,
                    "collisions": sum(x["collisions"] for x in mine),
                    "collisions_preventable": sum(x["collisions_preventable"] for x in mine),
                    "collisions_unpreventable": sum(x["collisions_unpreventable"] for x in mine),
                    "at_fault": sum(x["at_fault"] for x in mine),
                    "rss_created_per_km": _per_km(rows, "rss_created"),
                    "rss_violations_per_km": _per_km(rows, "rss_violations")})
    return out


def _rate(v: float) -> str:
    """A rate per km, or 'n/a' where RSS did not run (``--no-rss``)."""
    return f"{v:.2f}" if math.isfinite(v) else "n/a"


def alks_table(report: AlksReport) -> str:
    """The ALKS table (markdown): one line per scenario, one column group per policy."""
    rows = summary(report)
    pols = report.policies
    head = ("| scenario | grid (valid) | cases run | not runnable | cc: preventable / unpreventable | "
            + " | ".join(f"{p}: coll. (prev./unprev.)" for p in pols) + " |")
    lines = [head, "|" + "---|" * (5 + len(pols))]
    by = {(r["scenario"], r["policy"]): r for r in rows}
    for sf in report.facts:
        k = sf.key
        j = by[(k, JUDGE)] if JUDGE in pols else by[(k, pols[0])]
        cells = [f"{k} {sf.name}", f"{sf.grid} ({sf.valid})", str(len(sf.cases)),
                 f"{sf.not_runnable}" + (f": {sf.why}" if sf.not_runnable else ""),
                 f"{j['preventable_cases']} / {j['unpreventable_cases']}"]
        for p in pols:
            r = by[(k, p)]
            fail = ((f", {r['failed']} failed" if r["failed"] else "")
                    + (f", {r['missing']} not run" if r["missing"] else ""))
            cells.append(f"{r['collisions']} ({r['collisions_preventable']}/{r['collisions_unpreventable']}){fail}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| policy | cases | km | collisions | in preventable cases | in unpreventable cases | at fault "
              "| RSS: dangerous situations created / km | RSS: proper-response violations / km |",
              "|---|---|---|---|---|---|---|---|---|"]
    for t in totals(report):
        lines.append(f"| {t['policy']} | {t['cases']} | {t['km']:.1f} | {t['collisions']} | "
                     f"{t['collisions_preventable']} | {t['collisions_unpreventable']} | {t['at_fault']} | "
                     f"{_rate(t['rss_created_per_km'])} | {_rate(t['rss_violations_per_km'])} |")
    for p, why in report.skipped.items():
        lines.append(f"\n{p}: not run ({why}).")
    return "\n".join(lines) + "\n"


def is_alks_row(row: dict[str, Any]) -> bool:
    """A row of the ALKS set (its scenario is 'alks/KEY')."""
    return str(row.get("scenario", "")).startswith(ALKS_PREFIX)


def report_from_rows(rows: Sequence[dict[str, Any]], out_dir: str | Path) -> AlksReport:
    """The ``AlksReport`` of an ALKS store's rows, without running anything: each scenario's
    facts (grid, not runnable and why) from the run's ``alks_summary.json``, or, without it,
    from the scenario files (``select`` with the rows' seed and the default sample)."""
    rows = [r for r in rows if is_alks_row(r)]
    if not rows:
        raise SilSumoError(f"{out_dir}: no ALKS rows (scenario alks/KEY)")
    seen = {r["policy"] for r in rows}
    order = [p for p in POLICY_NAMES if p in seen and p != JUDGE] + sorted(seen - set(POLICY_NAMES))
    report = AlksReport([], order + ([JUDGE] if JUDGE in seen else []))
    for r in rows:
        report.rows[(r["scenario"][len(ALKS_PREFIX):], int(r["episode"]), r["policy"])] = r
    indices: dict[str, list[int]] = {}
    for key, i, _ in report.rows:
        indices.setdefault(key, [])
        if i not in indices[key]:
            indices[key].append(i)
    path = Path(out_dir) / SUMMARY_FILE
    stored: dict[str, dict[str, Any]] = {}
    if path.is_file():
        try:
            for x in json.loads(path.read_text(encoding="utf-8")).get("rows", []):
                stored.setdefault(x["scenario"], x)
        except (json.JSONDecodeError, KeyError, AttributeError) as exc:
            raise SilSumoError(f"{path}: not an ALKS summary ({exc})") from None
    seed = int(rows[0]["seed"])
    for sc in catalogue():
        x = stored.get(sc.key)
        if x is not None:
            report.facts.append(ScenarioFacts(sc.key, x["name"], int(x["grid"]), int(x["discarded"]), int(x["valid"]),
                                              tuple(sorted(indices.get(sc.key, ()))), int(x["not_runnable"]),
                                              x["not_runnable_why"], x["not_runnable_detail"]))
        elif sc.key in indices:
            f = ScenarioFacts.of(select(sc, seed))
            report.facts.append(ScenarioFacts(f.key, f.name, f.grid, f.discarded, f.valid,
                                              tuple(sorted(indices[sc.key])), f.not_runnable, f.why, f.why_detail))
    return report


def write_outputs(report: AlksReport, out_dir: str | Path) -> tuple[Path, Path]:
    """The table (markdown) and the summary (JSON) beside the rows, each written to a
    temporary name, then renamed."""
    out_dir = Path(out_dir)
    paths = []
    for name, text in ((TABLE_FILE, alks_table(report)),
                       (SUMMARY_FILE, json.dumps({"wall_s": report.wall_s, "policies": report.policies,
                                                  "skipped": report.skipped, "rows": summary(report),
                                                  "totals": totals(report)},
                                                 indent=1, sort_keys=True) + "\n")):
        path = out_dir / name
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
        paths.append(path)
    return paths[0], paths[1]


def render_alks_store(out_dir: str | Path, rows: Sequence[dict[str, Any]]) -> tuple[Path, Path]:
    """Re-render ``alks_table.md`` and ``alks_summary.json`` of an ALKS store from its rows
    (``report``), keeping the run's recorded wall time."""
    report = report_from_rows(rows, out_dir)
    path = Path(out_dir) / SUMMARY_FILE
    if path.is_file():
        report.wall_s = float(json.loads(path.read_text(encoding="utf-8")).get("wall_s") or 0.0)
    return write_outputs(report, out_dir)
