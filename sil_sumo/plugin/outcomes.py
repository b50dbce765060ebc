"""Labels from simulated outcomes on road situations the highway recordings do not have: a
signal ahead (``stop_forSignal``) and a stopped vehicle in the AV's lane (``overtake_isSafe``).

The same method as ``sil_sumo.episode.outcomes`` (states from SIL's own closed loop, forked, the
action and its alternatives run forward in SUMO, the state labelled by the outcome), on the
plug-in's studies: SIL drives the study's vehicle "ego" (``SILController``); at seeded random
steps (``RoadOutcomeParams.fork_probability``, at least ``min_spacing_s`` apart, only in the
study's situation) SUMO's state is written with ``simulation.saveState`` (full precision, RNG)
and every rollout restores it by a fresh load of the study at that state (``simulation.load``
with ``--load-state``: ``simulation.loadState`` into a grid simulation that had run on left
vehicles frozen in place, SUMO 1.28, measured) and re-applies the TraCI speed / lane-change
modes SUMO does not save; the controller's Python state is deep-copied and put back
after the rollouts, so SIL's loop continues from the forked step.

Rollouts are driven by SUMO's own car-following model (Krauss), not by SIL, so that the
alternatives differ only in the one action judged:

``signals`` (``grid_study``: a netgenerate grid, traffic lights, randomTrips traffic), states
approaching a stop line within ``signal_range_m``, moving:
  * ``go``: drive on ignoring the light (speed mode 7: safe speed to the leader, accel and decel
    limits; no red light, no right of way); recorded: the light's state for the ego's link at
    the step it passes the stop line ('r' red / red-yellow, 'y' yellow, 'g'), whether a stop at
    the comfortable signal decel was still possible when it turned yellow, collisions;
  * ``stop``: brake each step at the deceleration that stops the front bumper
    ``signal_stop_margin_m`` before the line (at most the vehicle's emergencyDecel); recorded:
    the hardest deceleration it needed, whether it still crossed, collisions (a follower).
  Label ``stop_forSignal``: going on breaks the light within the horizon (passes on red, or on a
  yellow it could have stopped for comfortably, or collides) *and* the stop is possible (never
  harder than the vehicle's decel, no collision, stops before the line).

``blocked`` (``blocked_study``: a straight 3-lane road, a vehicle standing in one lane, flows in
every lane), states with a stopped leader within ``blocked_range_m``:
  * ``lk`` (wait): keep the lane (SUMO follows and stops behind the standing car);
  * ``llc`` / ``rlc`` (pass): the lane change requested now and forced (laneChangeMode 0: SUMO
    changes regardless of the vehicles there, as the highway rollouts' forced change does).
  Label ``overtake_isSafe``: one side's pass has no collision of the ego, brakes no neighbour
  harder than ``hard_brake_mps2`` that waiting did not, brings no leader or follower within
  ``ttc_danger_s`` unless waiting came as close, and makes at least ``progress_gain_m`` more
  progress than waiting.

The hand rule's verdict on the same state: ``stop_forSignal`` = h19 (``signal_isStop``);
``overtake_isSafe`` = SIL's hand rules would pass now (h20 ``rlcBlocked_isBetter`` or h7 toward
the right, h6 toward the left, and that change not removed by a fatal or risky rule).
"""
from __future__ import annotations

import copy
import math
import random
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from sumolib import checkBinary

from sil_sumo.core.decision import LK
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.features import feature_vector
from sil_sumo.core.params import PerceptionParams
from sil_sumo.core.predicates import ALL_HEADS
from sil_sumo.episode.outcomes import FORK_SUMO_ARGS, LabelledState, Rollout, hand_labels
from sil_sumo.plugin.attach import wait_for_departure
from sil_sumo.plugin.controller import DRIVING, SILController
from sil_sumo.plugin.sensing import _SIGNAL_STATE
from sil_sumo.plugin.studies import Study, _run, _sumocfg, _write, grid_study
from sil_sumo.sim.session import import_libsumo

#: The road heads labelled here, each with the study its states come from.
ROAD_OUTCOME_HEADS: dict[str, str] = {"stop_forSignal": "signals", "overtake_isSafe": "blocked"}
#: The studies and the rollouts run from each of their states.
STUDY_ROLLOUTS: dict[str, tuple[str, ...]] = {"signals": ("go", "stop"), "blocked": ("lk", "llc", "rlc")}
#: Speed mode of the ``go`` and ``stop`` rollouts: bits 0-2 (safe speed to the leader, accel and
#: decel limits), not bit 3 (right of way) nor bit 4 (braking for a red light).
IGNORE_LIGHT_SPEED_MODE: int = 0b00111
#: SUMO's default speed mode (every check): the ``blocked`` rollouts.
SUMO_SPEED_MODE: int = 0b11111
#: laneChangeMode of the ``blocked`` rollouts: no change of SUMO's own, a TraCI request carried
#: out whatever the vehicles there (bits 8-9 = 0).
FORCED_LANE_CHANGE_MODE: int = 0


@dataclass(frozen=True)
class RoadOutcomeParams:
    """How road states are sampled and labelled (module docstring); units in the names."""

    #: Rollout horizon, s: 6 s reaches a stop line 80 m ahead at 50 km/h, and shows a pass of a
    #: standing car (a change of ~1 step in SUMO's lane model, then ~4 s of catching up).
    horizon_s: float = 6.0
    #: Chance that a step in the study's situation is forked, and the least time between forks, s.
    fork_probability: float = 0.3
    min_spacing_s: float = 1.0
    #: Signal states with a green light are forked with this fraction of the chance (a red or
    #: yellow light is what the head is about; the labels stay what they are).
    green_factor: float = 0.2
    #: A signal state: the next stop line this near (m) and the ego faster than ``moving_mps``.
    signal_range_m: float = 80.0
    moving_mps: float = 1.0
    #: A blocked state: a stopped leader (``front_isStopped``) this near, m.
    blocked_range_m: float = 120.0
    #: At most this many states per blocked run: a run is one situation (one standing car, one
    #: traffic flow), and an ego waiting behind it would otherwise fill the set from a few runs
    #: (measured: 3 of 40 runs gave 105 of 120 states). A signal run passes ~12 lights: no cap.
    blocked_states_per_run: int = 12
    #: A neighbour braking harder than this was braked hard, m/s^2 (as ``OutcomeParams``).
    hard_brake_mps2: float = 3.0
    #: A leader or follower closer than this in time to collision is a dangerous situation, s.
    ttc_danger_s: float = 1.5
    #: A pass must gain at least this much distance over waiting within the horizon, m.
    progress_gain_m: float = 5.0
    #: Neighbours watched for induced braking: vehicles this near the ego at the fork, m.
    watch_range_m: float = 100.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("horizon_s", "signal_range_m", "blocked_range_m", "hard_brake_mps2", "ttc_danger_s",
                     "watch_range_m", "blocked_states_per_run"):
            if not getattr(self, name) > 0:
                raise SilSumoError(f"RoadOutcomeParams.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.green_factor <= 1:
            raise SilSumoError(f"RoadOutcomeParams.green_factor must be in (0, 1], got {self.green_factor}")
        if not 0 < self.fork_probability <= 1:
            raise SilSumoError(f"RoadOutcomeParams.fork_probability must be in (0, 1], got {self.fork_probability}")


# ----------------------------------------------------------------------------- the blocked road
def blocked_study(folder: str | Path, seed: int = 1, step_length_s: float = 0.1,
                  veh_per_hour_per_lane: float | None = None, end_s: float = 120.0) -> Study:
    """A straight 1.2 km 3-lane road (25 m/s) built with netconvert, a car standing in one lane
    300-600 m in (its ``<stop>`` lasts the whole study), flows in every lane (seeded: lane,
    position and, unless given, 150-900 veh/h per lane), and the ego departing in the blocked
    lane at 20 s."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = random.Random(f"blocked/{seed}")
    lane = rng.randrange(3)
    pos = rng.uniform(300.0, 600.0)
    flow = veh_per_hour_per_lane if veh_per_hour_per_lane is not None else rng.uniform(150.0, 900.0)
    net = folder / "blocked.net.xml"
    if not net.is_file():
        nodes, edges = folder / "blocked.nod.xml", folder / "blocked.edg.xml"
        _write(nodes, '<nodes>\n  <node id="a" x="0" y="0"/>\n  <node id="b" x="1200" y="0"/>\n</nodes>\n')
        _write(edges, '<edges>\n  <edge id="road" from="a" to="b" numLanes="3" speed="25" width="3.5"/>\n</edges>\n')
        _run([checkBinary("netconvert"), "-n", str(nodes), "-e", str(edges), "--no-turnarounds", "true",
              "--precision", "3", "-o", str(net)])
    routes = folder / f"blocked_{seed}.rou.xml"
    flows = "\n".join(
        f'  <flow id="f{k}" type="car" route="r" begin="0" end="{end_s:g}" vehsPerHour="{flow:.0f}" '
        f'departLane="{k}" departSpeed="max"/>' for k in range(3))
    _write(routes, f"""<routes>
  <vType id="car" length="4.5" width="1.9" maxSpeed="30" speedDev="0.1" sigma="0.5"/>
  <vType id="sil_car" length="4.5" width="1.9" maxSpeed="50" color="0,200,0"/>
  <route id="r" edges="road"/>
  <vehicle id="blocker" type="car" route="r" depart="0" departLane="{lane}" departPos="{pos:.1f}" departSpeed="0">
    <stop lane="road_{lane}" endPos="{pos + 4.5:.1f}" duration="{end_s * 2:g}"/>
  </vehicle>
{flows}
  <vehicle id="ego" type="sil_car" route="r" depart="20" departLane="{lane}" departSpeed="max"/>
</routes>
""")
    return Study(_sumocfg(folder, f"blocked_{seed}", net.name, [routes.name], step_length_s, seed, end_s), "ego")


def study_of(name: str, folder: Path, seed: int) -> Study:
    """The study a road head's states come from (``ROAD_OUTCOME_HEADS``), generated for ``seed``."""
    if name == "signals":
        return grid_study(folder / f"signals_{seed}", seed=seed, end_s=600.0)
    if name == "blocked":
        return blocked_study(folder / "blocked", seed=seed)
    raise SilSumoError(f"unknown road study {name!r}; expected one of {', '.join(STUDY_ROLLOUTS)}")


# ----------------------------------------------------------------------------- fork / restore
class RoadFork:
    """A saved point of a study run: SUMO's state file, every vehicle's TraCI speed / lane-change
    mode, and a deep copy of the controller's Python state (module docstring)."""

    def __init__(self, conn: Any, ctl: SILController, path: str, sumo_args: list[str]) -> None:
        self.conn, self.ctl, self.path, self.args = conn, ctl, path, list(sumo_args)
        conn.simulation.saveState(path)
        self._shared = {id(o): o for o in (conn, ctl.policy, ctl.sensor, ctl._errors)}
        self.snapshot = copy.deepcopy(ctl.__dict__, self._shared)
        self.modes = {o: (conn.vehicle.getSpeedMode(o), conn.vehicle.getLaneChangeMode(o))
                      for o in conn.vehicle.getIDList()}

    def restore(self) -> None:
        """SUMO back to the saved point: a fresh load of the study at the state (module docstring)."""
        conn = self.conn
        conn.load([*self.args, "--load-state", self.path])
        for o in conn.vehicle.getIDList():
            m = self.modes.get(o)
            if m is not None:
                conn.vehicle.setSpeedMode(o, m[0])
                conn.vehicle.setLaneChangeMode(o, m[1])

    def restore_controller(self) -> None:
        """The controller's Python state back to the saved point (SIL's loop continues)."""
        self.ctl.__dict__.update(copy.deepcopy(self.snapshot, self._shared))


# ----------------------------------------------------------------------------- rollouts
@dataclass
class _Watch:
    """What a rollout measures each step: neighbours' hardest braking, the ego's own, the
    least TTC to its leader and of its follower, collisions of the ego."""

    out: Rollout
    watched: tuple[str, ...]

    def step(self, conn: Any, ego: str) -> bool:
        """Measure one step; False once the ego is gone (collided or left)."""
        for c in conn.simulation.getCollisions():
            if ego in (c.collider, c.victim):
                self.out.collided = True
                self.out.at_fault = c.collider == ego
                self.out.collision_class = f"{c.type}:{'rear' if c.collider == ego else 'hit_by'}"
        if ego not in conn.vehicle.getIDList():
            self.out.censored = self.out.censored or ("" if self.out.collided else "left")
            return False
        v = conn.vehicle
        speed = float(v.getSpeed(ego))
        self.out.ego_min_accel_mps2 = min(self.out.ego_min_accel_mps2, float(v.getAcceleration(ego)))
        lead = v.getLeader(ego, 200.0)
        if lead and lead[0]:
            closing = speed - float(v.getSpeed(lead[0]))
            if closing > 0:
                self.out.min_front_ttc_s = min(self.out.min_front_ttc_s, max(float(lead[1]), 0.0) / closing)
        back = v.getFollower(ego, 200.0)
        if back and back[0]:
            closing = float(v.getSpeed(back[0])) - speed
            if closing > 0:
                self.out.min_back_ttc_s = min(self.out.min_back_ttc_s, max(float(back[1]), 0.0) / closing)
        present = set(v.getIDList())
        for o in self.watched:
            if o in present:
                a = float(v.getAcceleration(o))
                if a < self.out.min_accel.get(o, math.inf):
                    self.out.min_accel[o] = a
        return True


def _watched(conn: Any, ego: str, range_m: float) -> tuple[str, ...]:
    """Vehicles within ``range_m`` of the ego (Euclidean), the ego excluded."""
    x, y = conn.vehicle.getPosition(ego)
    out = []
    for o in conn.vehicle.getIDList():
        if o == ego:
            continue
        ox, oy = conn.vehicle.getPosition(o)
        if math.hypot(ox - x, oy - y) <= range_m:
            out.append(o)
    return tuple(out)


def _link_state(conn: Any, tls: str, index: int) -> str:
    """The light's state for one link: 'r' (red, red-yellow), 'y' or 'g' (``_SIGNAL_STATE``)."""
    return _SIGNAL_STATE.get(conn.trafficlight.getRedYellowGreenState(tls)[index], "g")


def run_road_rollout(conn: Any, ego: str, action: str, p: RoadOutcomeParams, pe: PerceptionParams
                     ) -> Rollout:
    """Drive the restored simulation ``horizon_s`` with ``action`` (module docstring)."""
    out = Rollout(action)
    dt = float(conn.simulation.getDeltaT())
    n = max(1, round(p.horizon_s / dt))
    v = conn.vehicle
    watch = _Watch(out, _watched(conn, ego, p.watch_range_m))
    d0 = float(v.getDistance(ego))
    tls0 = v.getNextTLS(ego)[:1]
    emergency = float(v.getEmergencyDecel(ego))
    if action in ("go", "stop"):
        v.setSpeedMode(ego, IGNORE_LIGHT_SPEED_MODE)
        v.setSpeed(ego, -1)
    else:
        v.setSpeedMode(ego, SUMO_SPEED_MODE)
        v.setLaneChangeMode(ego, FORCED_LANE_CHANGE_MODE)
        v.setSpeed(ego, -1)
        if action in ("llc", "rlc"):
            v.changeLane(ego, int(v.getLaneIndex(ego)) + (1 if action == "llc" else -1), p.horizon_s)
    if tls0:
        out.signal_state = _SIGNAL_STATE.get(tls0[0][3], "g")
    for i in range(n):
        if action == "stop" and tls0 and not out.signal_crossed:
            nxt = v.getNextTLS(ego)[:1]
            if nxt and nxt[0][0] == tls0[0][0]:
                speed = float(v.getSpeed(ego))
                room = float(nxt[0][2]) - pe.signal_stop_margin_m
                need = speed * speed / (2.0 * room) if room > 0.0 else math.inf
                out.ego_decel_needed_mps2 = max(out.ego_decel_needed_mps2, min(need, 1e3))
                v.setSpeed(ego, max(speed - min(need, emergency) * dt, 0.0))
        if action == "go" and tls0 and not out.signal_crossed and out.stoppable_at_yellow is None:
            nxt = v.getNextTLS(ego)[:1]
            if nxt and nxt[0][0] == tls0[0][0] and _SIGNAL_STATE.get(nxt[0][3], "g") == "y":
                speed = float(v.getSpeed(ego))
                room = float(nxt[0][2]) - pe.signal_stop_margin_m
                out.stoppable_at_yellow = room > 0.0 and speed * speed / (2.0 * room) <= pe.signal_decel_mps2
        conn.simulationStep()
        out.steps = i + 1
        alive = watch.step(conn, ego)
        if tls0 and not out.signal_crossed:
            nxt = v.getNextTLS(ego)[:1] if alive else []
            if not nxt or nxt[0][0] != tls0[0][0] or nxt[0][2] > tls0[0][2] + 1.0:
                if alive:   # passed the stop line in this step: the light's state as it did
                    out.signal_crossed = _link_state(conn, tls0[0][0], int(tls0[0][1]))
        if not alive:
            break
        out.progress_m = float(v.getDistance(ego)) - d0
    return out


def signal_label(ro: dict[str, Rollout], decel_mps2: float) -> bool:
    """``stop_forSignal`` from the ``go`` and ``stop`` rollouts (module docstring)."""
    go, stop = ro["go"], ro["stop"]
    breaks = go.collided or go.signal_crossed == "r" or (go.signal_crossed == "y" and bool(go.stoppable_at_yellow))
    can_stop = not stop.collided and not stop.signal_crossed and stop.ego_decel_needed_mps2 <= decel_mps2 + 1e-9
    return bool(breaks and can_stop)


def pass_safe(ro: dict[str, Rollout], side: str, valid: bool, p: RoadOutcomeParams) -> bool:
    """Whether passing on ``side`` ('llc' or 'rlc') is safe and worth it (module docstring)."""
    if not valid:
        return False
    r, base = ro[side], ro["lk"]
    induced = any(a <= -p.hard_brake_mps2 and base.min_accel.get(o, 0.0) > -p.hard_brake_mps2
                  for o, a in r.min_accel.items())
    close = (r.min_front_ttc_s < p.ttc_danger_s and r.min_front_ttc_s < base.min_front_ttc_s) or \
        (r.min_back_ttc_s < p.ttc_danger_s and r.min_back_ttc_s < base.min_back_ttc_s)
    return not r.collided and not r.censored and not induced and not close and \
        r.progress_m - base.progress_m >= p.progress_gain_m


def road_hand_labels(truth: dict[str, bool]) -> dict[str, bool]:
    """The hand rule base's verdict on the road heads (module docstring), beside h1-h18's."""
    h = hand_labels(truth)
    passes = ((truth["rlcBlocked_isBetter"] or truth["rlc_isBetter"]) and h["rlc_isSafe"]) or \
        (truth["llc_isBetter"] and h["llc_isSafe"])
    return {"stop_forSignal": truth["signal_isStop"], "overtake_isSafe": bool(passes)}


# ----------------------------------------------------------------------------- sampling
@dataclass
class RoadSampler:
    """Forked, labelled states of one road study (``signals`` or ``blocked``), SIL driving."""

    study: str
    params: RoadOutcomeParams = RoadOutcomeParams()
    perception: PerceptionParams = PerceptionParams()
    #: Seconds spent per part: 'episodes' (SIL's loop), 'fork', 'restore', 'rollouts', 'study'.
    timing: dict[str, float] = field(default_factory=lambda: {"study": 0.0, "episodes": 0.0, "fork": 0.0,
                                                              "restore": 0.0, "rollouts": 0.0})
    #: How the last study run ended: the ego's status and the time, s.
    end_status: str = ""

    def __post_init__(self) -> None:
        if self.study not in STUDY_ROLLOUTS:
            raise SilSumoError(f"unknown road study {self.study!r}; expected one of {', '.join(STUDY_ROLLOUTS)}")

    def states(self, seeds: list[int], max_states: int | None = None) -> Iterator[LabelledState]:
        """Up to ``max_states`` labelled states, one study run per seed (each generated for it)."""
        count = 0
        with tempfile.TemporaryDirectory(prefix="sil_road_") as tmp:
            for seed in seeds:
                t0 = time.perf_counter()
                st = study_of(self.study, Path(tmp), seed)
                self.timing["study"] += time.perf_counter() - t0
                for s in self._run(st, seed, Path(tmp)):
                    yield s
                    count += 1
                    if max_states is not None and count >= max_states:
                        return

    def _chance(self, step: Any) -> float:
        """The fork chance of a step: 0 outside the study's situation (module docstring)."""
        p = self.params
        perc = step.perception
        if self.study == "signals":
            if perc.signal_state == "" or perc.signal_distance_m > p.signal_range_m or step.speed_mps <= p.moving_mps:
                return 0.0
            return p.fork_probability * (p.green_factor if perc.signal_state == "g" else 1.0)
        stopped = bool(perc["front_isStopped"]) and float(perc.gap_m[0]) <= p.blocked_range_m
        return p.fork_probability if stopped else 0.0

    def _run(self, study: Study, seed: int, tmp: Path) -> Iterator[LabelledState]:
        p = self.params
        conn = import_libsumo()
        self._args = ["-c", str(study.sumocfg), *FORK_SUMO_ARGS, "--no-step-log", "true",
                      "--no-warnings", "true", "--duration-log.disable", "true"]
        conn.start(["sumo", *self._args])
        rng = random.Random(f"{p.seed}/{self.study}/{seed}")
        state_file = str(tmp / "road_fork.xml")
        t0 = time.perf_counter()
        try:
            wait_for_departure(conn, study.vehicle_id, None)
            ctl = SILController(conn, study.vehicle_id)
            last = -math.inf
            forked = 0
            step = ctl.step()
            end = float(conn.simulation.getEndTime())
            while step.status == DRIVING and float(conn.simulation.getTime()) < end - p.horizon_s:
                if step.lane_action == LK and ctl.lane_change is None and step.time_s - last >= p.min_spacing_s \
                        and rng.random() < self._chance(step):
                    last = step.time_s
                    self.timing["episodes"] += time.perf_counter() - t0
                    yield self._label(conn, ctl, step, state_file, seed)
                    t0 = time.perf_counter()
                    forked += 1
                    if self.study == "blocked" and forked >= p.blocked_states_per_run:
                        break
                conn.simulationStep()
                step = ctl.step()
            self.end_status = f"{step.status} at t={float(conn.simulation.getTime()):g} s"
            self.timing["episodes"] += time.perf_counter() - t0
        finally:
            conn.close()

    def _label(self, conn: Any, ctl: SILController, step: Any, state_file: str, seed: int) -> LabelledState:
        p, ego = self.params, ctl.vehicle_id
        t0 = time.perf_counter()
        fork = RoadFork(conn, ctl, state_file, self._args)
        self.timing["fork"] += time.perf_counter() - t0

        def restore() -> None:
            t1 = time.perf_counter()
            fork.restore()
            self.timing["restore"] += time.perf_counter() - t1

        perc = step.perception
        preds = perc.as_dict()
        decel = float(conn.vehicle.getDecel(ego))
        ro: dict[str, Rollout] = {}
        for action in STUDY_ROLLOUTS[self.study]:
            side = {"llc": "left_isValid", "rlc": "right_isValid"}.get(action)
            if side is not None and not preds[side]:
                ro[action] = Rollout(action, censored="no lane")
                continue
            restore()
            t1 = time.perf_counter()
            ro[action] = run_road_rollout(conn, ego, action, p, self.perception)
            self.timing["rollouts"] += time.perf_counter() - t1
        restore()
        fork.restore_controller()
        truth = dict(zip(ALL_HEADS, ctl.policy.rules.evaluate(perc.predicates.tolist()), strict=True))
        if self.study == "signals":
            labels = {"stop_forSignal": signal_label(ro, decel)}
        else:
            labels = {"overtake_isSafe": pass_safe(ro, "llc", preds["left_isValid"], p)
                      or pass_safe(ro, "rlc", preds["right_isValid"], p)}
        hand = {k: v for k, v in road_hand_labels(truth).items() if k in labels}
        return LabelledState(self.study, "plugin", "", seed, 0, step.time_s, preds,
                             feature_vector(perc, step.speed_mps), hand, ro, labels,
                             perc.describe() + f" | decel {decel:g} m/s^2"
                             + (f" | signal {perc.signal_state} in {perc.signal_distance_m:.1f} m"
                                if perc.signal_state else ""))

