"""``stats SCENARIO|DIR [--json]``: traffic statistics of a converted scenario (real or synthetic).

SCENARIO is a scenario name or ``.toml`` path (converted first if needed, from ``--data-dir`` /
``SIL_SUMO_DATA`` or the synthetic stand-in); DIR is a converted scenario folder holding
``tracks.parquet`` and ``meta.json``. The figures are computed by ``converters.traffic_stats``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from converters import traffic_stats
from converters.parquet import read_parquet
from sil_sumo.cache import data_dir_from, ensure_converted, read_meta
from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.scenario import SCENARIOS_DIR, load_scenario
from sil_sumo.core.schema import ScenarioFiles


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("stats", help=help_of("stats"),
                       description="Print the traffic statistics of a converted scenario, computed from its "
                                   "track table: flow per direction at the middle of the observed road, "
                                   "per-lane speed (mean, p5, p95), the share of vehicle-frames under 60 km/h, "
                                   "lane changes per vehicle, truck share, time headways at that cross-section "
                                   "and vehicles per frame.")
    p.add_argument("target", metavar="SCENARIO|DIR",
                   help="scenario name (scenarios/NAME.toml, highd_NN) or .toml path, or a converted scenario folder")
    p.add_argument("--data-dir", default=None, help="real dataset folder (else $SIL_SUMO_DATA, else synthetic)")
    p.add_argument("--json", action="store_true", help="print the statistics as JSON")
    p.set_defaults(func=cmd_stats)


def _resolve(target: str, data_dir_arg: str | None) -> Path:
    """The converted scenario folder of ``target`` (converting a named scenario if needed)."""
    path = Path(target).expanduser()
    if path.is_dir():
        for name in ("tracks.parquet", "meta.json"):
            if not (path / name).is_file():
                raise SilSumoError(f"{path}: not a converted scenario folder (no {name})")
        return path
    if path.suffix != ".toml" and not (SCENARIOS_DIR / f"{target}.toml").is_file() \
            and not target.startswith("highd_"):
        raise SilSumoError(f"{target}: neither a converted scenario folder nor a known scenario "
                           f"(scenarios: {', '.join(sorted(p.stem for p in SCENARIOS_DIR.glob('*.toml')))})")
    scenario = load_scenario(target)
    return ensure_converted(scenario, data_dir_from(data_dir_arg)).root


def cmd_stats(args: argparse.Namespace) -> int:
    """``stats``: traffic statistics of a converted scenario (flow veh/h, speeds m/s, lane changes, headways s).
    ``args``: the parsed command line; returns the exit code."""
    root = _resolve(args.target, args.data_dir)
    meta = read_meta(ScenarioFiles(root))
    # ParquetFile.read, not pq.read_table: the latter goes through pyarrow.dataset, which imports
    # pandas (0.2-0.4 s) that the statistics never use
    tracks = read_parquet(root / "tracks.parquet", columns=list(traffic_stats.COLUMNS))
    step = meta.step_length_s
    if step <= 0:
        raise SilSumoError(f"{root / 'meta.json'}: no positive step_length_s")
    stats = traffic_stats.compute(tracks, step)
    stats["scenario"] = str(root)
    stats["synthetic"] = meta.synthetic
    gen = meta.synthetic_generator
    if gen:
        stats["synthetic_generator"] = {k: gen.get(k) for k in ("generator", "version", "seed", "duration_s",
                                                                  "congestion") if k in gen}
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    tag = " (SYNTHETIC data)" if stats["synthetic"] else ""
    print(traffic_stats.format_stats(stats, title=f"{root}{tag}"))
    return 0
