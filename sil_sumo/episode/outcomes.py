"""Labels from simulated outcomes: states from the real closed loop, labelled by what
happens when an action and its alternatives are run forward in SUMO.

States. Episodes of a scenario run with the shipped SIL policy (strict protocol); at seeded random
steps (``OutcomeParams.fork_probability`` per step, at least ``min_spacing_s`` apart, after
``warmup_s``, never while a lane change is in progress, never when the horizon would reach the
treadmill's re-entry or the recording's end) the state is *forked*.

Fork. SUMO's state is written with ``simulation.saveState`` (positions at 17 decimals, RNG
included) and the episode's Python state (AV, manoeuvre, traffic, monitor, controllers, result)
is deep-copied; each rollout restores both (``simulation.loadState``), re-applies the TraCI
state that SUMO does not save (replayed vehicles' and the AV's speed / lane-change modes, the
context subscription), and drives ``horizon_s``. A restored rollout of the unchanged policy
reproduces the unforked continuation exactly (tested). Chosen over a fresh load at the state
because the episode's Python state is not a SUMO state: reaching step k by a fresh load means
re-running the k steps (measured: ``fork_cost`` in the info).

Rollouts per state (the AV's other controls stay SIL's):
  * ``lk``: lane keeping (SIL's longitudinal control, its brake rule included) - the baseline;
  * ``llc`` / ``rlc``: the lane change begun now and held to completion (no abort);
  * ``nobrake``: lane keeping, never decelerating harder than ``nobrake_decel_mps2``.
Outcomes per rollout: the collision of record (the oriented-box monitor; class, at fault), the
hardest deceleration of every neighbour, the minimum time to collision with the leader and of
the follower in the AV's lane, the
distance made, and a pluggable judge (``extra_judge``, e.g. an RSS check) per step.

Labels (``label_state``):
  * ``llc_isSafe`` / ``rlc_isSafe``: the lane exists, and the change leads to no collision the
    AV is at fault for or that lane keeping would not have had, brakes no neighbour harder than
    ``hard_brake_mps2`` that lane keeping did not brake that hard, brings no leader or follower
    in the AV's (new) lane within ``ttc_danger_s`` of it unless lane keeping came as close (a
    surrogate of a dangerous situation) - or, with ``danger_by='rss'``, has the AV create no
    RSS-dangerous situation that lane keeping did not (ad-rss, ``rss.RSSObserver.created``) -
    and the judge (if any) finds no danger;
  * ``brake_isNeeded``: without braking the AV hits its leader (at fault) or comes within
    ``ttc_danger_s`` of it (with 'rss': creates an RSS-dangerous situation lane keeping with
    SIL's braking did not) within the horizon.
"""
from __future__ import annotations

import copy
import math
import os
import random
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from sil_sumo.core.decision import LK, LLC, RLC, Decision
from sil_sumo.core.features import feature_vector
from sil_sumo.core.names import EndReason
from sil_sumo.core.params import RSSParams
from sil_sumo.core.predicates import ALL_HEADS, SECTORS
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, World
from sil_sumo.episode.protocol import protocol_scenario
from sil_sumo.episode.rss import RSSObserver
from sil_sumo.episode.safety import SafetyFeed
from sil_sumo.policies import make_policy

_FRONT, _RIGHT, _BACK, _LEFT = (SECTORS.index(n) for n in ("front", "right", "back", "left"))
#: Ways of choosing the states forked at the full chance (``OutcomeParams.focus``).
FOCUS: tuple[str, ...] = ("near", "closing", "side")
#: What a dangerous situation is in the labels (``OutcomeParams.danger_by``).
DANGER_BY: tuple[str, ...] = ("ttc", "rss")
#: Rollouts run from every forked state.
ROLLOUTS: tuple[str, ...] = ("lk", "llc", "rlc", "nobrake")
#: Heads labelled from the rollouts.
OUTCOME_HEADS: tuple[str, ...] = ("llc_isSafe", "rlc_isSafe", "brake_isNeeded")
#: SUMO options that make a saved state restore exactly (positions at full precision, RNG).
FORK_SUMO_ARGS: tuple[str, ...] = ("--save-state.precision", "17", "--save-state.rng")


@dataclass(frozen=True)
class OutcomeParams:
    """How states are sampled and labelled (module docstring)."""

    #: Rollout horizon, s (a lane change takes ~2.5 s; its consequences show within ~1.5 s more).
    horizon_s: float = 4.0
    #: Chance that a step is forked (seeded per episode), and the least time between forks, s.
    fork_probability: float = 0.01
    #: States with no vehicle within ``focus_range_m`` in any sector are forked with this
    #: fraction of the chance (an empty road teaches little; the labels stay what they are,
    #: only the mix of states changes).
    focus_factor: float = 0.25
    focus_range_m: float = 40.0
    #: Which states are 'in focus': 'near' (a vehicle within ``focus_range_m`` in any sector) or
    #: 'closing' (the AV closes on its leader: front TTC below ``focus_ttc_s``; for the brake
    #: head, whose positives are rare in SIL's own closed loop) or 'side' (a vehicle alongside,
    #: left or right, or a follower in the AV's lane closing within ``focus_range_m``: the
    #: states where a change is a side swipe and where lane keeping is pressed, which SIL's
    #: own loop rarely enters; for the lane-change heads).
    focus: str = "near"
    focus_ttc_s: float = 8.0
    min_spacing_s: float = 1.0
    #: No fork in the first seconds of an episode (the AV is still reaching its speed), s.
    warmup_s: float = 2.0
    #: A neighbour braking harder than this was braked hard (3 m/s^2: 'harsh' in SSAM practice), m/s^2.
    hard_brake_mps2: float = 3.0
    #: 'Without braking': the AV's acceleration is kept above minus this, m/s^2 (engine drag).
    nobrake_decel_mps2: float = 0.5
    #: Time to collision with the leader below which the situation is dangerous, s.
    ttc_danger_s: float = 1.5
    #: What makes a situation dangerous in the labels: 'ttc' (a time to collision below
    #: ``ttc_danger_s``, the surrogate) or 'rss' (ad-rss, ``sil_sumo.episode.rss``: the rollout
    #: has the AV create an RSS-dangerous situation, a safe pair made dangerous by the AV's own
    #: action, that lane keeping did not create).
    danger_by: str = "ttc"
    #: Distance kept from the treadmill's re-entry point beyond the horizon's reach, m.
    wrap_margin_m: float = 20.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.focus not in FOCUS:
            raise ValueError(f"OutcomeParams.focus must be one of {', '.join(FOCUS)}, got {self.focus!r}")
        if self.danger_by not in DANGER_BY:
            raise ValueError(f"OutcomeParams.danger_by must be one of {', '.join(DANGER_BY)}, got {self.danger_by!r}")


@dataclass
class Rollout:
    """What happened in one rollout (module docstring)."""

    action: str
    steps: int = 0
    collided: bool = False
    at_fault: bool = False
    collision_class: str = ""
    #: Hardest deceleration per neighbour id seen during the rollout (most negative a), m/s^2.
    min_accel: dict[str, float] = field(default_factory=dict)
    min_front_ttc_s: float = math.inf
    #: Least time to collision of the vehicle behind in the AV's lane (closing only), s.
    min_back_ttc_s: float = math.inf
    progress_m: float = 0.0
    #: The pluggable judge's verdict: True = a dangerous situation was found (None = no judge).
    danger: bool | None = None
    #: RSS-dangerous situations the AV created during the rollout (None: RSS not judged).
    rss_created: int | None = None
    censored: str = ""
    #: Road rollouts (``sil_sumo.plugin.outcomes``): the light's state for the AV's link at the
    #: fork and as it passed the stop line ('r', 'y', 'g'; '' = none / not passed), whether a
    #: comfortable signal stop was still possible when it turned yellow (None: it did not), the
    #: hardest deceleration the stop needed and the AV's own hardest, m/s^2.
    signal_state: str = ""
    signal_crossed: str = ""
    stoppable_at_yellow: bool | None = None
    ego_decel_needed_mps2: float = 0.0
    ego_min_accel_mps2: float = 0.0


@dataclass
class LabelledState:
    """One forked state: where, what the AV perceived, the rollouts and the labels."""

    scenario: str
    mode: str
    direction: str
    seed: int
    episode: int
    time_s: float
    predicates: dict[str, bool]
    features: list[float]
    hand: dict[str, bool]
    rollouts: dict[str, Rollout]
    labels: dict[str, bool]
    neighbours: str

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["rollouts"] = {k: asdict(v) for k, v in self.rollouts.items()}
        for r in d["rollouts"].values():
            for k in ("min_front_ttc_s", "min_back_ttc_s"):
                r[k] = None if math.isinf(r[k]) else r[k]
        return d


# ----------------------------------------------------------------------------- fork / restore
def _shared(ep: Episode) -> dict[int, Any]:
    """Objects a snapshot must share, not copy: SUMO, the world, the read-only traffic data."""
    keep: list[Any] = [ep.conn, ep.world, ep.policy, ep.road, ep.sc, ep.on_step]
    data = getattr(ep.world, "traffic_data", None)
    if data is not None:   # a recording's episode (a suite case has no world)
        keep.extend([data, data.schedule, ep.world.carriageways])
        keep.extend(vars(data).values())
        keep.extend(vars(data.schedule).values())
    case = getattr(ep, "case", None)
    if case is not None:
        keep.append(case)
    keep.extend(v for k, v in vars(ep.traffic).items()
                if isinstance(v, np.ndarray) or k in ("data", "conn", "_rows", "_offsets"))
    return {id(o): o for o in keep}


class Fork:
    """A saved point of an episode: SUMO state file + a deep copy of the episode's Python state."""

    def __init__(self, ep: Episode, folder: str) -> None:
        self.ep = ep
        self.path = os.path.join(folder, "fork.xml")
        conn = ep.conn
        conn.simulation.saveState(self.path)
        self.snapshot = copy.deepcopy(ep.__dict__, _shared(ep))
        #: Every vehicle's TraCI speed / lane-change mode (not part of a saved state).
        self.modes = {v: (conn.vehicle.getSpeedMode(v), conn.vehicle.getLaneChangeMode(v))
                      for v in conn.vehicle.getIDList()}

    def restore(self) -> None:
        """Put SUMO and the episode back to the saved point (see the module docstring)."""
        ep = self.ep
        conn = ep.conn
        conn.simulation.loadState(self.path)
        ep.__dict__.update(copy.deepcopy(self.snapshot, _shared(ep)))
        for vid in conn.vehicle.getIDList():   # TraCI modes are not part of a saved state
            mode = self.modes.get(vid)
            if mode is not None:
                conn.vehicle.setSpeedMode(vid, mode[0])
                conn.vehicle.setLaneChangeMode(vid, mode[1])
        if ep.traffic.subscribed:   # nor is a context subscription
            ep.traffic.unsubscribed()
            ep.traffic.subscribe(conn, ep._reach)


# ----------------------------------------------------------------------------- rollouts
def _forced(decision: Decision, action: str, first: bool, p: OutcomeParams) -> Decision:
    """The decision of a rollout: ``action``'s lane behaviour, SIL's longitudinal control."""
    lane = LK
    mandatory = False
    if action in ("llc", "rlc") and first:
        lane, mandatory = (LLC if action == "llc" else RLC), True   # no cooldown: start it now
    accel = decision.accel_mps2
    if action == "nobrake":
        accel = max(accel, -p.nobrake_decel_mps2)
    return replace(decision, lane_action=lane, abort=False, mandatory=mandatory, accel_mps2=accel)


def _measure(out: Rollout, obs: Any, conn: Any) -> None:
    """One rollout step's outcomes: the leader's and follower's least TTC (s), every perceived
    neighbour's hardest deceleration (m/s^2)."""
    perc = obs.perception
    if perc.present[_FRONT]:
        closing = obs.ego.speed_mps - float(perc.speed_mps[_FRONT])
        if closing > 0:
            out.min_front_ttc_s = min(out.min_front_ttc_s, max(float(perc.gap_m[_FRONT]), 0.0) / closing)
    if perc.present[_BACK]:
        closing = float(perc.speed_mps[_BACK]) - obs.ego.speed_mps
        if closing > 0:
            out.min_back_ttc_s = min(out.min_back_ttc_s, max(float(perc.gap_m[_BACK]), 0.0) / closing)
    for k in np.flatnonzero(perc.present).tolist():
        vid = perc.ids[int(perc.index[k])] if perc.ids else ""
        if not vid:
            continue
        try:
            a = float(conn.vehicle.getAcceleration(vid))
        except Exception:  # noqa: BLE001 - left the simulation
            continue
        if a < out.min_accel.get(vid, math.inf):
            out.min_accel[vid] = a


def run_rollout(ep: Episode, action: str, p: OutcomeParams,
                judge: Callable[[Episode], bool] | None = None) -> Rollout:
    """Drive the restored episode ``horizon_s`` with ``action`` (module docstring)."""
    out = Rollout(action)
    n = max(1, round(p.horizon_s / ep.dt))
    obs = ep._obs
    wraps0 = ep.wraps
    d0 = ep.distance
    policy = ep.policy
    conn = ep.conn
    if judge is not None:
        out.danger = False
    rss = None
    if p.danger_by == "rss":   # a fresh judge per rollout; the restore puts the episode's own back
        rss = RSSObserver(RSSParams())
        ep.safety = SafetyFeed([rss], ep.dt, ep.road.sign, ep.av_params.length_m, ep.av_params.width_m, rss)
        out.rss_created = 0
    for i in range(n):
        dec = _forced(policy.decide(obs.perception, obs.ego), action, i == 0, p)
        ep.act(dec)
        if ep.wraps != wraps0 or ep.end:
            out.censored = ep.end or "wrap"
            break
        obs = ep.observe()
        out.steps = i + 1
        if obs is None:
            if ep.end_reason is EndReason.COLLISION:
                col = ep.collision
                out.collided, out.at_fault = True, bool(col is not None and col.at_fault)
                out.collision_class = col.kind if col is not None else ""
            else:
                out.censored = ep.end
            break
        _measure(out, obs, conn)
        if judge is not None and judge(ep):
            out.danger = True
    if rss is not None:
        out.rss_created = rss.created
    out.progress_m = ep.distance - d0
    return out


def label_state(predicates: dict[str, bool], ro: dict[str, Rollout], p: OutcomeParams
                ) -> dict[str, bool]:
    """The outcome labels of one state (module docstring)."""
    base = ro["lk"]

    def induced(r: Rollout) -> bool:
        return any(a <= -p.hard_brake_mps2 and base.min_accel.get(v, 0.0) > -p.hard_brake_mps2
                   for v, a in r.min_accel.items())

    def close_call(r: Rollout) -> bool:
        if p.danger_by == "rss":
            return (r.rss_created or 0) > (base.rss_created or 0)
        return (r.min_front_ttc_s < p.ttc_danger_s and r.min_front_ttc_s < base.min_front_ttc_s) or \
            (r.min_back_ttc_s < p.ttc_danger_s and r.min_back_ttc_s < base.min_back_ttc_s)

    def safe(side: str) -> bool:
        if not predicates[f"{side}_isValid"]:
            return False
        r = ro[side[0] + "lc"]
        crash = r.collided and (r.at_fault or not base.collided)
        return not crash and not induced(r) and not close_call(r) and not r.danger

    nb = ro["nobrake"]
    return {"llc_isSafe": safe("left"), "rlc_isSafe": safe("right"),
            "brake_isNeeded": (nb.collided and nb.at_fault) or (
                close_call(nb) if p.danger_by == "rss" else nb.min_front_ttc_s < p.ttc_danger_s)}


def hand_labels(truth: dict[str, bool]) -> dict[str, bool]:
    """What the hand-labelled rule base (h1-h18, SIL's aggregation) says on the same state:
    a change is safe when no fatal or risky rule removes it; brake = h10."""
    llc = not (truth["llc_isFatal"] or truth["llcGap_isFatal"] or truth["llc_isRisky"]
               or truth["llcLaneEnd_isRisky"] or truth["lc_isTooLate"])
    rlc = not (truth["rlc_isFatal"] or truth["rlcGap_isFatal"] or truth["rlc_isRisky"]
               or truth["rlcLaneEnd_isRisky"] or truth["lc_isTooLate"])
    return {"llc_isSafe": llc, "rlc_isSafe": rlc, "brake_isNeeded": truth["brake"]}


# ----------------------------------------------------------------------------- sampling
@dataclass
class Sampler:
    """Forked, labelled states of one scenario and traffic mode."""

    scenario: str
    mode: str = "hybrid"
    params: OutcomeParams = OutcomeParams()
    judge: Callable[[Episode], bool] | None = None
    #: Seconds spent per part: 'episodes' (the main loop), 'fork' (save/copy), 'rollouts'.
    timing: dict[str, float] = field(default_factory=lambda: {"episodes": 0.0, "fork": 0.0,
                                                              "restore": 0.0, "rollouts": 0.0})

    def states(self, seeds: list[int], episodes: int, directions: tuple[str, ...] = ("l2r",),
               max_states: int | None = None) -> Iterator[LabelledState]:
        world = World.get(self.scenario)
        scenario = protocol_scenario(world.scenario, "strict")
        policy = make_policy("sil", scenario)
        count = 0
        with tempfile.TemporaryDirectory(prefix="sil_fork_") as tmp:
            for seed in seeds:
                for e in range(episodes):
                    for direction in directions:
                        if direction not in world.carriageways:
                            continue
                        spec = EpisodeSpec(self.scenario, direction, self.mode, "sil", seed, e)
                        for st in self._episode(Episode(world, spec, policy), tmp):
                            yield st
                            count += 1
                            if max_states is not None and count >= max_states:
                                return

    def states_of(self, episodes: Iterable[Episode], max_states: int | None = None) -> Iterator[LabelledState]:
        """Forked, labelled states of the given (not yet started) SIL episodes, e.g. suite cases."""
        count = 0
        with tempfile.TemporaryDirectory(prefix="sil_fork_") as tmp:
            for ep in episodes:
                for st in self._episode(ep, tmp):
                    yield st
                    count += 1
                    if max_states is not None and count >= max_states:
                        return

    def _episode(self, ep: Episode, tmp: str) -> Iterator[LabelledState]:
        p = self.params
        spec = ep.spec
        policy = ep.policy
        # a str seed is hashed with SHA-512 (stable across processes; hash() of a str is not)
        rng = random.Random(f"{p.seed}/{spec.scenario}/{spec.seed}/{spec.episode}/{spec.direction}/{spec.mode}")
        ep.sumo_extra = FORK_SUMO_ARGS
        t0 = time.perf_counter()
        obs = ep.start()
        last = -math.inf
        n_h = round(p.horizon_s / ep.dt)
        while obs is not None:
            t = obs.time_s
            if (t - ep.t_start >= p.warmup_s and t - last >= p.min_spacing_s
                    and not obs.ego.changing_lanes and rng.random() < p.fork_probability * (
                        1.0 if self._in_focus(obs) else p.focus_factor)
                    and self._room(ep, n_h)):
                last = t
                self.timing["episodes"] += time.perf_counter() - t0
                yield self._label(ep, obs, tmp, spec)
                t0 = time.perf_counter()
            ep.act(policy.decide(obs.perception, obs.ego))
            obs = ep.observe()
        ep.finish()
        self.timing["episodes"] += time.perf_counter() - t0

    def _in_focus(self, obs: Any) -> bool:
        """Whether a state is forked at the full chance (``OutcomeParams.focus``)."""
        perc, p = obs.perception, self.params
        if p.focus == "closing":
            closing = obs.ego.speed_mps - float(perc.speed_mps[0])
            return bool(perc.present[0]) and closing > 0 and float(perc.gap_m[0]) < p.focus_ttc_s * closing
        if p.focus == "side":
            back = bool(perc.present[_BACK]) and float(perc.gap_m[_BACK]) < p.focus_range_m \
                and float(perc.speed_mps[_BACK]) > obs.ego.speed_mps
            return bool(perc.present[_RIGHT] or perc.present[_LEFT]) or back
        return bool((perc.present & (perc.gap_m < p.focus_range_m)).any())

    def _room(self, ep: Episode, n_h: int) -> bool:
        """The horizon reaches neither the treadmill's re-entry nor the recording's end."""
        av, sign = ep.av, ep.road.sign
        front = (av.x + sign * ep.av_params.length_m / 2) * sign
        reach = av.speed * self.params.horizon_s + 0.5 * 3.0 * self.params.horizon_s ** 2
        entry = getattr(ep, "entry", None)
        if entry is None:   # a suite case: no treadmill; the horizon must end before the track does
            room = ep.sc.episode.track_length_m - ep.distance > reach
        else:
            room = entry.wrap_front_x * sign - front > reach + self.params.wrap_margin_m
        return room and ep.traffic.has_frame(ep.k + n_h + 1)

    def _label(self, ep: Episode, obs: Any, tmp: str, spec: EpisodeSpec) -> LabelledState:
        p = self.params
        t0 = time.perf_counter()
        fork = Fork(ep, tmp)
        t1 = time.perf_counter()
        self.timing["fork"] += t1 - t0
        ro: dict[str, Rollout] = {}
        preds = obs.perception.as_dict()
        for action in ROLLOUTS:
            if action in ("llc", "rlc") and not preds["left_isValid" if action == "llc" else "right_isValid"]:
                ro[action] = Rollout(action, censored="no lane")
                continue
            t2 = time.perf_counter()
            fork.restore()
            t3 = time.perf_counter()
            ro[action] = run_rollout(ep, action, p, self.judge)
            self.timing["restore"] += t3 - t2
            self.timing["rollouts"] += time.perf_counter() - t3
        t2 = time.perf_counter()
        fork.restore()
        self.timing["restore"] += time.perf_counter() - t2
        truth = dict(zip(ALL_HEADS, ep.policy.rules.evaluate(obs.perception.predicates.tolist())))
        return LabelledState(spec.scenario, spec.mode, spec.direction, spec.seed, spec.episode,
                             obs.time_s, preds, feature_vector(obs.perception, obs.ego.speed_mps),
                             hand_labels(truth), ro, label_state(preds, ro, p),
                             obs.perception.describe())
