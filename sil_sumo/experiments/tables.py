"""The one results-table renderer: metric rows x columns of ``metrics.aggregate`` cells, in Markdown.

``table.md`` of ``report``/``experiment`` and the table ``run`` prints are both made here. The
rows' labels that name a threshold are built from the parameters the metric itself uses
(``SafetyParams`` for the min TTC / THW shares, ``SurrogateParams`` for TET/TIT and induced
braking), so a changed threshold changes its label. Nothing here computes a metric.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, NamedTuple, Sequence

from sil_sumo.core.params import SafetyParams, SurrogateParams
from sil_sumo.experiments.paper_results import PAPER_RESULTS, paper_column
from sil_sumo.metrics import aggregate, section_key


class TableRow(NamedTuple):
    """One row of a results table: the aggregate key, its label, the number format, and
    whether the paper's figure is printed beside it."""

    metric: str
    label: str
    fmt: str
    paper: bool = False


def result_rows(safety: SafetyParams | None = None) -> tuple[TableRow, ...]:
    """The rows every results table has (the paper's metrics and ours), labels from ``safety``
    (default ``SafetyParams()``, the thresholds ``metrics.cell_metrics`` uses)."""
    safety = safety or SafetyParams()
    ttc, thw = f"{safety.critical_ttc_s:g}", f"{safety.critical_headway_s:g}"
    return (
        TableRow("N_LC", "N_LC (lane changes per seed)", "{:.0f}", True),
        TableRow("LC_per_episode", "lane changes / episode", "{:.2f}"),
        TableRow("T_s", "T (s)", "{:.2f}", True),
        TableRow("V_kmh", "V (km/h)", "{:.2f}", True),
        TableRow("progress", "progress (distance / alone on an empty road)", "{:.3f}"),
        TableRow("SR_d", "SR_d (%)", "{:.1f}", True),
        TableRow("SR_c", "SR_c (%)", "{:.1f}", True),
        TableRow("collisions", "collisions per seed", "{:.1f}"),
        TableRow("at_fault", "at-fault collisions per seed", "{:.1f}"),
        TableRow("SR_c_AV", "SR_c,AV (%, at-fault collisions only)", "{:.1f}"),
        TableRow("SR_c_free", "SR_c, free-flow starts (%)", "{:.1f}"),
        TableRow("SR_c_congested", "SR_c, congested starts (%)", "{:.1f}"),
        TableRow("SR_c_AV_free", "SR_c,AV, free-flow starts (%)", "{:.1f}"),
        TableRow("SR_c_AV_congested", "SR_c,AV, congested starts (%)", "{:.1f}"),
        TableRow("min_TTC_median_s", "min TTC to leader, median (s)", "{:.2f}"),
        TableRow("share_TTC_below", f"episodes with min TTC < {ttc} s (%)", "{:.1f}"),
        TableRow("min_THW_median_s", "min time headway to leader, median (s)", "{:.2f}"),
        TableRow("share_THW_below", f"episodes with min THW < {thw} s (%)", "{:.1f}"),
    )


def others_rows(sur: SurrogateParams | None = None) -> tuple[TableRow, ...]:
    """What the AV does to others (docs/rss.md), labels from ``sur`` (default ``SurrogateParams()``,
    the observers'): shown where measured."""
    sur = sur or SurrogateParams()
    ttc, hard, severe = (f"{sur.ttc_threshold_s:g}", f"{sur.induced_decel_mps2:g}",
                         f"{sur.induced_severe_decel_mps2:g}")
    return (
        TableRow("TET_per_km", f"TET, time with TTC <= {ttc} s, AV's pairs (s/km)", "{:.2f}"),
        TableRow("TET_per_episode", "TET per episode (s)", "{:.2f}"),
        TableRow("TIT_per_km", f"TIT, time-integrated TTC below {ttc} s (s²/km)", "{:.3f}"),
        TableRow("TIT_per_episode", "TIT per episode (s²)", "{:.3f}"),
        TableRow("induced_hard_per_km", f"braking > {hard} m/s² induced in SUMO-driven followers (/km)", "{:.3f}"),
        TableRow("induced_hard_per_episode", "... per episode", "{:.3f}"),
        TableRow("induced_severe_per_km", f"braking > {severe} m/s² induced (/km)", "{:.3f}"),
        TableRow("induced_severe_per_episode", "... per episode", "{:.3f}"),
        TableRow("RSS_created_per_km", "RSS-dangerous situations created by the AV (/km)", "{:.3f}"),
        TableRow("RSS_created_per_episode", "... per episode", "{:.2f}"),
        TableRow("RSS_violations_per_km", "steps outside RSS's proper response (/km)", "{:.2f}"),
        TableRow("RSS_violations_per_episode", "... per episode", "{:.2f}"),
    )


ROWS: tuple[TableRow, ...] = result_rows()
OTHERS_ROWS: tuple[TableRow, ...] = others_rows()


def table_rows(cells: Sequence[dict[str, Any]]) -> tuple[TableRow, ...]:
    """The rows of one section's table: ``ROWS``, then the ``OTHERS_ROWS`` some column measured."""
    return ROWS + tuple(r for r in OTHERS_ROWS if any(r.metric in c and math.isfinite(c[r.metric]) for c in cells))


def fmt_value(v: float | None, fmt: str) -> str:
    """A number in ``fmt``; '∞' for +inf, '–' for not measured (None, NaN)."""
    if v == math.inf:
        return "∞"
    return fmt.format(v) if v is not None and math.isfinite(v) else "–"


def cell_text(a: dict[str, Any], row: TableRow, paper: tuple[str, str] | None = None) -> str:
    """One cell: mean, '± CI' (more than one seed), '(paper x)' when ``paper`` names its column."""
    v, ci = a.get(row.metric, math.nan), a.get(row.metric + "_ci", math.nan)
    text = fmt_value(v, row.fmt)
    if a["seeds"] > 1 and ci is not None and math.isfinite(ci) and math.isfinite(v):
        text += " ± " + row.fmt.format(ci)
    if row.paper and paper is not None:
        ref = PAPER_RESULTS.get(paper, {}).get(row.metric)
        if ref is not None:
            text += f" (paper {row.fmt.format(ref)})"
    return text


def episodes_text(c: dict[str, Any]) -> str:
    """The episodes row's cell: episodes (seeds x N), regimes at the start, failed, cut short."""
    return (f"{c['episodes']} ({c['seeds']} × {c['episodes'] // max(c['seeds'], 1)})"
            + (f"; {c['N_free']} free / {c['N_congested']} congested"
               if c.get("N_free", 0) + c.get("N_congested", 0) else "")
            + (f", {c['failed']} failed" if c["failed"] else "")
            + (f", {c['N_data_end']} cut by the recording's end (not counted)" if c.get("N_data_end") else ""))


def metric_table(cells: Sequence[dict[str, Any]], labels: Sequence[str],
                 paper: Callable[[dict[str, Any]], tuple[str, str] | None] = lambda c: None) -> list[str]:
    """Markdown lines of one table: a column per cell (header ``labels``), a row per metric of
    ``table_rows``, then the episodes row; ``paper(cell)`` names the cell's paper column."""
    head = ["Metric", *labels]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table_rows(cells):
        out.append("| " + " | ".join([row.label] + [cell_text(c, row, paper(c)) for c in cells]) + " |")
    out.append("| " + " | ".join(["episodes (seeds × N)"] + [episodes_text(c) for c in cells]) + " |")
    return out


def run_table(rows: Sequence[dict[str, Any]]) -> str:
    """The table ``run`` prints: one column per (scenario, direction, mode, protocol, policy)
    of ``rows``, the paper's figure beside ours where its table has the column."""
    agg = aggregate(rows)
    labels = [f"{Path(a['scenario']).stem} {a['direction'].upper()} "
              f"{section_key(a['mode'], a.get('protocol', 'strict'))} {a['policy']}" for a in agg]
    paper = lambda a: (paper_column(a["scenario"], a["direction"]), a["policy"])  # noqa: E731
    return "\n".join(metric_table(agg, labels, paper))


__all__ = ["TableRow", "ROWS", "OTHERS_ROWS", "result_rows", "others_rows", "table_rows", "fmt_value",
           "cell_text", "episodes_text", "metric_table", "run_table"]
