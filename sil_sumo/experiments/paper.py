"""The paper's experiment (§5, Table 'tabresults'): every policy on HighD L2R/R2L, SIL on NGSIM.

One ``ResultStore`` (``OUT/episodes.jsonl``) holds every episode of the experiment, so killing
and rerunning the same command completes it without redoing or duplicating episodes. The plan
is ordered mode -> seed -> cell -> episode, so a partial run holds whole seeds of every cell.
A few sample episodes per cell store per-step explanations (``explain``), condensed afterwards
into small ``OUT/steps/*.parquet`` files that the report's profile, space-time and rule figures read.
"""
from __future__ import annotations

import hashlib
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from sil_sumo.cache import data_dir_from, ensure_converted, read_meta
from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES, PAPER_POLICIES, PROTOCOLS, TRAFFIC_MODES
from sil_sumo.core.params import KMH
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.protocol import DESIRED_SPEED_INPUT, start_window_note
from sil_sumo.experiments.batch import execute
from sil_sumo.experiments.inputs import run_inputs
from sil_sumo.experiments.store import ResultStore
from sil_sumo.policies import REGISTRY
from sil_sumo.policies.registry import check_policy
from sil_sumo.policies.sil import DEFAULT_RULES, read_rules_file

#: The paper's policies (Table 'tabresults'), traffic modes and scenarios.
MANIFEST_FILE = "experiment.json"
STEPS_DIR = "steps"
RECORDS_DIR = "records"


@dataclass(frozen=True)
class PaperConfig:
    """What the experiment runs: episodes per seed and cell, seeds, policies, modes, scenarios."""

    episodes: int = 100                                  #: episodes per (seed, cell), paper: 100
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)             #: paper: different seeds (>= 5 here)
    policies: tuple[str, ...] = PAPER_POLICIES           #: run on HighD, both directions
    modes: tuple[str, ...] = TRAFFIC_MODES
    highd: str = "highd_25"                              #: HighD scenario (name or .toml path)
    ngsim: str = "ngsim_us101"                           #: NGSIM scenario; '' = none
    ngsim_policies: tuple[str, ...] = ("sil",)           #: the paper runs only SIL on NGSIM
    data_dir: str = ""                                   #: real data folder; '' = synthetic stand-in
    sample_episodes: int = 2                             #: episodes per cell (first seed) with per-step records
    train: bool = True                                   #: train a missing neural baseline first (L2R)
    #: Fewer (or more) episodes per seed for some policies, e.g. (('gail', 10),) for slow ones.
    policy_episodes: tuple[tuple[str, int], ...] = ()
    #: Evaluation protocols, each a section of the report: 'strict' (ours), 'paper' (the authors').
    protocols: tuple[str, ...] = ("strict",)
    #: Paper protocol: the R2L lateral sign, 'fixed' or the authors' 'as-coded' (``PAPER_R2L_SIGNS``).
    paper_r2l_sign: str = "fixed"
    #: Judge every step with RSS (ad-rss, ``EpisodeSpec.rss``; several x the step cost).
    rss: bool = False
    #: The AV's desired speed V_d, km/h (None: each scenario's own, the paper's 110); recorded in
    #: the rows' inputs when it differs from the scenario's (``episode.protocol.spec_scenario``).
    desired_speed_kmh: float | None = None
    #: Only these travel directions of each scenario (empty: all of the scenario's).
    directions: tuple[str, ...] = ()

    def episodes_for(self, policy: str) -> int:
        """Episodes per seed and cell of ``policy``."""
        return dict(self.policy_episodes).get(policy, self.episodes)

    def cells(self) -> list[tuple[str, str, str]]:
        """(scenario, direction, policy) of every column of the table, in table order."""
        dirs = [d for d in load_scenario(self.highd).episode.directions if not self.directions or d in self.directions]
        out = [(self.highd, d, p) for d in dirs for p in self.policies]
        if self.ngsim:
            nd = [d for d in load_scenario(self.ngsim).episode.directions
                  if not self.directions or d in self.directions]
            out += [(self.ngsim, d, p) for p in self.ngsim_policies if p in self.policies for d in nd]
        return out


def scenario_label(name: str) -> str:
    """A file-name-safe label of a scenario given by name or .toml path."""
    return Path(name).stem if name.endswith(".toml") else name


def experiment_plan(cfg: PaperConfig, out: Path, policies: Sequence[str] | None = None,
                    inputs: Mapping[tuple[str, str], dict[str, Any]] | None = None,
                    checkpoints: Mapping[str, str] | None = None) -> list[EpisodeSpec]:
    """Every episode of the experiment (only ``policies`` if given), ordered mode, protocol, seed,
    cell, episode. ``inputs[(scenario, policy)]`` (``cell_inputs``) is recorded in each row;
    ``checkpoints[policy]`` (the HighD scenario's, as trained) drives a neural policy on every
    scenario (NGSIM has no checkpoint of its own)."""
    keep = set(cfg.policies if policies is None else policies)
    data_dir = str(Path(cfg.data_dir).resolve()) if cfg.data_dir else ""
    rules = read_rules_file(DEFAULT_RULES) if "sil" in keep else b""   # read once: every episode uses it
    rules_sha = hashlib.sha256(rules).hexdigest()
    specs: list[EpisodeSpec] = []
    cells = [c for c in cfg.cells() if c[2] in keep]
    for mode in cfg.modes:
        for protocol in cfg.protocols:
            for i, seed in enumerate(cfg.seeds):
                for scenario, direction, policy in cells:
                    options: tuple[tuple[str, Any], ...] = ()
                    if data_dir and policy in NEURAL_POLICIES:
                        options = (("data_dir", data_dir),)
                    if policy in NEURAL_POLICIES and (checkpoints or {}).get(policy):
                        options = tuple(sorted((*options, ("checkpoint", str((checkpoints or {})[policy])))))
                    for e in range(cfg.episodes_for(policy)):
                        explain = i == 0 and e < cfg.sample_episodes
                        rec = str((out / RECORDS_DIR / scenario_label(scenario)).resolve()) if explain else ""
                        cell_d = dict((inputs or {}).get((scenario, policy), {}))
                        if policy == "sil" and "rules_sha256" in cell_d:
                            cell_d["rules_sha256"] = rules_sha   # of the bytes the episodes use
                        cell = tuple(sorted(cell_d.items()))
                        specs.append(EpisodeSpec(scenario, direction, mode, policy, int(seed), e,
                                                 policy_options=options, data_dir=data_dir,
                                                 record_dir=rec, explain=explain, protocol=protocol,
                                                 inputs=cell, paper_r2l_sign=cfg.paper_r2l_sign,
                                                 rss=cfg.rss, rules_bytes=rules if policy == "sil" else b""))
    return specs


def cell_inputs(cfg: PaperConfig, checkpoints: Mapping[str, str]) -> dict[tuple[str, str], dict[str, Any]]:
    """What each (scenario, policy) cell's rows are made from (``batch.run_inputs``: data source
    and hash, rules or checkpoint hash, scenario file hash), so that a rerun of the experiment
    with other data, rules or checkpoints into the same store is refused, never mixed."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for scenario, _direction, policy in cfg.cells():
        if (scenario, policy) in out:
            continue
        sc = load_scenario(scenario)
        meta = read_meta(ensure_converted(sc, data_dir_from(cfg.data_dir or None), quiet=True))
        options = {"data_dir": str(Path(cfg.data_dir).resolve())} if cfg.data_dir and policy in NEURAL_POLICIES else {}
        out[(scenario, policy)] = run_inputs(sc, meta, policy, options, checkpoints.get(policy))
        if cfg.desired_speed_kmh is not None and abs(cfg.desired_speed_kmh * KMH - sc.longitudinal.desired_speed_mps) > 1e-9:
            out[(scenario, policy)][DESIRED_SPEED_INPUT] = float(cfg.desired_speed_kmh)
    return out


def scenario_sources(cfg: PaperConfig) -> dict[str, dict[str, Any]]:
    """Convert each scenario if needed (in this process, before workers start); its data source."""
    out: dict[str, dict[str, Any]] = {}
    for name in [cfg.highd] + ([cfg.ngsim] if cfg.ngsim else []):
        sc = load_scenario(name)
        files = ensure_converted(sc, data_dir_from(cfg.data_dir or None))
        meta = read_meta(files)
        out[name] = {"name": sc.name, "dataset": "ngsim" if name == cfg.ngsim else "highd",
                     "synthetic": meta.synthetic, "folder": str(files.root),
                     "directions": list(sc.episode.directions),
                     "track_length_m": sc.episode.track_length_m,
                     "duration_s": meta.duration_s}
    return out


def check_policies(cfg: PaperConfig, say: Callable[[str], None] = print,
                   checkpoints: dict[str, str] | None = None) -> tuple[list[str], dict[str, str]]:
    """Which policies can run: (available, {unavailable policy: reason}); ``checkpoints`` (if
    given) receives each neural baseline's checkpoint path.

    A neural baseline without a checkpoint is trained first on the HighD scenario's L2R traffic
    (as in the paper), unless ``cfg.train`` is False; any failure makes it unavailable, said why."""
    scenario = load_scenario(cfg.highd)
    ok: list[str] = []
    missing: dict[str, str] = {}
    checkpoints = {} if checkpoints is None else checkpoints
    for name in cfg.policies:
        if name not in REGISTRY:
            missing[name] = f"unknown policy (known: {', '.join(REGISTRY)})"
            continue
        try:
            if name in NEURAL_POLICIES:
                from sil_sumo.training.trainer import ensure_checkpoint  # lazy: torch

                if cfg.train:
                    ensure_checkpoint(name, scenario, cfg.data_dir or None)
                checkpoints[name] = str(check_policy(name, scenario, data_dir=cfg.data_dir or None).checkpoint)
            else:
                check_policy(name, scenario)
            ok.append(name)
        except (SilSumoError, ImportError, OSError, RuntimeError, ValueError) as exc:
            missing[name] = f"{type(exc).__name__}: {exc}"
            say(f"policy {name} is not available and is left out of the experiment: {missing[name]}")
    return ok, missing


@dataclass
class Manifest:
    """``OUT/experiment.json``: the config, command, sources and policies of the experiment."""

    config: dict[str, Any]
    command: str = ""
    sources: dict[str, dict[str, Any]] = field(default_factory=dict)
    unavailable: dict[str, str] = field(default_factory=dict)
    runs: list[dict[str, Any]] = field(default_factory=list)   #: one entry per invocation (wall time)
    renders: list[str] = field(default_factory=list)           #: 'report' commands run on the folder

    def write(self, out: Path) -> Path:
        path = out / MANIFEST_FILE
        safe_io.write_text(path, json.dumps(asdict(self), indent=2, sort_keys=True))
        return path

    @classmethod
    def read(cls, out: Path) -> "Manifest | None":
        path = Path(out) / MANIFEST_FILE
        if not path.is_file():
            return None
        try:
            d = json.loads(path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise SilSumoError(f"{path}: not UTF-8 text (byte {exc.start})") from None
        except json.JSONDecodeError as exc:
            raise SilSumoError(f"{path}: line {exc.lineno}: not JSON ({exc.msg})") from None
        if not isinstance(d, dict):
            raise SilSumoError(f"{path}: not a manifest (a JSON object), got {type(d).__name__}")
        kinds = {"config": dict, "command": str, "sources": dict, "unavailable": dict, "runs": list,
                 "renders": list}
        for k, t in kinds.items():
            if k in d and not isinstance(d[k], t):
                raise SilSumoError(f"{path}: field {k!r}: expected {t.__name__}, got {type(d[k]).__name__}")
        if "config" not in d:
            raise SilSumoError(f"{path}: field 'config': missing")
        return cls(**{k: d[k] for k in kinds if k in d})


def condense_records(out: Path) -> list[Path]:
    """Turn per-step explanation files (``OUT/records/SCEN/explanations/*.jsonl``) into small
    ``OUT/steps/SCEN__NAME.parquet`` tables (t, x, y, lane, speed, action, phase, fired/removed rules)."""
    made: list[Path] = []
    root = Path(out) / RECORDS_DIR
    if not root.is_dir():
        return made
    dest = Path(out) / STEPS_DIR
    for src in sorted(root.glob("*/explanations/*.jsonl")):
        scen = src.parent.parent.name
        target = dest / f"{scen}__{src.stem.rpartition('__')[2]}.parquet"   # SCEN: the records folder's label
        rows = []
        with open(src, encoding="utf-8") as f:
            for line in f:
                if not line.strip():
                    continue
                r = json.loads(line)
                d = r.get("decision") or {}
                removed = d.get("removed") or {}
                rows.append({
                    "t": r["t"], "x": r["x"], "y": r["y"], "lane": r["lane"], "target_lane": r["target_lane"],
                    "speed_mps": r["speed_mps"], "accel_mps2": r.get("accel_mps2", 0.0),
                    "lane_action": r["lane_action"], "phase": r.get("phase", ""),
                    "fired": ",".join(d.get("fired") or []),
                    "removed": ";".join(f"{a}:{v.get('rule', '')}:{v.get('as', '')}" for a, v in sorted(removed.items())),
                    "winner_rule": d.get("winner_rule") or "", "phase_rule": d.get("phase_rule") or "",
                })
        dest.mkdir(parents=True, exist_ok=True)
        with safe_io.atomic_path(target, ".parquet.tmp") as tmp:
            pd.DataFrame(rows).to_parquet(tmp, index=False)
        src.unlink()
        made.append(target)
    for d in sorted(root.glob("*/explanations")) + sorted(root.glob("*")):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    if not any(root.iterdir()):
        root.rmdir()
    return made


def run_experiment(cfg: PaperConfig, out: str | Path, workers: int = 1, backend: str = "local",
                   ray_address: str | None = None, command: str = "",
                   on_result: Callable[[Any], None] | None = None,
                   say: Callable[[str], None] = lambda m: print(m, file=sys.stderr)) -> dict[str, Any]:
    """Run (or resume) the experiment into ``out``; returns a summary (episodes run, wall time)."""
    out = Path(out)
    if cfg.episodes < 1 or any(n < 1 for _, n in cfg.policy_episodes):
        raise SilSumoError("--episodes must be >= 1")
    if not cfg.seeds:
        raise SilSumoError("--seeds must be >= 1")
    if workers < 1:
        raise SilSumoError("--workers must be >= 1")
    store = ResultStore(out)
    store.lock(command or None)
    sources = scenario_sources(cfg)
    bad = [p for p in cfg.protocols if p not in PROTOCOLS]
    if bad or not cfg.protocols:
        raise SilSumoError(f"--protocol {' '.join(bad)}: unknown (known: {', '.join(PROTOCOLS)})")
    for name, s in sources.items():
        say(f"{s['name']}: {'SYNTHETIC traffic (no real data configured)' if s['synthetic'] else 'real data ' + s['folder']}")
        for protocol in cfg.protocols:
            note = start_window_note(load_scenario(name), float(s.get("duration_s") or float("inf")), protocol)
            if note:
                say(f"note: {note}")
    checkpoints: dict[str, str] = {}
    available, missing = check_policies(cfg, say, checkpoints)
    specs = experiment_plan(cfg, out, available, cell_inputs(cfg, checkpoints), checkpoints)
    old = Manifest.read(out)
    manifest = Manifest(config=_config_dict(cfg), command=command or (old.command if old else ""),
                        sources=sources, unavailable=missing, runs=list(old.runs) if old else [],
                        renders=list(old.renders) if old else [])

    def planned(todo: list[EpisodeSpec], dropped: int) -> None:
        manifest.write(out)
        say(f"experiment: {len(specs)} episodes planned, {len(specs) - len(todo)} already done -> {store.path}")

    t0 = time.perf_counter()
    n = execute(specs, store, workers=workers, backend=backend, on_result=on_result, ray_address=ray_address,
                on_plan=planned)
    wall = time.perf_counter() - t0
    manifest.runs.append({"started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - wall)),
                          "episodes_run": n, "wall_s": round(wall, 1), "workers": workers, "backend": backend,
                          "command": command, "planned": len(specs)})
    manifest.write(out)
    condense_records(out)
    store.unlock()
    return {"planned": len(specs), "run": n, "wall_s": wall, "unavailable": missing, "store": store}


def _config_dict(cfg: PaperConfig) -> dict[str, Any]:
    d = asdict(cfg)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def config_from_dict(d: dict[str, Any]) -> PaperConfig:
    names = set(PaperConfig.__dataclass_fields__)
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in names}
    if "policy_episodes" in kw:
        kw["policy_episodes"] = tuple((str(p), int(n)) for p, n in kw["policy_episodes"])
    return PaperConfig(**kw)


__all__ = ["PaperConfig", "Manifest", "PAPER_POLICIES",
           "experiment_plan", "check_policies", "scenario_sources", "condense_records",
           "run_experiment", "config_from_dict", "scenario_label"]
