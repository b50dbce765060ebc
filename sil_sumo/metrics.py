"""Episode rows and the paper's aggregate metrics (§5): SR_c, SR_d, T, V, N_LC.

SR_c = (1 - N_C / N) * 100 (N_C episodes with a collision of record), SR_d = D / L * 100 with D
the mean distance covered (each capped at L), T the mean mission time, V = D / T in km/h, N_LC
the number of lane changes in the N episodes of one seed (the paper's table scale; per-episode
figures are reported beside it). Aggregates are computed per (scenario, direction, mode,
protocol, policy, seed) and then as mean and 95 % confidence interval over seeds.

Beside the paper's figures: SR_c,AV = (1 - N_C,AV / N) * 100 over at-fault
collisions only; both SR_c and SR_c,AV split by the traffic regime at the episode's start
('free' / 'congested', ``RegimeParams``); episodes that end because the recording ends
(end_reason 'data_end') are NOT missions that failed: they are left out of N of every metric
and counted apart (``N_data_end``); and the surrogate safety measures per episode, minimum TTC
and minimum time headway to the leader, as their median over episodes and the share of
episodes below ``SafetyParams``' thresholds.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from sil_sumo.core.names import EndReason
from sil_sumo.core.params import KMH, LongitudinalParams, SafetyParams
from sil_sumo.core.spec import EPISODE_KEY, EpisodeKeyed

#: Student-t 97.5 % quantiles for small numbers of seeds (df = n - 1); normal beyond the table.
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
         9: 2.262, 10: 2.228, 15: 2.131, 20: 2.086, 30: 2.042}

#: Key of a batch cell: which scenario, direction, traffic mode, protocol, policy and seed.
GROUP_KEYS: tuple[str, ...] = EPISODE_KEY[:-1]
#: Values of key fields that rows written before the field existed lack.
KEY_DEFAULTS: dict[str, Any] = {"protocol": "strict"}
#: end_reason of an episode cut short by the end of the recording (not a failed mission).
DATA_END = EndReason.DATA_END.value
REGIMES: tuple[str, ...] = ("free", "congested")


@dataclass
class EpisodeResult(EpisodeKeyed):
    """One finished (or failed) episode, as stored in ``episodes.jsonl``."""

    scenario: str
    direction: str
    mode: str
    policy: str
    seed: int
    episode: int
    protocol: str = "strict"         #: evaluation protocol: 'strict' (ours) or 'paper' (the authors')
    status: str = "ok"               #: 'ok' or 'failed'
    error: str = ""                  #: the failure message when status == 'failed'
    synthetic: bool = False          #: the scenario's traffic is a synthetic recording
    end_reason: str = ""             #: why it ended: an ``EndReason`` value ('track_length', 'collision', ...)
    collided: bool = False
    at_fault: bool = False
    collision_class: str = ""
    collision_with: str = ""
    distance_m: float = 0.0
    time_s: float = 0.0
    mean_speed_mps: float = 0.0
    lane_changes: int = 0
    min_ttc_s: float = math.inf      #: minimum time-to-collision to the leader (closing only), s
    min_thw_s: float = math.inf      #: minimum time headway to the leader (gap / own speed), s
    min_gap_m: float = math.inf
    #: Traffic regime at the start ('free' / 'congested'), and what it was judged from: the
    #: space-mean speed and the density of the recorded vehicles on the AV's carriageway.
    regime: str = ""
    start_space_mean_speed_mps: float = math.nan
    start_density_veh_km_lane: float = math.nan
    max_abs_jerk_mps3: float = 0.0
    handovers: int = 0
    start_time_s: float = 0.0
    start_lane: int = 0
    start_speed_mps: float = 0.0
    steps: int = 0
    wall_s: float = 0.0
    track_length_m: float = 2100.0
    # --- what the AV does to others (sil_sumo.episode.observers, docs/rss.md) ----------
    # None = not measured (surrogate measures: on where SUMO drives traffic; RSS: with --rss).
    tet_s: float | None = None               #: time exposed to TTC <= TTC* (1.5 s), AV's pairs, s
    tit_s2: float | None = None              #: time-integrated TTC below TTC*, s^2
    tet_s_per_km: float | None = None
    tit_s2_per_km: float | None = None
    induced_hard_brakes: int | None = None   #: SUMO-driven follower braking > 3 m/s^2 after an AV action
    induced_severe_brakes: int | None = None  #: ... > 4.5 m/s^2
    induced_hard_brakes_per_km: float | None = None
    induced_severe_brakes_per_km: float | None = None
    max_induced_decel_mps2: float | None = None
    rss_checked_steps: int | None = None     #: steps with at least one neighbour checked by RSS
    rss_dangerous_steps: int | None = None   #: ... of which RSS-dangerous against someone
    rss_created: int | None = None           #: safe -> dangerous transitions the AV's own action caused
    rss_created_per_km: float | None = None
    rss_other_created: int | None = None     #: ... that the other's action caused
    rss_violations: int | None = None        #: steps the AV's acceleration left the proper response
    rss_violations_per_km: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        """A JSON-ready dict: non-finite numbers become None, numpy scalars plain numbers."""
        return _clean(asdict(self))

    @classmethod
    def from_row(cls, row: dict[str, Any]) -> "EpisodeResult":
        r = dict(row)
        for k in ("min_ttc_s", "min_thw_s", "min_gap_m"):
            if r.get(k) is None:
                r[k] = math.inf
        for k in ("start_space_mean_speed_mps", "start_density_veh_km_lane"):
            if r.get(k) is None:
                r[k] = math.nan
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in r.items() if k in names})


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def section_key(mode: str, protocol: str = "strict") -> str:
    """The report section (and record-file token) of a traffic mode under a protocol:
    'replay' under the default strict protocol, 'replay-paper' under the paper's."""
    return mode if protocol == "strict" else f"{mode}-{protocol}"


def key_value(row: dict[str, Any], k: str) -> Any:
    """``row[k]``, or the default of a key field older rows lack."""
    return row[k] if k in row else KEY_DEFAULTS[k]


def episode_key(row: dict[str, Any]) -> tuple:
    """A stored row's episode key (``EpisodeKeyed.key`` of the result it was made from)."""
    return tuple(key_value(row, k) for k in EPISODE_KEY)


def _finite(values: Iterable[Any]) -> np.ndarray:
    v = np.array([x for x in values if x is not None], dtype=float)
    return v[np.isfinite(v)]


def cell_metrics(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The paper's metrics over the episodes of one cell (failed episodes excluded, counted;
    episodes cut short by the end of the recording excluded, counted as ``N_data_end``)."""
    done = [r for r in rows if r["status"] == "ok"]
    ok = [r for r in done if not (r.get("end_reason") == DATA_END and not r["collided"])]
    n = len(ok)
    out: dict[str, float] = {"N": n, "failed": len(rows) - len(done), "N_data_end": len(done) - n}
    if n == 0:
        return out
    L = float(ok[0]["track_length_m"])
    dist = np.array([min(r["distance_m"], L) for r in ok])
    times = np.array([r["time_s"] for r in ok])
    n_c = sum(bool(r["collided"]) for r in ok)
    out.update(
        SR_c=(1.0 - n_c / n) * 100.0,
        SR_d=float(dist.mean()) / L * 100.0,
        T_s=float(times.mean()),
        V_kmh=float(dist.mean() / times.mean() / KMH) if times.mean() > 0 else 0.0,
        N_LC=float(sum(r["lane_changes"] for r in ok)),
        LC_per_episode=float(np.mean([r["lane_changes"] for r in ok])),
        collisions=float(n_c),
        at_fault=float(sum(bool(r["at_fault"]) for r in ok)),
        handovers=float(sum(r.get("handovers", 0) for r in ok)),
    )
    out["SR_c_AV"] = (1.0 - out["at_fault"] / n) * 100.0
    for regime in REGIMES:
        rs = [r for r in ok if r.get("regime") == regime]
        out[f"N_{regime}"] = float(len(rs))
        if rs:
            out[f"SR_c_{regime}"] = (1.0 - sum(bool(r["collided"]) for r in rs) / len(rs)) * 100.0
            out[f"SR_c_AV_{regime}"] = (1.0 - sum(bool(r["at_fault"]) for r in rs) / len(rs)) * 100.0
    sp = SafetyParams()
    for name, col, limit in (("TTC", "min_ttc_s", sp.critical_ttc_s), ("THW", "min_thw_s", sp.critical_headway_s)):
        if not any(col in r for r in ok):
            continue                  # rows written before the measure existed: not measured
        v = [r.get(col) for r in ok]
        inf = np.array([x is None or not math.isfinite(float(x)) for x in v])  # never closing / no leader
        fin = _finite(v)
        out[f"min_{name}_median_s"] = float(np.median(np.where(inf, np.inf, [0.0 if x is None else float(x) for x in v])))
        out[f"share_{name}_below"] = float(np.sum(fin < limit)) / n * 100.0
    out.update(others_metrics(ok))
    prog = [row_progress(r) for r in ok]
    prog = [x for x in prog if math.isfinite(x)]
    if prog:
        out["progress"] = float(np.mean(prog))
    return out


def free_distance_m(v0_mps: float, duration_s: float, desired_mps: float,
                    lon: LongitudinalParams = LongitudinalParams()) -> float:
    """Distance the AV covers alone on an empty road in ``duration_s`` from ``v0_mps``: its
    catch-up phase saturates the controller, so the speed ramps at max_accel (or max_decel
    above V_d) to V_d and stays there, m (the reference of ``progress``)."""
    if duration_s <= 0:
        return 0.0
    a = lon.max_accel_mps2 if desired_mps >= v0_mps else -lon.max_decel_mps2
    t_ramp = min((desired_mps - v0_mps) / a, duration_s)
    d_ramp = v0_mps * t_ramp + 0.5 * a * t_ramp * t_ramp
    return d_ramp + desired_mps * (duration_s - t_ramp)


def row_progress(row: dict[str, Any]) -> float:
    """Distance covered / ``free_distance_m`` of one strict-protocol row (V_d: the row's input
    ``desired_speed_kmh``, else the paper's 110 km/h); NaN where it does not apply (the paper
    protocol's per-lane V_d, no time)."""
    if row.get("protocol", "strict") != "strict" or not row.get("time_s"):
        return math.nan
    kmh = (row.get("inputs") or {}).get("desired_speed_kmh")
    vd = float(kmh) / 3.6 if kmh is not None else LongitudinalParams().desired_speed_mps
    free = free_distance_m(float(row.get("start_speed_mps") or 0.0), float(row["time_s"]), vd)
    return float(row["distance_m"]) / free if free > 0 else math.nan


#: What the AV does to others: (cell metric stem, row field). Per km = the cell's sum
#: over its summed distance; per episode = the mean over its episodes; only over the rows that
#: measured it (the field is None elsewhere: no SUMO-driven traffic, or no --rss).
OTHERS_FIELDS: tuple[tuple[str, str], ...] = (
    ("TET", "tet_s"), ("TIT", "tit_s2"), ("induced_hard", "induced_hard_brakes"),
    ("induced_severe", "induced_severe_brakes"), ("RSS_created", "rss_created"),
    ("RSS_violations", "rss_violations"))


def others_metrics(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """``<stem>_per_km`` and ``<stem>_per_episode`` of each ``OTHERS_FIELDS`` entry measured in ``rows``."""
    out: dict[str, float] = {}
    for stem, col in OTHERS_FIELDS:
        rs = [r for r in rows if r.get(col) is not None]
        if not rs:
            continue
        total = float(sum(r[col] for r in rs))
        km = sum(float(r["distance_m"]) for r in rs) / 1000.0
        out[f"{stem}_per_km"] = total / km if km > 0 else math.nan
        out[f"{stem}_per_episode"] = total / len(rs)
    return out


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % confidence interval (Student t) of ``values``."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), 0.0
    if not np.isfinite(v).all():      # e.g. a median min TTC of inf (never closing in): no CI
        return float(v.mean()) if not np.isnan(v).any() else math.nan, math.nan
    df = len(v) - 1
    t = _T975.get(df) or next((q for d, q in sorted(_T975.items()) if d >= df), 1.96)
    return float(v.mean()), float(t * v.std(ddof=1) / math.sqrt(len(v)))


#: Per-seed figures averaged over seeds (mean and 95 % CI) by ``aggregate``.
AVERAGED_METRICS: tuple[str, ...] = (
    "N_LC", "LC_per_episode", "T_s", "V_kmh", "SR_d", "SR_c", "SR_c_AV", "collisions", "at_fault",
    "handovers", *(f"SR_c{av}_{g}" for g in REGIMES for av in ("", "_AV")),
    "min_TTC_median_s", "share_TTC_below", "min_THW_median_s", "share_THW_below",
    *(f"{stem}_{per}" for stem, _ in OTHERS_FIELDS for per in ("per_km", "per_episode")), "progress")


def aggregate(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (scenario, direction, mode, policy): each metric's mean and 95 % CI over seeds."""
    cells: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault(tuple(key_value(r, k) for k in GROUP_KEYS), []).append(r)
    per_seed: dict[tuple, list[dict[str, float]]] = {}
    for key, rs in sorted(cells.items()):
        per_seed.setdefault(key[:-1], []).append(cell_metrics(rs))
    out = []
    for key, ms in per_seed.items():
        row: dict[str, Any] = dict(zip(GROUP_KEYS[:-1], key))
        row["seeds"] = len(ms)
        row["episodes"] = int(sum(m["N"] for m in ms))
        row["failed"] = int(sum(m["failed"] for m in ms))
        for count in ("N_data_end", *(f"N_{g}" for g in REGIMES)):
            row[count] = int(sum(m.get(count, 0) for m in ms))
        for metric in AVERAGED_METRICS:
            vals = [m[metric] for m in ms if metric in m]
            row[metric], row[metric + "_ci"] = mean_ci(vals)
        out.append(row)
    return out
