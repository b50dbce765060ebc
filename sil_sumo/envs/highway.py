"""``sil_sumo/HighwayReplay-v0``: the AV among recorded traffic in libsumo as a Gymnasium env.

Built on the simulation's step-wise API (``sil_sumo.episode.episode.Episode``: start/act/observe),
so an agent here drives exactly as a policy does under ``python -m sil_sumo run``.

* Observation: the DNNIL state, ``Perception.features()`` (``FEATURE_NAMES``, 17 float32 in
  [-1, 1]: normalised ds/dy of the 8 sector vehicles, then the AV's speed / 118.8 km/h).
* Action: ``Discrete(3)`` lane decision, 0 = LK, 1 = LLC, 2 = RLC (``LANE_ACTIONS``). A lane
  change is held until it completes (actions are ignored meanwhile); LLC/RLC towards a lane that
  does not exist is lane keeping. The velocity is rule-based (``paper_phase``), as in the paper.
  Each action is decided at the first of ``frames_per_action`` simulation steps (0.04 s each on
  HighD); the later ones keep the lane (a begun change continues).
* Reward (the env's own; GAIL replaces it by the discriminator's): per step the distance
  driven / (V_d · dt), i.e. 1 at the desired speed 110 km/h; ``collision_penalty`` is added
  (negative) on a collision or leaving the road.
* Termination: collision, off-road, or the track length L reached (``terminated``); the time
  limit, end of the recording or no free re-entry gap end it as ``truncated``.
* Seeding: ``reset(seed=s)`` starts episode 0 of seed s; each further ``reset()`` the next
  episode (start time, lane and speed drawn as in ``run``, from (seed, episode, direction)).
"""
from __future__ import annotations

import math
import operator
import weakref
from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sil_sumo.core.decision import LANE_ACTIONS, Decision, EgoState, Policy
from sil_sumo.core.errors import NoEntryGapError
from sil_sumo.core.names import FAILURE_ENDS, TRAFFIC_MODES, EndReason
from sil_sumo.core.perception import FEATURE_NAMES, FeatureScale, Perception
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, Observation, World
from sil_sumo.metrics import EpisodeResult
from sil_sumo.policies.reference import paper_phase, phase_decision

#: Ends that terminate a gym episode (else it is truncated); the failures are penalised.
TERMINAL_ENDS = FAILURE_ENDS | {EndReason.TRACK_LENGTH}


@dataclass(frozen=True)
class HighwayReplayConfig:
    """What the env runs: scenario, traffic mode, direction, seed, reward and action timing."""

    #: Scenario name (scenarios/NAME.toml or highd_NN) or a .toml path.
    scenario: str = "highd_25"
    #: Traffic mode: 'replay', 'reactive' or 'hybrid'.
    mode: str = "replay"
    #: Driving direction: 'l2r' or 'r2l'.
    direction: str = "l2r"
    #: Seed used when ``reset`` is called without one.
    seed: int = 0
    #: Real dataset folder ('' = $SIL_SUMO_DATA, else the synthetic stand-in).
    data_dir: str = ""
    #: Simulation steps per action (1 = decide every 0.04 s on HighD, as the policies do).
    frames_per_action: int = 1
    #: Reward added on a collision or leaving the road (negative).
    collision_penalty: float = -50.0


class _External(Policy):
    """Placeholder policy for ``Episode``: the env's caller decides (never asked to decide)."""

    name = "gym"

    def decide(self, perception: Perception, ego: EgoState) -> Decision:  # pragma: no cover - never asked
        raise RuntimeError("HighwayReplay-v0: decisions come from env.step(action)")


#: Seeds accepted by ``reset(seed=...)`` and the config: SUMO's --seed is a signed 32-bit integer.
SEED_RANGE: tuple[int, int] = (0, 2**31 - 1)


def _check_seed(seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not SEED_RANGE[0] <= seed <= SEED_RANGE[1]:
        raise ValueError(f"seed must be an integer in [{SEED_RANGE[0]}, {SEED_RANGE[1]}], not {seed!r}")


class HighwayReplayEnv(gym.Env):
    """The AV among recorded traffic as a Gymnasium env (observation, action, reward: module docstring).

    Args (or one ``config``, which wins): ``scenario`` (name or .toml path), ``mode`` ('replay',
    'reactive', 'hybrid'), ``direction`` ('l2r', 'r2l'), ``seed`` (for ``reset()`` without one),
    ``data_dir`` (real data; '' = synthetic), ``frames_per_action`` (simulation steps per
    decision, >= 1), ``collision_penalty`` (reward on a collision or leaving the road, finite).
    A bad value is a ``ValueError`` naming it. One live env per process (libsumo).
    """

    metadata = {"render_modes": []}
    #: The live env of this process (reset and not closed; a weak reference, None when there is
    #: none): libsumo runs one simulation per process, so a second live env is refused.
    _live: Callable[[], "HighwayReplayEnv | None"] | None = None

    def __init__(self, scenario: str = "highd_25", mode: str = "replay", direction: str = "l2r",
                 seed: int = 0, data_dir: str = "", frames_per_action: int = 1,
                 collision_penalty: float = -50.0, config: HighwayReplayConfig | None = None) -> None:
        self.config = config or HighwayReplayConfig(scenario, mode, direction, seed, data_dir,
                                                    frames_per_action, collision_penalty)
        c = self.config
        if c.direction not in ("l2r", "r2l"):
            raise ValueError(f"direction must be 'l2r' or 'r2l', not {c.direction!r}")
        if c.mode not in TRAFFIC_MODES:
            raise ValueError(f"mode must be replay, reactive or hybrid, not {c.mode!r}")
        if isinstance(c.frames_per_action, bool) or not isinstance(c.frames_per_action, (int, np.integer)) \
                or c.frames_per_action < 1:
            raise ValueError(f"frames_per_action must be an integer >= 1, not {c.frames_per_action!r}")
        if not (isinstance(c.collision_penalty, (int, float, np.number)) and math.isfinite(c.collision_penalty)):
            raise ValueError(f"collision_penalty must be a finite number, not {c.collision_penalty!r}")
        _check_seed(c.seed)
        self.world = World.get(c.scenario, c.data_dir)
        sc = self.world.scenario
        self.scale = FeatureScale()
        n = len(FEATURE_NAMES)
        low = np.full(n, -1.0, dtype=np.float32)
        low[-1] = 0.0
        self.observation_space = spaces.Box(low=low, high=np.ones(n, dtype=np.float32), dtype=np.float32)
        self.action_space = spaces.Discrete(len(LANE_ACTIONS))
        self._pp, self._lon = sc.perception, sc.longitudinal
        self._v_ref = sc.longitudinal.desired_speed_mps * self.world.step_length_s
        self._seed = int(c.seed)
        self._episode_index = -1
        self._episode: Episode | None = None
        self._obs: Observation | None = None
        self._last = np.zeros(n, dtype=np.float32)
        self.last_result: EpisodeResult | None = None

    def _claim(self) -> None:
        """Become this process's live env (from the first reset until close); another live env is
        refused: libsumo runs one simulation per process, and two envs would silently share it."""
        live = HighwayReplayEnv._live() if HighwayReplayEnv._live is not None else None
        if live is not None and live is not self:
            raise RuntimeError("HighwayReplay-v0: another env is live in this process; libsumo runs one "
                               "simulation per process, so two envs would silently share it. close() the "
                               "other first, or run one env per process: gymnasium.vector.AsyncVectorEnv "
                               "(subprocess vector env); SUMO through traci (a server per connection) "
                               "is the other way to several simulations")
        HighwayReplayEnv._live = weakref.ref(self)

    def _features(self, obs: Observation) -> np.ndarray:
        return obs.perception.features(self.scale)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            _check_seed(seed)
        self._claim()
        super().reset(seed=seed)
        if seed is not None:
            self._seed, self._episode_index = int(seed), 0
        else:
            self._episode_index += 1
        c = self.config
        # A start may find its recorded window ending early (data_end at once): draw the next one.
        for _ in range(20):
            spec = EpisodeSpec(scenario=c.scenario, direction=c.direction, mode=c.mode, policy="gym",
                               seed=self._seed, episode=self._episode_index, data_dir=c.data_dir)
            self._episode = Episode(self.world, spec, _External())
            try:
                self._obs = self._episode.start()
            except NoEntryGapError:   # no free entry gap at the drawn start: next episode
                self._obs = None
            else:
                if self._obs is None:
                    self._episode.finish()
            if self._obs is not None:
                break
            self._episode_index += 1
        else:
            raise RuntimeError("HighwayReplay-v0: 20 consecutive episodes could not start or ended "
                               "at their first step")
        self._last = self._features(self._obs)
        self.last_result = None
        return self._last.copy(), {"episode": self._episode_index, "seed": self._seed,
                                   "time_s": self._obs.time_s}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._episode is None or self._obs is None:
            raise RuntimeError("HighwayReplay-v0: call reset() before step() (and after an episode ends)")
        try:
            a = operator.index(action.item() if isinstance(action, np.ndarray) and action.ndim == 0 else action)
        except TypeError:
            raise ValueError(f"action {action!r} not in Discrete(3): an integer 0, 1 or 2") from None
        if isinstance(action, bool) or not 0 <= a < len(LANE_ACTIONS):
            raise ValueError(f"action {action!r} not in Discrete(3)")
        ep = self._episode
        reward = 0.0
        info: dict[str, Any] = {}
        for _ in range(self.config.frames_per_action):
            obs = self._obs
            phase = paper_phase(obs.perception, self._pp)
            ep.act(phase_decision(LANE_ACTIONS[a], phase, obs.perception, obs.ego, self._lon))
            reward += ep.av.speed * ep.dt / self._v_ref
            self._obs = ep.observe()
            if self._obs is None:
                break
            a = 0  # the decision is taken at the first frame; later frames keep (a begun change is held)
        if self._obs is None:
            end = ep.end
            res = ep.finish()
            self.last_result = res
            if end in FAILURE_ENDS:
                reward += self.config.collision_penalty
            info.update(end_reason=end, result=res.row())
            terminated, truncated = end in TERMINAL_ENDS, end not in TERMINAL_ENDS
            self._episode = None
            return self._last.copy(), float(reward), terminated, truncated, info
        self._last = self._features(self._obs)
        ego = self._obs.ego
        info.update(time_s=self._obs.time_s, lane=ego.lane_index, target_lane=ego.target_lane,
                    changing_lanes=ego.changing_lanes)
        return self._last.copy(), float(reward), False, False, info

    def close(self) -> None:
        """Close this process's SUMO session (the next env or episode starts a new one)."""
        if HighwayReplayEnv._live is not None and HighwayReplayEnv._live() is self:
            HighwayReplayEnv._live = None
        session = getattr(self.world, "session", None)
        if session is not None:
            session.close()
            self.world.session = None
        self._episode = None


__all__ = ["HighwayReplayEnv", "HighwayReplayConfig"]
