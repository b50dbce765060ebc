"""``experiment benchmark``: every policy on the benchmark's sources, and its report ``benchmark.md``.

The experiment runs reactive highway episodes (HighD and NGSIM scenarios) for every policy at
each desired speed, one result store per speed (``OUT/reactive_v<V_d>``: the paper experiment's
store, resumable, ``report``-able on its own; V_d is not part of a row's key, so two speeds
cannot share a store). ``benchmark.md`` puts beside them the critical suite's and the ALKS set's
stores that ``suite critical`` / ``suite alks`` made (``--suite``, ``--alks``): the benchmark
table of each (``experiments.benchmark``) and the ALKS table. ``OUT/benchmark.json`` records
the sources and the commands, so ``report OUT`` re-renders it from the stored rows.

``render_folder`` is what ``report DIR`` does with any results folder: a benchmark folder, a
suite store, an ALKS store or an experiment store, each to its own report.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import POLICY_NAMES
from sil_sumo.experiments.alks import alks_table, is_alks_row, render_alks_store, report_from_rows
from sil_sumo.experiments.benchmark import (
    csv_lines,
    highway_estimates,
    highway_metrics,
    highway_section,
    suite_estimates,
    suite_metrics,
    suite_section,
)
from sil_sumo.experiments.paper import PaperConfig, run_experiment
from sil_sumo.experiments.report import load_rows, open_store, render_report
from sil_sumo.experiments.store import EPISODES_FILE
from sil_sumo.experiments.suite import REPORT_FILE as SUITE_REPORT_FILE
from sil_sumo.experiments.suite import render_suite_report
from sil_sumo.suite.critical import SUITE, families

MANIFEST_FILE = "benchmark.json"
REPORT_FILE = "benchmark.md"
CSV_FILE = "benchmark.csv"
#: Every policy the benchmark compares, in its tables' order.
BENCHMARK_POLICIES: tuple[str, ...] = ("keep", "idm", "sil", "dnnil", "bcmdn", "gail", "cc")
#: The desired speeds of the highway part: the paper's 110 km/h and the second standard setting.
BENCHMARK_SPEEDS_KMH: tuple[float, ...] = (110.0, 130.0)
#: Traffic mode of the highway part: SUMO's drivers react to the AV, so what it does to them shows.
BENCHMARK_MODE = "reactive"


@dataclass(frozen=True)
class BenchmarkConfig:
    """What ``experiment benchmark`` runs and which suite / ALKS stores its report reads."""

    policies: tuple[str, ...] = BENCHMARK_POLICIES
    speeds_kmh: tuple[float, ...] = BENCHMARK_SPEEDS_KMH
    highd: str = "highd_25"
    ngsim: str = "ngsim_us101"                  #: '' = no NGSIM part
    directions: tuple[str, ...] = ()            #: only these travel directions (empty: all)
    seeds: int = 5
    episodes: int = 10                          #: per seed and cell
    rss: bool = False                           #: the RSS judge on the highway episodes (several x per step)
    train: bool = False                         #: train a missing neural checkpoint (else leave it out, said)
    suite: str = ""                             #: a ``suite critical`` store ('' = none)
    alks: str = ""                              #: a ``suite alks`` store ('' = none)

    def paper_config(self, speed_kmh: float) -> PaperConfig:
        """The paper experiment's config of the highway part at one desired speed."""
        return PaperConfig(episodes=self.episodes, seeds=tuple(range(self.seeds)), policies=self.policies,
                           modes=(BENCHMARK_MODE,), highd=self.highd, ngsim=self.ngsim,
                           ngsim_policies=self.policies, sample_episodes=0, train=self.train, rss=self.rss,
                           desired_speed_kmh=float(speed_kmh), directions=self.directions)


def speed_dir(out: Path, speed_kmh: float) -> Path:
    """The store of the highway part at one desired speed: OUT/reactive_v<V_d>."""
    return Path(out) / f"{BENCHMARK_MODE}_v{speed_kmh:g}"


@dataclass
class BenchmarkManifest:
    """``OUT/benchmark.json``: the config and every command that ran or rendered into OUT."""

    config: dict[str, Any]
    commands: list[str] = field(default_factory=list)
    runs: list[dict[str, Any]] = field(default_factory=list)

    def write(self, out: Path) -> Path:
        path = Path(out) / MANIFEST_FILE
        safe_io.write_text(path, json.dumps(asdict(self), indent=2, sort_keys=True) + "\n")
        return path

    @classmethod
    def read(cls, out: Path) -> "BenchmarkManifest | None":
        path = Path(out) / MANIFEST_FILE
        if not path.is_file():
            return None
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise SilSumoError(f"{path}: not a benchmark manifest (JSON): {exc}") from None
        if not isinstance(d, dict) or not isinstance(d.get("config"), dict):
            raise SilSumoError(f"{path}: field 'config': missing or not an object")
        return cls(d["config"], list(d.get("commands") or []), list(d.get("runs") or []))


def config_of(d: dict[str, Any]) -> BenchmarkConfig:
    """A ``BenchmarkConfig`` from its JSON form (lists back to tuples; unknown keys ignored)."""
    names = set(BenchmarkConfig.__dataclass_fields__)
    kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in names}
    return BenchmarkConfig(**kw)


def run_benchmark(cfg: BenchmarkConfig, out: str | Path, workers: int = 1, command: str = "",
                  on_result: Callable[[Any], None] | None = None,
                  say: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or resume) the highway part into OUT/reactive_v<V_d>, then render ``benchmark.md``."""
    out = Path(out)
    bad = [p for p in cfg.policies if p not in POLICY_NAMES]
    if bad:
        raise SilSumoError(f"--policies {' '.join(bad)}: unknown (known: {', '.join(POLICY_NAMES)})")
    if cfg.seeds < 2:
        raise SilSumoError("--seeds must be >= 2 (the intervals are over seeds)")
    for name, path in (("--suite", cfg.suite), ("--alks", cfg.alks)):
        if path and not _has_rows(Path(path)):
            raise SilSumoError(f"{name} {path}: no {EPISODES_FILE}(.gz) there")
    out.mkdir(parents=True, exist_ok=True)
    old = BenchmarkManifest.read(out)
    config = asdict(cfg)
    for key in ("suite", "alks"):   # kept relative to OUT, so that the folder moves with its stores
        if config.get(key):
            config[key] = _rel(out, Path(config[key]))
    manifest = BenchmarkManifest(config, list(old.commands) if old else [], list(old.runs) if old else [])
    if command and command not in manifest.commands:
        manifest.commands.append(command)
    manifest.write(out)
    for v in cfg.speeds_kmh:
        t0 = time.perf_counter()
        say(f"benchmark: {BENCHMARK_MODE} highway episodes at V_d {v:g} km/h -> {speed_dir(out, v)}")
        got = run_experiment(cfg.paper_config(v), speed_dir(out, v), workers=workers, command=command,
                             on_result=on_result, say=say)
        render_report(speed_dir(out, v), figures=False)
        manifest.runs.append({"speed_kmh": v, "episodes_run": got["run"], "planned": got["planned"],
                              "wall_s": round(time.perf_counter() - t0, 1), "workers": workers,
                              "unavailable": got["unavailable"]})
        manifest.write(out)
    return {"report": render_benchmark(out), "runs": manifest.runs}


def _has_rows(path: Path) -> bool:
    return (path / EPISODES_FILE).is_file() or (path / (EPISODES_FILE + ".gz")).is_file()


def render_benchmark(out: str | Path) -> Path:
    """``OUT/benchmark.md`` and ``benchmark.csv`` from the stored rows of the benchmark's sources."""
    out = Path(out)
    manifest = BenchmarkManifest.read(out)
    if manifest is None:
        raise SilSumoError(f"{out / MANIFEST_FILE}: no such file (run 'experiment benchmark --out {out}' first)")
    cfg = config_of(manifest.config)
    suite, alks = (out / p if p else None for p in (cfg.suite, cfg.alks))   # relative to OUT
    lines = ["# Benchmark: every policy side by side", "",
             "Made by (each invocation adds to the same stores):", "", "```", *manifest.commands, "```", ""]
    blocks: list[tuple[str, Any, Any]] = []
    if suite is not None and _has_rows(suite):
        rows = [r for r in load_rows(suite) if str(r.get("scenario", "")).startswith(SUITE + "/")]
        link = _rel(out, suite / SUITE_REPORT_FILE)
        lines += [f"Critical suite: `{_rel(out, suite)}` ([its report]({link})).", ""]
        lines += suite_section(rows, "(a) The critical suite")
        blocks.append(("suite", suite_estimates(rows), suite_metrics()))
    if alks is not None and _has_rows(alks):
        rows = load_rows(alks)
        lines += ["## (a) The ALKS set (UN R157 scenarios, ASAM OpenSCENARIO)", "",
                  f"Store: `{_rel(out, alks)}`; per scenario the cases run, what cannot run and why, and per policy "
                  "the collisions (in preventable / unpreventable cases, as the cc driver classes them).", "",
                  alks_table(report_from_rows(rows, alks)), ""]
    lines += ["## (b) Highway episodes, reactive traffic", ""]
    for v in cfg.speeds_kmh:
        d = speed_dir(out, v)
        if not _has_rows(d):
            lines += [f"V_d {v:g} km/h: not run yet (`{d}`).", ""]
            continue
        rows = load_rows(d)
        lines += [f"Store: `{d.name}/` ([its table]({d.name}/table.md)).", ""]
        lines += highway_section(rows, f"V_d {v:g} km/h: ")
        for (scen, direction, mode, protocol), est in highway_estimates(rows).items():
            blocks.append((f"{Path(scen).stem}_{direction}_{mode}_{protocol}_v{v:g}", est, highway_metrics()))
        failed = [r for r in rows if r.get("status") == "failed"]
        if failed:
            lines += [f"Failed episodes at V_d {v:g}: {len(failed)}; first: {failed[0].get('error', '')}", ""]
    lines += ["What each metric is, where it comes from and what it can and cannot tell: docs/benchmark.md.", "",
              f"Re-render from the stored rows (no simulation): `python -m sil_sumo report {out}`", ""]
    path = out / REPORT_FILE
    safe_io.write_text(path, "\n".join(lines))
    safe_io.write_text(out / CSV_FILE, csv_lines(blocks))
    return path


def _rel(base: Path, target: Path) -> str:
    try:
        return target.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return os.path.relpath(target.resolve(), base.resolve())


def render_folder(out: str | Path, figures: bool = True) -> dict[str, Any]:
    """What ``report DIR`` does: a benchmark folder -> ``benchmark.md``; a suite store ->
    ``suite_report.md`` (with its benchmark table) and pass maps; an ALKS store -> the ALKS table;
    any other store -> the experiment's ``table.md`` / ``report.md``. Returns ``main`` (the file
    to print) besides ``render_report``'s fields."""
    out = Path(out)
    if (out / MANIFEST_FILE).is_file():
        cfg = config_of(BenchmarkManifest.read(out).config)   # type: ignore[union-attr]
        for v in cfg.speeds_kmh:
            if _has_rows(speed_dir(out, v)):
                render_report(speed_dir(out, v), figures=False)
        return {"main": render_benchmark(out), "rows": 0, "figures": [], "notes": [], "code": [], "warnings": []}
    store = open_store(out)
    rows = store.all_rows()
    if rows and all(str(r.get("scenario", "")).startswith(SUITE + "/") for r in rows):
        path = render_suite_report(out, rows, families(), figures=figures, benchmark=suite_section(rows))
        return {"main": path, "rows": len(rows), "figures": [], "notes": [], "code": [], "warnings": []}
    if rows and all(is_alks_row(r) for r in rows):
        table, _ = render_alks_store(out, rows)
        return {"main": table, "rows": len(rows), "figures": [], "notes": [], "code": [], "warnings": []}
    info = render_report(out, figures=figures)
    return {"main": out / "table.md", **info}


__all__ = ["BenchmarkConfig", "BenchmarkManifest", "BENCHMARK_POLICIES", "BENCHMARK_SPEEDS_KMH", "run_benchmark",
           "render_benchmark", "render_folder", "speed_dir", "config_of"]

