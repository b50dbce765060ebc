"""The plug-in's acceptance matrix and fleet cost: SIL (``SILFleet``, a seeded 15 % of the
vehicles) against SUMO's own model for the same vehicles, per study x step length x sublane.

    python benchmarks/bench_plugin_studies.py [--studies grid,spider,merge] [--steps 0.1,0.5,1.0]
        [--fraction 0.15] [--until 600] [--out results/plugin_matrix.json]

Game studies (``GAME_STUDIES``) run copies of the wheel's own configurations with the step
length set and ``--end`` = --until. Each cell runs the study twice in this process (SUMO's model, then SIL), side by side; the
wall-time ratio of the two runs and the extra time per SIL vehicle and step are reported with
the criteria of ``sil_sumo.plugin.compare.compare``. Studies: the netgenerate grid with traffic
lights (``grid_study``), a netgenerate spider with --tls.guess, the curved motorway with on-ramp
and lane drop (``merge_study``), the OSM-style motorway interchange in plain XML
(``interchange_study``: slip ramps, deceleration and acceleration lanes that end).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import sumo
from sumolib import checkBinary

from sil_sumo.plugin.compare import compare, run_study
from sil_sumo.plugin.fleet import FleetSelection
from sil_sumo.plugin.studies import _sumocfg, grid_study, interchange_study, merge_study


def spider_study(folder: Path, step_s: float, seed: int = 1, end_s: float = 600.0) -> Path:
    """netgenerate --spider (4 arms, 3 circles, 2 lanes, --tls.guess) with randomTrips demand."""
    folder.mkdir(parents=True, exist_ok=True)
    net = folder / "spider.net.xml"
    subprocess.run([checkBinary("netgenerate"), "--spider", "--spider.arm-number", "5",
                    "--spider.circle-number", "3", "--spider.space-radius", "150",
                    "--default.lanenumber", "2", "--default.speed", "13.89", "--tls.guess", "true",
                    "--no-turnarounds", "true", "--seed", str(seed), "-o", str(net)], check=True,
                   capture_output=True)
    trips = folder / "trips.xml"
    subprocess.run([sys.executable, str(Path(sumo.SUMO_HOME) / "tools" / "randomTrips.py"), "-n", str(net),
                    "-o", str(trips), "-r", str(folder / "spider.rou.xml"), "--seed", str(seed), "-b", "0",
                    "-e", str(end_s), "-p", "2.0", "--min-distance", "300", "--prefix", "t",
                    "--trip-attributes", 'departLane="best" departSpeed="max"'], check=True,
                   capture_output=True)
    return _sumocfg(folder, "spider", net.name, [trips.name], step_s, seed, end_s)


#: Studies shipped in the eclipse-sumo wheel (sumo/tools/game/): motorway interchange A10KW,
#: Ingolstadt's fkk_in (signals), the ramp merge, the signalised corridor.
GAME_STUDIES = ("A10KW", "fkk_in", "ramp", "corridor")


def game_study(folder: Path, name: str) -> Path:
    """A copy of a shipped game study (its outputs then land in ``folder``, not in the wheel)."""
    src = Path(sumo.__file__).parent / "tools" / "game"
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / name).is_dir():
        shutil.copytree(src / name, folder / name)
    for f in (f"{name}.sumocfg", "input_additional.add.xml"):
        shutil.copy(src / f, folder / f)
    return folder / f"{name}.sumocfg"


def table(rows: list[dict]) -> str:
    """The acceptance table (markdown): per cell SIL vs SUMO's model on each criterion."""
    head = ("| study | step s | sublane | vehicles | EB warnings SIL / SUMO | red-light stops SIL / SUMO "
            "| other emergency stops SIL / SUMO | teleports SIL / SUMO | collisions SIL / SUMO "
            "| free-road stdev max, m/s | travel time SIL/SUMO mean, max | SIL unfinished | CPU ratio | "
            "extra ms / SIL vehicle-step |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        out.append(f"| {r['study']} | {r['step_s']:g} | {r['sublane']} | {r['vehicles']} | "
                   f"{r['eb_sil']} / {r['eb_sumo']} | {r['red_sil']} / {r['red_sumo']} | "
                   f"{r.get('stops_sil', '-')} / {r.get('stops_sumo', '-')} | "
                   f"{r['teleports_sil']} / {r['teleports_sumo']} | {r['collisions_sil']} / {r['collisions_sumo']} | "
                   f"{r['free_stdev_max_mps']:.3f} | {r['travel_ratio_mean']:.2f}, {r['travel_ratio_max']:.2f} | "
                   f"{r['sil_unfinished']} | {r['wall_ratio']} | {r.get('extra_ms_per_sil_vehicle_step', '-')} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--studies", default="grid,spider,merge,interchange," + ",".join(GAME_STUDIES))
    ap.add_argument("--steps", default="0.1,0.5,1.0")
    ap.add_argument("--sublane", default="off,on")
    ap.add_argument("--fraction", type=float, default=0.15)
    ap.add_argument("--until", type=float, default=600.0)
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_plugin_studies"))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--table", type=Path, nargs="+", default=None,
                    help="print the markdown table of these JSON result files and exit")
    a = ap.parse_args()
    if a.table:
        print(table([r for f in a.table for r in json.loads(f.read_text())]))
        return 0
    rows = []
    for name in a.studies.split(","):
        for step in (float(x) for x in a.steps.split(",")):
            folder = a.work / f"{name}_{step:g}"
            game: list[str] = []
            if name in GAME_STUDIES:
                cfg = game_study(a.work / "game", name)
                game = ["--step-length", f"{step:g}", "--end", f"{a.until:g}"]
            elif name == "grid":
                cfg = grid_study(folder, step_length_s=step, end_s=a.until).sumocfg
            elif name == "merge":
                cfg = merge_study(folder, step_length_s=step, end_s=a.until).sumocfg
            elif name == "interchange":
                cfg = interchange_study(folder, step_length_s=step, end_s=a.until).sumocfg
            else:
                cfg = spider_study(folder, step, end_s=a.until)
            for sub in a.sublane.split(","):
                extra = game + (["--lateral-resolution", "0.3"] if sub == "on" else [])
                sel = FleetSelection(fraction=a.fraction, seed=1)
                until = a.until if game else a.until + 300
                base = run_study(cfg, sel, sil=False, extra=extra, until_s=until)
                sil = run_study(cfg, sel, sil=True, extra=extra, until_s=until)
                c = compare(base, sil)
                row = {"study": name, "step_s": step, "sublane": sub, **c,
                       "wall_sumo_s": round(base.wall_s, 3), "wall_sil_s": round(sil.wall_s, 3),
                       "wall_ratio": round(sil.wall_s / base.wall_s, 2) if base.wall_s else None,
                       "sil_vehicle_steps": sil.sil_vehicle_steps,
                       "extra_ms_per_sil_vehicle_step": round(1000.0 * (sil.wall_s - base.wall_s)
                                                              / max(sil.sil_vehicle_steps, 1), 4)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    if a.out:
        tmp = a.out.with_name(a.out.name + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1) + "\n")
        tmp.replace(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
