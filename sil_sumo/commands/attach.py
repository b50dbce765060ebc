"""``attach``: SIL drives one vehicle of the user's own SUMO study.

``python -m sil_sumo attach --sumocfg STUDY.sumocfg --vehicle ID [--gui] [--traci] [--until T]
[--out DIR] [--rules FILE]`` runs the configuration as it is (libsumo in-process; sumo-gui, or
with ``--traci`` the sumo binary, through traci), waits for the vehicle to depart, lets
``SILController`` drive it until it arrives or T, and writes DIR/metrics.json and
DIR/explanations.jsonl (one decision per step) and DIR/sumo_messages.log (SUMO's warnings, whose
per-vehicle counts metrics.json carries), each atomically (temporary file, then rename). With
``--vtype T`` (repeatable) and/or ``--fraction F [--seed S]`` a ``SILFleet`` drives those vehicles
and metrics.json has one entry per SIL-driven vehicle.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from sumolib import checkBinary

from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.params import KMH
from sil_sumo.plugin.attach import drive
from sil_sumo.plugin.controller import ControlStep
from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.sumo_log import LOG_OPTIONS, read_message_log
from sil_sumo.policies.sil import RuleBase
from sil_sumo.sim.session import import_libsumo

#: Options added to the user's configuration: quieter logs only, nothing that changes the run.
QUIET_OPTIONS: tuple[str, ...] = ("--no-step-log", "true", "--duration-log.disable", "true")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("attach", help=help_of("attach"),
                       description="Run STUDY.sumocfg unchanged, wait for vehicle ID to depart and let "
                                   "the SIL policy drive it (SUMO's own neighbourhood queries, lane "
                                   "changes through SUMO) until it arrives or --until; write its "
                                   "metrics and per-step explanations.")
    p.add_argument("--sumocfg", type=Path, required=True, help="the study's .sumocfg")
    p.add_argument("--vehicle", default=None, help="id of the vehicle SIL drives")
    p.add_argument("--vtype", action="append", default=None,
                   help="SIL drives every vehicle of this vType (repeatable; with --fraction: that share of them)")
    p.add_argument("--fraction", type=float, default=None,
                   help="SIL drives this share of the departing vehicles (0-1, chosen by --seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of the --fraction choice (default 0)")
    p.add_argument("--gui", action="store_true", help="run sumo-gui (through traci)")
    p.add_argument("--traci", action="store_true", help="run the sumo binary through traci instead of libsumo")
    p.add_argument("--until", type=float, default=None, help="stop at this simulation time, s")
    p.add_argument("--out", type=Path, default=Path("attach_out"), help="output folder (default attach_out)")
    p.add_argument("--rules", type=Path, default=None, help="SIL rule base (default rules/sil_rules.pl)")
    p.set_defaults(func=cmd_attach)


def _start(sumocfg: Path, gui: bool, use_traci: bool, log: Path | None = None) -> Any:
    """The running study's connection; SUMO's own load errors (printed on fd 2) are captured
    and reported in one line."""
    with tempfile.TemporaryFile(mode="w+b") as err:
        saved = os.dup(2)
        os.dup2(err.fileno(), 2)
        try:
            return _start_quiet(sumocfg, gui, use_traci, err, log)
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _start_quiet(sumocfg: Path, gui: bool, use_traci: bool, err: Any, log: Path | None = None) -> Any:
    args = ["-c", str(sumocfg), *QUIET_OPTIONS, *(LOG_OPTIONS(log) if log is not None else [])]
    if gui and sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise SilSumoError("--gui needs a display (DISPLAY is not set); run without --gui or under xvfb-run")
    try:
        if gui or use_traci:
            import traci  # lazy: traci: only sumo-gui / --traci runs use it
            label = f"sil_attach_{os.getpid()}"
            binary = checkBinary("sumo-gui" if gui else "sumo")
            traci.start([binary, *args, *(["--start", "true"] if gui else [])], label=label,
                        numRetries=20, stdout=subprocess.DEVNULL)
            return traci.getConnection(label)
        conn = import_libsumo()
        conn.start(["sumo", *args])
        return conn
    except SilSumoError:
        raise
    except Exception as exc:  # noqa: BLE001 - SUMO reports a broken study as a generic error
        err.seek(0)
        said = [ln.strip() for ln in err.read().decode("utf-8", "replace").splitlines()
                if ln.strip().startswith("Error")]
        msg = said[0] if said else (" ".join(str(exc).split()) or type(exc).__name__)
        raise SilSumoError(f"{sumocfg}: SUMO could not load the study ({msg})") from None


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def cmd_attach(args: argparse.Namespace) -> int:
    """``attach``: let SIL drive one vehicle of your own SUMO study.
    ``args``: the parsed command line; returns the exit code."""
    cfg: Path = args.sumocfg
    if args.until is not None and not (math.isfinite(args.until) and args.until >= 0):
        raise SilSumoError(f"--until must be a finite time >= 0 s, got {args.until}")
    if not cfg.is_file():
        raise SilSumoError(f"{cfg}: no such .sumocfg")
    fleet = args.vtype is not None or args.fraction is not None
    if not fleet and args.vehicle is None:
        raise SilSumoError("attach: give --vehicle ID, or --vtype / --fraction for a fleet")
    if args.fraction is not None and not 0.0 <= args.fraction <= 1.0:
        raise SilSumoError(f"attach: --fraction {args.fraction:g} is not within [0, 1]")
    rules = RuleBase.load(args.rules) if args.rules is not None else None
    out: Path = args.out
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "explanations.jsonl"
    tmp_log = log_path.with_name(log_path.name + ".tmp")
    messages = out / "sumo_messages.log"
    tmp_messages = messages.with_name(messages.name + ".tmp")
    try:
        conn = _start(cfg, args.gui, args.traci, tmp_messages)
    except BaseException:
        tmp_messages.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    try:
        with open(tmp_log, "w", encoding="utf-8") as log:
            def on_step(step: ControlStep) -> None:
                log.write(json.dumps(step.as_dict(), ensure_ascii=False) + "\n")

            try:
                if fleet:
                    sel = FleetSelection(frozenset(args.vtype or ()),
                                         1.0 if args.fraction is None else args.fraction, args.seed,
                                         frozenset([args.vehicle] if args.vehicle else []))
                    res = _drive_fleet(conn, sel, args.until, rules, on_step)
                else:
                    res = drive(conn, args.vehicle, until_s=args.until, rules=rules, on_step=on_step)
            except SilSumoError as exc:
                raise SilSumoError(f"{cfg}: {exc}") from None
    except BaseException:
        tmp_log.unlink(missing_ok=True)
        tmp_messages.unlink(missing_ok=True)
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    finally:
        try:
            conn.close()
        except Exception:  # noqa: BLE001 - already closed by SUMO
            pass
    tmp_log.replace(log_path)
    if tmp_messages.exists():
        tmp_messages.replace(messages)
    counts = read_message_log(messages)
    if fleet:
        metrics = {"sumocfg": str(cfg), "vehicles": {vid: {**r, **counts.of(vid)} for vid, r in res.items()}}
        _write_atomic(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        ends: dict[str, int] = {}
        for r in res.values():
            ends[r["end_reason"]] = ends.get(r["end_reason"], 0) + 1
        print(f"{len(res)} SIL vehicles: " + ", ".join(f"{n} {k}" for k, n in sorted(ends.items())) +
              f" -> {out}", file=sys.stdout)
        return 0
    metrics = {"sumocfg": str(cfg), **res.as_dict(), **counts.of(args.vehicle)}
    _write_atomic(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    print(f"{args.vehicle}: {res.end_reason} after {res.time_s:.1f} s, {res.distance_m / 1000:.2f} km, "
          f"{res.mean_speed_mps / KMH:.1f} km/h, {res.lane_changes} lane changes, "
          f"{len(res.collisions)} SUMO collisions, {len(res.overlaps)} overlaps -> {out}", file=sys.stdout)
    return 0


def _drive_fleet(conn: Any, sel: FleetSelection, until_s: float | None, rules: Any,
                 on_step: Any) -> dict[str, dict[str, Any]]:
    """Run the study with ``SILFleet`` driving ``sel`` until ``until_s`` or its end; per vehicle
    its end reason, time and counters."""
    fleet = SILFleet(conn, sel, rules=rules)
    sim = conn.simulation
    start: dict[str, float] = {}
    while sim.getMinExpectedNumber() > 0 and (until_s is None or sim.getTime() < until_s - 1e-9):
        conn.simulationStep()
        for st in fleet.step():
            start.setdefault(st.vehicle_id, st.time_s)
            on_step(st)
    out: dict[str, dict[str, Any]] = {}
    for vid, ctl in {**fleet.retired, **fleet.controllers}.items():
        last = fleet.finished.get(vid)
        out[vid] = {"end_reason": last.status if last else "until",
                    "depart_time_s": start.get(vid), "end_time_s": last.time_s if last else float(sim.getTime()),
                    "steps": ctl.steps, "lane_changes": ctl.lane_changes,
                    "aborted_lane_changes": ctl.aborts, "expired_lane_requests": ctl.expired,
                    "route_lane_requests": ctl.route_changes, "emergencies": ctl.emergencies}
    fleet.release()
    return out
