"""The paper's published figures (Table 'tabresults': HighD L2R / R2L, NGSIM), for side-by-side reports.

Data only: the report layer (``experiments.tables``, ``report``, ``plots``) prints them beside
ours; nothing here computes a metric (``sil_sumo.metrics`` does).
"""
from __future__ import annotations

#: (direction, or 'ngsim' for NGSIM; policy) -> the paper's figure per metric key of ``aggregate``.
PAPER_RESULTS: dict[tuple[str, str], dict[str, float]] = {
    ("l2r", "dnnil"): dict(N_LC=3, T_s=65.28, V_kmh=110.18, SR_d=95.1, SR_c=88),
    ("l2r", "bcmdn"): dict(N_LC=2, T_s=69.67, V_kmh=104.29, SR_d=96, SR_c=88),
    ("l2r", "gail"): dict(N_LC=31, T_s=56.78, V_kmh=117.65, SR_d=88.3, SR_c=46),
    ("l2r", "sil"): dict(N_LC=40, T_s=64.84, V_kmh=116.59, SR_d=100, SR_c=100),
    ("r2l", "dnnil"): dict(N_LC=4, T_s=65.13, V_kmh=109.22, SR_d=94, SR_c=84),
    ("r2l", "bcmdn"): dict(N_LC=5, T_s=76.5, V_kmh=95.5, SR_d=96.6, SR_c=86),
    ("r2l", "gail"): dict(N_LC=23, T_s=50.76, V_kmh=112.5, SR_d=75.6, SR_c=36),
    ("r2l", "sil"): dict(N_LC=38, T_s=64.93, V_kmh=115.72, SR_d=99.3, SR_c=98),
    ("ngsim", "sil"): dict(N_LC=34, T_s=76.38, V_kmh=98.00, SR_d=99, SR_c=96),
}
#: Metrics the paper's table has (the others get no "(paper ...)" reference).
PAPER_METRICS = frozenset({"N_LC", "T_s", "V_kmh", "SR_d", "SR_c"})


def paper_column(scenario: str, direction: str, dataset: str = "") -> str:
    """The first half of a ``PAPER_RESULTS`` key: 'ngsim' for an NGSIM scenario (``dataset``, else
    the scenario's name), else the direction."""
    ngsim = dataset == "ngsim" if dataset else scenario.rsplit("/", 1)[-1].startswith("ngsim")
    return "ngsim" if ngsim else direction


def paper_figure(key: tuple[str, str], metric: str) -> float | None:
    """The paper's figure of one (paper column, policy) and metric, or None (not in its table)."""
    return PAPER_RESULTS.get(key, {}).get(metric)
