"""The benchmark table: every policy side by side on the metrics that can separate them.

Two sources, one layout (a line per policy, a column per metric, mean ± 95 % CI, Student t):

- **the critical suite** (a ``suite critical`` store): the cases are the units, since each case
  runs once (one seed per family); a share (e.g. of preventable cases with a collision) is the
  mean of a 0/1 per case, a rate per km the ratio of sums with its delta-method interval
  (``ratio_estimate``); collisions in preventable cases are judged by the ``cc`` driver's rows;
- **highway episodes** (an ``experiment`` store, e.g. reactive highd_25 / ngsim_us101 at one
  desired speed): the seeds are the units, through ``metrics.aggregate`` (the paper table's
  per-seed means and intervals).

A mark says where a policy and the reference column (``REFERENCE``, SIL: the paper's claim is
about it) differ beyond their intervals: ▲ (higher) / ▼ (lower) when the two 95 % intervals do
not overlap; below each table, every pair of policies that does so, per metric (docs/benchmark.md
says what this test can and cannot tell). Nothing here runs a simulation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from sil_sumo.core.params import KMH, SafetyParams, SurrogateParams
from sil_sumo.experiments.suite import POLICY_ORDER, REFERENCE_POLICY, case_id, classify
from sil_sumo.experiments.tables import fmt_value
from sil_sumo.metrics import aggregate, mean_ci

#: The column every other policy is compared with (the marks).
REFERENCE = "sil"
#: The mark of a policy above / below the reference beyond both intervals.
MARK_HIGHER, MARK_LOWER = "▲", "▼"


@dataclass(frozen=True)
class Estimate:
    """A mean (or a ratio) with the half-width of its 95 % interval over ``n`` units."""

    mean: float
    ci: float
    n: int
    #: An asymmetric interval (``share_estimate``'s Wilson interval), else mean -+ ci.
    bounds: tuple[float, float] | None = None

    def interval(self) -> tuple[float, float]:
        return self.bounds if self.bounds is not None else (self.mean - self.ci, self.mean + self.ci)

    def beyond(self, other: "Estimate") -> int:
        """+1 / -1 when this interval lies wholly above / below ``other``'s, 0 when they overlap
        (or either is not measured or has no interval)."""
        vals = (self.mean, self.ci, other.mean, other.ci)
        if not all(v is not None and math.isfinite(v) for v in vals) or self.n < 2 or other.n < 2:
            return 0
        lo, hi = self.interval()
        olo, ohi = other.interval()
        return 1 if lo > ohi else -1 if hi < olo else 0


NOT_MEASURED = Estimate(math.nan, math.nan, 0)


def mean_estimate(values: Sequence[float]) -> Estimate:
    """Mean and 95 % Student-t interval of ``values`` (``metrics.mean_ci``)."""
    if not values:
        return NOT_MEASURED
    m, ci = mean_ci(values)
    return Estimate(m, ci, len(values))


def share_estimate(hits: int, n: int, z: float = 1.959964) -> Estimate:
    """A share in % of ``n`` cases with its 95 % Wilson score interval (a 0/1 per case: Student t
    gives a zero-width interval at 0 of 372; Wilson gives 0-1.0 %)."""
    if n == 0:
        return NOT_MEASURED
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo, hi = max(0.0, centre - half) * 100.0, min(1.0, centre + half) * 100.0
    return Estimate(p * 100.0, (hi - lo) / 2.0, n, (lo, hi))


def ratio_estimate(num: Sequence[float], den: Sequence[float], scale: float = 1.0) -> Estimate:
    """sum(num) / sum(den) x ``scale`` with its delta-method 95 % interval over the units
    (z_i = (num_i - R den_i) / mean(den), Student t on z): a rate per km over cases of unequal length."""
    n = len(num)
    total = float(sum(den))
    if n == 0 or total <= 0:
        return NOT_MEASURED
    r = float(sum(num)) / total
    if n < 2:
        return Estimate(r * scale, 0.0, n)
    z = (np.asarray(num, dtype=float) - r * np.asarray(den, dtype=float)) / (total / n)
    _, ci = mean_ci(list(z))
    return Estimate(r * scale, ci * scale, n)


@dataclass(frozen=True)
class BenchMetric:
    """One column of a benchmark table: its key, label and number format."""

    key: str
    label: str
    fmt: str


def suite_metrics(safety: SafetyParams | None = None, sur: SurrogateParams | None = None) -> tuple[BenchMetric, ...]:
    """The suite's benchmark columns, threshold labels from the params the measures use."""
    safety, sur = safety or SafetyParams(), sur or SurrogateParams()
    return (
        BenchMetric("coll_prev", "collisions in preventable cases (share of them, %)", "{:.1f}"),
        BenchMetric("off_road", "off-road ends (share of cases, %)", "{:.1f}"),
        BenchMetric("rss_created", "RSS: dangerous situations the AV created / km", "{:.2f}"),
        BenchMetric("rss_violations", "RSS: proper-response violations / km", "{:.1f}"),
        BenchMetric("induced_hard", f"induced braking > {sur.induced_decel_mps2:g} m/s² / km", "{:.2f}"),
        BenchMetric("induced_severe", f"induced braking > {sur.induced_severe_decel_mps2:g} m/s² / km", "{:.2f}"),
        BenchMetric("tet", f"TET (TTC <= {sur.ttc_threshold_s:g} s) per case (s)", "{:.2f}"),
        BenchMetric("tit", "TIT per case (s²)", "{:.3f}"),
        BenchMetric("ttc_below", f"cases with min TTC < {safety.critical_ttc_s:g} s (%)", "{:.1f}"),
        BenchMetric("progress", "progress (vs alone on an empty road)", "{:.3f}"),
        BenchMetric("V_kmh", "V (km/h)", "{:.1f}"),
    )


def highway_metrics(safety: SafetyParams | None = None, sur: SurrogateParams | None = None) -> tuple[BenchMetric, ...]:
    """The highway episodes' benchmark columns (``aggregate`` keys; no preventable split: no judge)."""
    safety, sur = safety or SafetyParams(), sur or SurrogateParams()
    return (
        BenchMetric("collisions", "collisions per seed", "{:.1f}"),
        BenchMetric("at_fault", "at-fault collisions per seed", "{:.1f}"),
        BenchMetric("RSS_created_per_km", "RSS: dangerous situations the AV created / km", "{:.2f}"),
        BenchMetric("RSS_violations_per_km", "RSS: proper-response violations / km", "{:.1f}"),
        BenchMetric("induced_hard_per_km", f"induced braking > {sur.induced_decel_mps2:g} m/s² / km", "{:.3f}"),
        BenchMetric("induced_severe_per_km", f"induced braking > {sur.induced_severe_decel_mps2:g} m/s² / km",
                    "{:.3f}"),
        BenchMetric("TET_per_km", f"TET (TTC <= {sur.ttc_threshold_s:g} s) / km (s)", "{:.2f}"),
        BenchMetric("TIT_per_km", "TIT / km (s²)", "{:.3f}"),
        BenchMetric("min_TTC_median_s", "min TTC to leader, median (s)", "{:.2f}"),
        BenchMetric("share_TTC_below", f"episodes with min TTC < {safety.critical_ttc_s:g} s (%)", "{:.1f}"),
        BenchMetric("progress", "progress (vs alone on an empty road)", "{:.3f}"),
        BenchMetric("V_kmh", "V (km/h)", "{:.1f}"),
    )


def desired_speeds(rows: Sequence[dict[str, Any]]) -> list[float]:
    """The desired speeds V_d (km/h) recorded in the rows' inputs, sorted."""
    return sorted({float(v) for r in rows if (v := (r.get("inputs") or {}).get("desired_speed_kmh")) is not None})


def policies_in(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The policies of ``rows`` in the tables' order (``suite.POLICY_ORDER``, then the others)."""
    seen = {r["policy"] for r in rows}
    return [p for p in POLICY_ORDER if p in seen] + sorted(seen - set(POLICY_ORDER))


def suite_estimates(rows: Sequence[dict[str, Any]], safety: SafetyParams | None = None
                    ) -> dict[str, dict[str, Estimate]]:
    """Per policy of a suite store's rows, each ``suite_metrics`` column over its cases; the
    preventable cases are those the ``cc`` driver's rows have no collision in."""
    safety = safety or SafetyParams()
    preventable = classify(rows)
    out: dict[str, dict[str, Estimate]] = {}
    for pol in policies_in(rows):
        ok = [r for r in rows if r["policy"] == pol and r.get("status") == "ok"]
        prev = [r for r in ok if preventable.get(case_id(r)) is True]

        def rate(field: str, ok: list[dict[str, Any]] = ok) -> Estimate:
            got = [r for r in ok if r.get(field) is not None]
            return ratio_estimate([float(r[field]) for r in got], [float(r["distance_m"]) for r in got], 1000.0)

        def per_case(field: str, ok: list[dict[str, Any]] = ok) -> Estimate:
            return mean_estimate([float(r[field]) for r in ok if r.get(field) is not None])

        ttc = [r.get("min_ttc_s") for r in ok]
        prog = [float(p) for r in ok if (p := (r.get("extra") or {}).get("progress")) is not None]
        out[pol] = {
            "coll_prev": share_estimate(sum(bool(r["collided"]) for r in prev), len(prev)),
            "off_road": share_estimate(sum(r.get("end_reason") == "off_road" for r in ok), len(ok)),
            "rss_created": rate("rss_created"), "rss_violations": rate("rss_violations"),
            "induced_hard": rate("induced_hard_brakes"), "induced_severe": rate("induced_severe_brakes"),
            "tet": per_case("tet_s"), "tit": per_case("tit_s2"),
            "ttc_below": share_estimate(sum(t is not None and float(t) < safety.critical_ttc_s for t in ttc), len(ttc)),
            "progress": mean_estimate(prog),
            "V_kmh": mean_estimate([float(r["mean_speed_mps"]) / KMH for r in ok]),
        }
    return out


def suite_counts(rows: Sequence[dict[str, Any]]) -> dict[str, str]:
    """Per policy: 'collisions in preventable cases / preventable cases; cases; lowest min TTC'."""
    preventable = classify(rows)
    out = {}
    for pol in policies_in(rows):
        ok = [r for r in rows if r["policy"] == pol and r.get("status") == "ok"]
        prev = [r for r in ok if preventable.get(case_id(r)) is True]
        ttc = [float(r["min_ttc_s"]) for r in ok if r.get("min_ttc_s") is not None]
        out[pol] = (f"{sum(bool(r['collided']) for r in prev)} / {len(prev)}", str(len(ok)),
                    fmt_value(min(ttc) if ttc else math.inf, "{:.2f}"))
    return {p: " | ".join(v) for p, v in out.items()}


def highway_estimates(rows: Sequence[dict[str, Any]]
                      ) -> dict[tuple[str, str, str, str], dict[str, dict[str, Estimate]]]:
    """Per (scenario, direction, mode, protocol) block: per policy, each ``aggregate`` metric as
    an ``Estimate`` over seeds."""
    out: dict[tuple[str, str, str, str], dict[str, dict[str, Estimate]]] = {}
    for a in aggregate(rows):
        block = (a["scenario"], a["direction"], a["mode"], a.get("protocol", "strict"))
        out.setdefault(block, {})[a["policy"]] = {
            m.key: Estimate(a.get(m.key, math.nan), a.get(m.key + "_ci", math.nan), int(a["seeds"]))
            for m in highway_metrics()}
    order = {p: i for i, p in enumerate(POLICY_ORDER)}
    return {b: dict(sorted(v.items(), key=lambda kv: order.get(kv[0], len(order)))) for b, v in out.items()}


def _cell(e: Estimate, fmt: str, ref: Estimate | None) -> str:
    text = fmt_value(e.mean, fmt)
    if e.bounds is not None:
        text += f" [{fmt.format(e.bounds[0])}, {fmt.format(e.bounds[1])}]"
    elif e.n > 1 and e.ci is not None and math.isfinite(e.ci) and math.isfinite(e.mean):
        text += " ± " + fmt.format(e.ci)
    if ref is not None:
        text += {1: " " + MARK_HIGHER, -1: " " + MARK_LOWER, 0: ""}[e.beyond(ref)]
    return text


def separations(est: dict[str, dict[str, Estimate]], metrics: Sequence[BenchMetric]) -> list[str]:
    """Per metric, every pair of policies whose 95 % intervals do not overlap ('a > b')."""
    lines = []
    pols = list(est)
    for m in metrics:
        pairs = []
        for i, a in enumerate(pols):
            for b in pols[i + 1:]:
                s = est[a][m.key].beyond(est[b][m.key])
                if s:
                    pairs.append(f"{a} > {b}" if s > 0 else f"{b} > {a}")
        if pairs:
            lines.append(f"- {m.label}: {', '.join(pairs)}")
    return lines


def bench_table(est: dict[str, dict[str, Estimate]], metrics: Sequence[BenchMetric],
                extra: tuple[str, Callable[[str], str]] | None = None, reference: str = REFERENCE) -> list[str]:
    """Markdown lines: a line per policy, a column per metric (mean ± CI, ▲/▼ against
    ``reference`` beyond both intervals); ``extra`` = (header cells, policy -> cells) put first."""
    shown = [m for m in metrics if any(math.isfinite(e[m.key].mean) for e in est.values())]
    head = ["policy"] + ([extra[0]] if extra else []) + [m.label for m in shown]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * (len(head) + (extra[0].count("|") if extra else 0))]
    ref = est.get(reference)
    for pol, e in est.items():
        cells = [pol] + ([extra[1](pol)] if extra else [])
        cells += [_cell(e[m.key], m.fmt, ref[m.key] if ref is not None and pol != reference else None) for m in shown]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


METHOD_NOTE = (f"Mean ± half-width of the 95 % confidence interval (Student t; a share of cases: [its 95 % "
               f"Wilson interval]). {MARK_HIGHER} / {MARK_LOWER}: "
               f"the policy's interval lies wholly above / below {REFERENCE}'s (non-overlapping intervals; "
               "a conservative test, see docs/benchmark.md).")


def suite_section(rows: Sequence[dict[str, Any]], title: str = "Benchmark: the critical suite") -> list[str]:
    """The suite's benchmark section (Markdown lines) from a suite store's rows."""
    rows = [r for r in rows if str(r.get("scenario", "")).startswith("critical/")]
    if not rows:
        return []
    est = suite_estimates(rows)
    counts = suite_counts(rows)
    speeds = desired_speeds(rows)
    judged = REFERENCE_POLICY in est
    lines = [f"## {title}", "",
             f"{len({case_id(r) for r in rows})} cases, V_d {', '.join(f'{v:g}' for v in speeds)} km/h; units: "
             f"the cases (one run each). Preventable = the {REFERENCE_POLICY} driver has no collision in it"
             + ("." if judged else f" (no {REFERENCE_POLICY} rows: no preventable split)."), ""]
    lines += bench_table(est, suite_metrics(),
                         ("collisions in preventable cases / preventable | cases | lowest min TTC (s)",
                          lambda p: counts[p]))
    lines += ["", METHOD_NOTE, "", "Pairs beyond their intervals:", ""]
    lines += separations(est, suite_metrics()) or ["- none"]
    return lines + [""]


def highway_section(rows: Sequence[dict[str, Any]], label: str = "") -> list[str]:
    """The highway episodes' benchmark section: one table per (scenario, direction, mode,
    protocol) block of an experiment store's rows; ``label`` starts each title (e.g. 'V_d 130
    km/h: '), else the title names the V_d recorded in the rows."""
    est = highway_estimates(rows)
    if not est:
        return []
    speeds = desired_speeds(rows)
    vd = f", V_d {', '.join(f'{v:g}' for v in speeds)} km/h" if speeds and not label else ""
    lines = []
    for (scen, direction, mode, protocol), by in est.items():
        any_pol = next(iter(by.values()))
        n = next(iter(any_pol.values())).n
        lines += [f"### {label}{Path(scen).stem} {direction.upper()}, {mode} traffic, {protocol} protocol{vd}", "",
                  f"Units: the seeds ({n}); each seed's figure is its episodes' (metrics.aggregate).", ""]
        lines += bench_table(by, highway_metrics())
        lines += ["", "Pairs beyond their intervals:", ""]
        lines += separations(by, highway_metrics()) or ["- none"]
        lines.append("")
    return lines + [METHOD_NOTE, ""]


def csv_lines(blocks: Sequence[tuple[str, dict[str, dict[str, Estimate]], Sequence[BenchMetric]]]) -> str:
    """``benchmark.csv``: block, policy, metric, mean, the 95 % interval, units, mark against the reference."""
    out = ["block,policy,metric,mean,lo95,hi95,units,vs_" + REFERENCE]
    num = lambda v: "" if v is None or not math.isfinite(v) else f"{v:.6g}"  # noqa: E731
    for block, est, metrics in blocks:
        ref = est.get(REFERENCE)
        for pol, e in est.items():
            for m in metrics:
                x = e[m.key]
                s = x.beyond(ref[m.key]) if ref is not None and pol != REFERENCE else 0
                lo, hi = x.interval() if x.ci is not None and math.isfinite(x.ci) else (math.nan, math.nan)
                out.append(",".join([block, pol, m.key, num(x.mean), num(lo), num(hi), str(x.n),
                                     {1: "higher", -1: "lower", 0: ""}[s]]))
    return "\n".join(out) + "\n"


__all__ = ["Estimate", "BenchMetric", "REFERENCE", "mean_estimate", "share_estimate", "ratio_estimate", "suite_metrics",
           "highway_metrics", "suite_estimates", "highway_estimates", "bench_table", "separations",
           "suite_section", "highway_section", "csv_lines"]
