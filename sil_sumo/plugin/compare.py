"""SIL against SUMO's own model for the same vehicles of a study.

``run_study`` runs a ``.sumocfg`` once with SUMO's models and once with ``SILFleet`` driving
the selected vehicles (same seed, same options), each with SUMO's message log, and returns
per-vehicle measurements of both runs: travel time, SUMO's emergency-braking / red-light
emergency-stop / teleport / collision warnings (``sumo_log``), and for SIL the speed stdev on
free road (no leader within the radar range, catch-up phase, the same allowed speed for at
least ``FREE_SETTLE_S`` before the sample, from the first sample within ``FREE_REACHED_MPS`` of
that speed on). ``compare`` reduces the two runs to the criteria.
"""
from __future__ import annotations

import math
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.sumo_log import LOG_OPTIONS, read_message_log
from sil_sumo.sim.session import import_libsumo

__all__ = ["VehicleRun", "StudyRun", "run_study", "compare", "FREE_SETTLE_S"]

#: A free-road speed sample counts once the allowed speed and the catch-up phase held this
#: long (the approach to a new limit is not an oscillation), s.
FREE_SETTLE_S = 10.0
#: ... and the vehicle has come this close to its desired speed (allowed speed), m/s.
FREE_REACHED_MPS = 0.5


@dataclass
class VehicleRun:
    """One vehicle in one run."""

    depart_s: float = math.nan
    arrive_s: float = math.nan
    counts: dict[str, int] = field(default_factory=dict)
    #: Speeds of each stretch of free road (one list per stretch: the same allowed speed,
    #: catch-up, no leader, after FREE_SETTLE_S), m/s.
    free_runs: list[list[float]] = field(default_factory=list)

    @property
    def travel_s(self) -> float:
        return self.arrive_s - self.depart_s


@dataclass
class StudyRun:
    """Every selected vehicle of one run, and the wall time per step (s)."""

    vehicles: dict[str, VehicleRun]
    steps: int
    wall_s: float
    teleported: set[str] = field(default_factory=set)
    #: SIL-driven vehicle-steps (0 for SUMO's run).
    sil_vehicle_steps: int = 0


def run_study(sumocfg: str | Path, selection: FleetSelection, sil: bool, extra: list[str] | None = None,
              until_s: float = 3600.0, chosen: set[str] | None = None) -> StudyRun:
    """Run ``sumocfg`` (libsumo) until ``until_s`` or nothing is left; SIL drives the
    ``selection`` when ``sil``, else SUMO's models drive everybody and the vehicles the
    selection would choose (or ``chosen``) are measured."""
    conn = import_libsumo()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "messages.log"
        conn.start(["sumo", "-c", str(sumocfg), "--no-step-log", "true", "--duration-log.disable", "true",
                    *LOG_OPTIONS(log), *(extra or [])])
        try:
            fleet = SILFleet(conn, selection) if sil else None
            runs: dict[str, VehicleRun] = {}
            settle: dict[str, tuple[float, float]] = {}
            teleported: set[str] = set()
            steps = 0
            driven = 0
            t0 = time.process_time()
            sim = conn.simulation
            while sim.getMinExpectedNumber() > 0 and sim.getTime() < until_s:
                conn.simulationStep()
                steps += 1
                now = float(sim.getTime())
                for vid in sim.getDepartedIDList():
                    if chosen is not None and vid in chosen or \
                            chosen is None and selection.chosen(vid, conn.vehicle.getTypeID(vid)):
                        runs[vid] = VehicleRun(depart_s=now)
                for vid in sim.getArrivedIDList():
                    if vid in runs:
                        runs[vid].arrive_s = now
                teleported.update(v for v in sim.getStartingTeleportIDList() if v in runs)
                if fleet is None:
                    continue
                done = fleet.step()
                driven += len(done)
                for st in done:
                    if st.terminal or st.decision is None or st.vehicle_id not in runs:
                        continue
                    p = st.perception
                    free = st.decision.phase == "catch-up" and not p.present[0] and \
                        not st.decision.explanation.limit and st.lane_action == "LK"
                    key = (round(st.allowed_speed_mps, 3), 0.0)
                    since = settle.get(st.vehicle_id)
                    runs_of = runs[st.vehicle_id].free_runs
                    if not free or since is None or since[0] != key[0]:
                        settle[st.vehicle_id] = (key[0], now)
                        if runs_of and runs_of[-1]:
                            runs_of.append([])
                    elif now - since[1] >= FREE_SETTLE_S and (
                            runs_of and runs_of[-1] or abs(st.speed_mps - key[0]) < FREE_REACHED_MPS):
                        # A stretch starts once the vehicle has reached its desired speed there
                        # (a long acceleration to it is not an oscillation).
                        if not runs_of:
                            runs_of.append([])
                        runs_of[-1].append(st.speed_mps)
            wall = time.process_time() - t0
        finally:
            conn.close()
        counts = read_message_log(log)
    for vid, r in runs.items():
        r.counts = counts.of(vid)
    return StudyRun(runs, steps, wall, teleported, driven)


def compare(sumo: StudyRun, sil: StudyRun) -> dict[str, Any]:
    """The acceptance criteria of SIL against SUMO's model over the vehicles both runs saw
    arrive (travel time), and over every measured vehicle (warnings)."""
    both = [v for v in sil.vehicles if v in sumo.vehicles]
    total = lambda run, key: sum(run.vehicles[v].counts.get(key, 0) for v in both)  # noqa: E731
    ratios = [sil.vehicles[v].travel_s / sumo.vehicles[v].travel_s for v in both
              if math.isfinite(sil.vehicles[v].travel_s) and math.isfinite(sumo.vehicles[v].travel_s)
              and sumo.vehicles[v].travel_s > 0]
    stdevs = [statistics.pstdev(run) for v in both for run in sil.vehicles[v].free_runs if len(run) >= 10]
    unfinished = [v for v in both if not math.isfinite(sil.vehicles[v].travel_s)
                  and math.isfinite(sumo.vehicles[v].travel_s)]
    return {"vehicles": len(both), "arrived_both": len(ratios),
            "sil_unfinished": len(unfinished),
            "eb_sil": total(sil, "sumo_emergency_braking"), "eb_sumo": total(sumo, "sumo_emergency_braking"),
            "red_sil": total(sil, "sumo_red_light_emergency_stops"),
            "red_sumo": total(sumo, "sumo_red_light_emergency_stops"),
            "stops_sil": total(sil, "sumo_other_emergency_stops"),
            "stops_sumo": total(sumo, "sumo_other_emergency_stops"),
            "teleports_sil": len(sil.teleported), "teleports_sumo": len(sumo.teleported),
            "collisions_sil": total(sil, "sumo_collisions"), "collisions_sumo": total(sumo, "sumo_collisions"),
            "free_stdev_max_mps": max(stdevs) if stdevs else math.nan,
            "travel_ratio_max": max(ratios) if ratios else math.nan,
            "travel_ratio_mean": statistics.fmean(ratios) if ratios else math.nan}
