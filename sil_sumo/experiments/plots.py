"""The experiment's figures (matplotlib, Agg, PNG) from stored rows and sample-episode steps.

Per-metric bars with 95 % CI and the paper's figures; speed and lane profiles of sample
episodes; a space-time diagram of the AV among the recorded traffic; where collisions happened
(x, lane, class); how often each SIL rule fired and which lane action it removed.
"""
from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from converters.parquet import read_parquet
from converters.scenario_files import read_tracks
from sil_sumo.cache import data_dir_from, ensure_converted
from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.params import KMH
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.experiments.paper import STEPS_DIR, Manifest  # noqa: E402
from sil_sumo.experiments.paper_results import PAPER_RESULTS  # noqa: E402
from sil_sumo.metrics import section_key  # noqa: E402

FIG_DIR = "figures"
#: (aggregate key, axis label, paper key or None, factor applied to the paper's figure).
BAR_METRICS: tuple[tuple[str, str, str | None, float], ...] = (
    ("LC_per_episode", "lane changes / episode", "N_LC", 0.01),
    ("T_s", "T (s)", "T_s", 1.0),
    ("V_kmh", "V (km/h)", "V_kmh", 1.0),
    ("SR_d", "SR_d (%)", "SR_d", 1.0),
    ("SR_c", "SR_c (%)", "SR_c", 1.0),
    ("SR_c_AV", "SR_c,AV (%, at-fault only)", None, 1.0),
    ("SR_c_free", "SR_c, free-flow starts (%)", None, 1.0),
    ("SR_c_congested", "SR_c, congested starts (%)", None, 1.0),
    ("share_TTC_below", "episodes with min TTC < 1.5 s (%)", None, 1.0),
)
POLICY_COLOURS = {"sil": "tab:green", "dnnil": "tab:blue", "bcmdn": "tab:purple", "gail": "tab:red",
                  "keep": "tab:gray", "idm": "tab:brown"}
LANE_ACTIONS = ("LLC", "RLC", "LK")


def _colour(policy: str) -> str:
    return POLICY_COLOURS.get(policy, "tab:olive")


#: One word of a figure's file name: letters, digits, '_', '-' and '.' (never '..', never a path).
NAME_TOKEN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")


def figure_path(figdir: Path, kind: str, *words: str) -> Path:
    """``figdir/KIND_WORD_..png``; each word must be a file-name token (a mode, a scenario name...)
    and the result must lie in ``figdir``, else ``SilSumoError`` (no path is built from data)."""
    for w in words:
        if not NAME_TOKEN.fullmatch(str(w)) or ".." in str(w):
            raise SilSumoError(f"{figdir}: figure name {kind}_{w!s:.60}: {w!s:.60} is not a name "
                               f"(letters, digits, '_', '-', '.')")
    path = figdir / ("_".join((kind, *map(str, words))) + ".png")
    if path.parent != figdir:
        raise SilSumoError(f"{path}: figure name outside {figdir}")  # pragma: no cover - tokens forbid it
    return path


def _save(fig: Any, path: Path, dpi: int = 110) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with safe_io.atomic_path(path, ".tmp.png") as tmp:
            with open(tmp, "wb") as f:
                fig.savefig(f, dpi=dpi, bbox_inches="tight", format="png")
    finally:
        plt.close(fig)
    return path


def metric_bars(cells: Sequence[dict[str, Any]], mode: str, path: Path) -> Path:
    """One panel per metric: our mean with its 95 % CI per column, the paper's figure as a marker."""
    fig, axes = plt.subplots(3, 3, figsize=(14, 11))
    labels = [c["column"].label.replace("HighD ", "") for c in cells]
    xs = np.arange(len(cells))
    for ax, (metric, label, paper_key, factor) in zip(axes.flat, BAR_METRICS):
        vals = np.array([c.get(metric, math.nan) for c in cells], dtype=float)
        cis = np.array([c.get(metric + "_ci", 0.0) if c["seeds"] > 1 else 0.0 for c in cells], dtype=float)
        cis = np.nan_to_num(cis)
        ax.bar(xs, vals, yerr=cis, capsize=3, color=[_colour(c["column"].policy) for c in cells],
               alpha=0.85, label="this run (mean ± 95 % CI)")
        if paper_key:
            refs = [PAPER_RESULTS.get(c["column"].paper_key, {}).get(paper_key) for c in cells]
            px = [x for x, r in zip(xs, refs) if r is not None]
            py = [r * factor for r in refs if r is not None]
            if px:
                ax.scatter(px, py, marker="D", color="black", zorder=3, s=28,
                           label="paper" + (" (N_LC / 100)" if factor != 1.0 else ""))
        ax.set_xticks(xs, labels, rotation=45, ha="right", fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        top = np.nanmax(np.concatenate([vals + cis, [1e-9]]))
        # All metrics are >= 0; rates are <= 100 % (a wide CI over few seeds is clipped, not hidden).
        ax.set_ylim(0, 110 if metric.startswith(("SR", "share")) else max(top * 1.15, 1e-3))
        ax.legend(fontsize=7, loc="lower right" if metric.startswith("SR") else "best")
    fig.suptitle(f"Paper metrics, {mode} traffic (bars: this run; diamonds: the paper's Table)")
    fig.tight_layout()
    return _save(fig, path)


def load_steps(out: Path) -> dict[str, pd.DataFrame]:
    """Sample-episode step tables by name ('SCEN__DIR_MODE_POLICY_sS_eE')."""
    d = Path(out) / STEPS_DIR
    return {p.stem: read_parquet(p).to_pandas() for p in sorted(d.glob("*.parquet"))} if d.is_dir() else {}


def parse_step_name(name: str) -> dict[str, Any]:
    scen, rest = name.split("__", 1)
    direction, mode, *policy, seed, episode = rest.split("_")
    return {"scenario": scen, "direction": direction, "mode": mode, "policy": "_".join(policy),
            "seed": int(seed[1:]), "episode": int(episode[1:])}


def profiles(steps: dict[str, pd.DataFrame], mode: str, path: Path) -> Path | None:
    """Speed and lane over time, one column per scenario/direction: every policy on the same
    sample episode (same start), the episode where the longest sample ran."""
    by: dict[tuple[str, str], dict[int, list[tuple[str, pd.DataFrame]]]] = {}
    for name, df in steps.items():
        info = parse_step_name(name)
        if info["mode"] != mode or df.empty:
            continue
        by.setdefault((info["scenario"], info["direction"]), {}).setdefault(info["episode"], []).append((info["policy"], df))
    if not by:
        return None
    keys = sorted(by)
    styles = ("-", "--", "-.", ":")
    fig, axes = plt.subplots(2, len(keys), figsize=(5.2 * len(keys), 6.5), squeeze=False, sharex="col")
    for j, key in enumerate(keys):
        ep = max(by[key], key=lambda e: (max(len(df) for _, df in by[key][e]), -e))
        lanes_seen: set[int] = set()
        for k, (policy, df) in enumerate(sorted(by[key][ep])):
            t = df["t"].to_numpy() - df["t"].iloc[0]
            kw = dict(color=_colour(policy), label=policy, lw=2.6 - 0.5 * (k % 4), ls=styles[k % 4])
            axes[0, j].plot(t, df["speed_mps"].to_numpy() / KMH, **kw)
            axes[1, j].step(t, df["lane"].to_numpy(), where="post", **kw)
            lanes_seen |= set(df["lane"].astype(int).tolist())
        axes[0, j].set_title(f"{key[0]} {key[1].upper()} (sample episode {ep}, first seed)", fontsize=10)
        axes[0, j].set_ylabel("speed (km/h)")
        axes[1, j].set_ylabel("lane index (0 = rightmost)")
        axes[1, j].set_xlabel("time since episode start (s)")
        top = max(lanes_seen) if lanes_seen else 0
        axes[1, j].set_yticks(range(0, top + 1))
        axes[1, j].set_ylim(-0.5, top + 0.5)
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle(f"Speed and lane profiles of sample episodes, {mode} traffic")
    fig.tight_layout()
    return _save(fig, path)


def _tracks_for(scenario: str, manifest: Manifest | None) -> pd.DataFrame | None:
    """The recorded traffic of ``scenario`` (its converted tracks.parquet), converting it if needed."""
    cols = ["vehicle_id", "time_s", "x_m", "direction", "lane_index"]
    src = manifest.sources.get(scenario) if manifest else None
    if src and ScenarioFiles(Path(src["folder"])).tracks.is_file():
        return read_tracks(ScenarioFiles(Path(src["folder"])).tracks, columns=cols)
    try:
        data_dir = manifest.config.get("data_dir") if manifest else ""
        files = ensure_converted(load_scenario(scenario), data_dir_from(data_dir or None), quiet=True)
        return read_tracks(files.tracks, columns=cols)
    except Exception:  # noqa: BLE001 - a figure is skipped (with a note), the report still renders
        return None


def _scenario_of(label: str, manifest: Manifest | None) -> str:
    if manifest:
        for name, src in manifest.sources.items():
            if Path(name).stem == label or src.get("name") == label:
                return name
    return label


def _broken(t: np.ndarray, x: np.ndarray, max_dt_s: float, max_dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``t, x`` with NaN inserted where time or position jumps (a line break there)."""
    cut = np.where((np.diff(t) > max_dt_s) | (np.abs(np.diff(x)) > max_dx_m))[0] + 1
    return np.insert(t.astype(float), cut, np.nan), np.insert(x.astype(float), cut, np.nan)


def space_time(df: pd.DataFrame, tracks: pd.DataFrame, direction: str, title: str, path: Path) -> Path:
    """One panel per lane: x over time of the recorded vehicles in it (grey) and of the AV while
    in it (black; treadmill wraps break the line)."""
    t0, t1 = float(df["t"].min()), float(df["t"].max())
    tr = tracks[(tracks["direction"] == direction) & (tracks["time_s"] >= t0) & (tracks["time_s"] <= t1)]
    lanes = sorted(set(tr["lane_index"].unique().tolist()) | set(df["lane"].unique().tolist()), reverse=True)
    lanes = [int(l) for l in lanes if l >= 0]
    fig, axes = plt.subplots(len(lanes), 1, figsize=(11, 2.2 * len(lanes) + 1.2), sharex=True, squeeze=False)
    t, x, lane = df["t"].to_numpy(), df["x"].to_numpy().astype(float), df["lane"].to_numpy()
    for ax, L in zip(axes[:, 0], lanes):
        sub = tr[tr["lane_index"] == L]
        for _, g in sub.groupby("vehicle_id", sort=False):
            g = g.sort_values("time_s").iloc[::3]
            tt, xx = _broken(g["time_s"].to_numpy(), g["x_m"].to_numpy(), 0.5, 30.0)
            ax.plot(tt, xx, color="0.55", lw=0.6)
        xa = np.where(lane == L, x, np.nan)
        tt, xx = _broken(t, xa, 1.0, 20.0)
        ax.plot(tt, xx, color="black", lw=2.4)
        ax.set_ylabel(f"lane {L}\nx (m)")
        ax.grid(alpha=0.3)
    axes[0, 0].plot([], [], color="0.55", lw=1, label="recorded vehicles")
    axes[0, 0].plot([], [], color="black", lw=2.4, label="AV")
    axes[0, 0].legend(fontsize=8, loc="upper left")
    axes[-1, 0].set_xlabel("simulation time (s)")
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path, dpi=80 if len(lanes) > 3 else 100)  # dense traffic: keep the PNG small


def _section(row: dict[str, Any]) -> str:
    return section_key(row["mode"], row.get("protocol", "strict"))


def collision_places(rows: Sequence[dict[str, Any]], mode: str, path: Path) -> Path | None:
    """Where collisions happened (x and lane of the AV's last recorded step) and their classes."""
    hits = []
    n_cell: Counter = Counter(f"{Path(r['scenario']).stem} {r['direction'].upper()} {r['policy']}"
                              for r in rows if r["status"] == "ok" and _section(r) == mode)
    for r in rows:
        if r["status"] != "ok" or not r["collided"] or _section(r) != mode:
            continue
        col = (r.get("extra") or {}).get("collision") or {}
        trace = col.get("trace") or []
        last = trace[-1] if trace else {}
        hits.append({"policy": r["policy"], "cell": f"{Path(r['scenario']).stem} {r['direction'].upper()} {r['policy']}",
                     "x": last.get("x", math.nan), "lane": last.get("lane", -1),
                     "class": r.get("collision_class") or "unknown", "at_fault": bool(r["at_fault"])})
    if not hits:
        return None
    h = pd.DataFrame(hits)
    classes = sorted(h["class"].unique())
    cmap = plt.get_cmap("Set1")
    ccol = {c: cmap(i % 9) for i, c in enumerate(classes)}
    cells = sorted(h["cell"].unique())
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(15, 6), gridspec_kw={"width_ratios": [1.6, 1]})
    rng = np.random.default_rng(0)  # jitter only, for overlapping markers
    markers = "os^Dvx*P"
    for i, cell in enumerate(cells):
        g = h[h["cell"] == cell]
        ax1.scatter(g["x"], g["lane"] + rng.uniform(-0.25, 0.25, len(g)) + 0.0, c=[ccol[c] for c in g["class"]],
                    marker=markers[i % len(markers)], s=[60 if f else 25 for f in g["at_fault"]],
                    edgecolors="black", linewidths=0.4, label=cell)
    for c in classes:
        ax1.scatter([], [], color=ccol[c], label=f"class: {c}")
    ax1.set_xlabel("AV x at the collision (m, SUMO frame)")
    ax1.set_ylabel("AV lane index (jittered)")
    ax1.set_title("Where collisions happened (big marker = at fault)")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7, ncol=2)
    counts = h.groupby(["cell", "class"]).size().unstack(fill_value=0).reindex(cells)
    ylabels = [f"{c} ({n_cell[c]} ep.)" for c in cells]
    bottom = np.zeros(len(cells))
    for c in classes:
        v = counts[c].to_numpy() if c in counts else np.zeros(len(cells))
        ax2.barh(ylabels, v, left=bottom, color=ccol[c], label=c)
        bottom += v
    ax2.set_xlabel("collisions (all seeds)")
    ax2.set_title("Collision classes per cell")
    ax2.legend(fontsize=8)
    fig.suptitle(f"Collisions, {mode} traffic")
    fig.tight_layout()
    return _save(fig, path)


def rule_counts(steps: dict[str, pd.DataFrame], mode: str) -> tuple[Counter, Counter, int, int]:
    """(fired rule -> steps, (rule, removed action) -> steps, steps, episodes) over SIL sample episodes."""
    fired: Counter = Counter()
    removed: Counter = Counter()
    n_steps = n_eps = 0
    for name, df in steps.items():
        info = parse_step_name(name)
        if info["mode"] != mode or "fired" not in df or not df["fired"].astype(bool).any():
            continue
        n_eps += 1
        n_steps += len(df)
        for cell in df["fired"]:
            fired.update(r for r in cell.split(",") if r)
        for cell in df["removed"]:
            for item in filter(None, cell.split(";")):
                action, rule, _kind = item.split(":")
                removed[(rule, action)] += 1
    return fired, removed, n_steps, n_eps


def rule_firing(steps: dict[str, pd.DataFrame], mode: str, path: Path) -> Path | None:
    """How often each rule fired (share of steps) and which lane action it removed from the choice."""
    fired, removed, n_steps, n_eps = rule_counts(steps, mode)
    if not n_steps:
        return None
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(14, 5.5))
    rules = [r for r, _ in fired.most_common()]
    ax1.barh(rules[::-1], [100.0 * fired[r] / n_steps for r in rules[::-1]], color="tab:green")
    ax1.set_xlabel("steps where the rule fired (%)")
    ax1.set_title(f"Rule firing ({n_steps} steps of {n_eps} sample episodes)")
    ax1.grid(axis="x", alpha=0.3)
    rrules = sorted({r for r, _ in removed}, key=lambda r: -sum(removed[(r, a)] for a in LANE_ACTIONS))
    y = np.arange(len(rrules))
    left = np.zeros(len(rrules))
    acol = {"LLC": "tab:blue", "RLC": "tab:orange", "LK": "tab:red"}
    for a in LANE_ACTIONS:
        v = np.array([100.0 * removed[(r, a)] / n_steps for r in rrules])
        ax2.barh(y, v, left=left, color=acol[a], label=f"removed {a}")
        left += v
    ax2.set_yticks(y, rrules)
    ax2.invert_yaxis()
    ax2.set_xlabel("steps where the rule removed the action (%)")
    ax2.set_title("Which lane action each rule removed")
    ax2.legend(fontsize=8)
    ax2.grid(axis="x", alpha=0.3)
    fig.suptitle(f"SIL rules, {mode} traffic")
    fig.tight_layout()
    return _save(fig, path)


def make_figures(out: Path, rows: Sequence[dict[str, Any]], manifest: Manifest | None,
                 tables: dict[str, list[dict[str, Any]]]) -> tuple[list[tuple[str, Path]], list[str]]:
    """Every figure for ``report.md``: [(caption, path)], and notes on figures that were skipped."""
    out = Path(out)
    figdir = out / FIG_DIR
    figs: list[tuple[str, Path]] = []
    notes: list[str] = []
    steps = load_steps(out)
    for mode, cells in tables.items():
        if cells:
            figs.append((f"Metrics with 95 % CI vs the paper — {mode}", metric_bars(cells, mode, figure_path(figdir, "bars", mode))))
        p = profiles(steps, mode, figure_path(figdir, "profiles", mode))
        if p:
            figs.append((f"Speed and lane profiles of sample episodes — {mode}", p))
        else:
            notes.append(f"no sample-episode steps for {mode}: no profile figure")
        # Space-time: the first policy's longest sample episode per scenario and direction. Only
        # where the traffic is the recording (replay); elsewhere SUMO drives it, unrecorded.
        seen: set[tuple[str, str]] = set()
        if not mode.startswith("replay"):
            notes.append(f"{mode} traffic is driven by SUMO, not the recording: no space-time diagram")
            seen = {(parse_step_name(n)["scenario"], parse_step_name(n)["direction"]) for n in steps}
        first_policy = (manifest.config["policies"][0] if manifest and manifest.config.get("policies") else "sil")
        for name in sorted(steps, key=lambda n: (parse_step_name(n)["policy"] != first_policy, -len(steps[n]), n)):
            info = parse_step_name(name)
            key = (info["scenario"], info["direction"])
            if info["mode"] != mode or key in seen:
                continue
            seen.add(key)
            tracks = _tracks_for(_scenario_of(info["scenario"], manifest), manifest)
            if tracks is None:
                notes.append(f"recorded traffic of {info['scenario']} not found: no space-time diagram")
                continue
            title = (f"Space-time: AV ({info['policy']}) among the recorded traffic, {info['scenario']} "
                     f"{info['direction'].upper()}, {mode}, seed {info['seed']} episode {info['episode']}")
            p = space_time(steps[name], tracks, info["direction"], title,
                           figure_path(figdir, "spacetime", info["scenario"], info["direction"], mode))
            figs.append((f"Space-time diagram, {info['scenario']} {info['direction'].upper()} ({info['policy']}) — {mode}", p))
        p = collision_places(rows, mode, figure_path(figdir, "collisions", mode))
        if p:
            figs.append((f"Where collisions happened — {mode}", p))
        else:
            notes.append(f"no collisions in {mode} traffic: no collision figure")
        p = rule_firing(steps, mode, figure_path(figdir, "rules", mode))
        if p:
            figs.append((f"Rule firing and removed actions (SIL sample episodes) — {mode}", p))
        else:
            notes.append(f"no SIL sample-episode decisions for {mode}: no rule figure")
    return figs, notes


__all__ = ["make_figures", "metric_bars", "profiles", "space_time", "collision_places", "rule_firing",
           "rule_counts", "load_steps", "parse_step_name"]
