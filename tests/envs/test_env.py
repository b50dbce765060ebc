"""sil_sumo/HighwayReplay-v0: Gymnasium API, seeding, termination (real libsumo episodes)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sil_sumo.envs  # noqa: F401 - registers the env
from sil_sumo.core.perception import FEATURE_NAMES
from sil_sumo.envs.highway import TERMINAL_ENDS

pytestmark = pytest.mark.e2e


def test_env_passes_the_gymnasium_checker(small_highd):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("sil_sumo/HighwayReplay-v0", scenario=str(small_highd), direction="l2r", seed=1)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        assert env.observation_space.shape == (len(FEATURE_NAMES),)
        assert env.action_space.n == 3
    finally:
        env.close()


def _rollout(env, seed: int, actions: np.ndarray, n: int) -> tuple[list, list, dict]:
    obs, _ = env.reset(seed=seed)
    seen, rewards, info = [obs], [], {}
    for k in range(n):
        obs, r, term, trunc, info = env.step(int(actions[k % len(actions)]))
        seen.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return seen, rewards, info


def test_same_seed_same_episode_and_next_reset_is_another(small_highd):
    env = gym.make("sil_sumo/HighwayReplay-v0", scenario=str(small_highd), direction="r2l")
    acts = np.random.default_rng(0).choice(3, 200, p=[0.9, 0.05, 0.05])
    try:
        a = _rollout(env, 4, acts, 200)
        b = _rollout(env, 4, acts, 200)
        assert len(a[0]) == len(b[0]) and all(np.array_equal(x, y) for x, y in zip(a[0], b[0]))
        assert a[1] == b[1]
        first, _ = env.reset(seed=4)
        second, info = env.reset()
        assert info["episode"] == 1 and not np.array_equal(first, second)
        assert all(env.observation_space.contains(o) for o in a[0])
        # Reward: distance driven / (V_d dt) per step, ~ speed / 110 km/h, positive while driving.
        assert all(0 < r < 1.5 for r in a[1][:-1])
    finally:
        env.close()


def test_episode_ends_with_terminated_or_truncated_per_reason(small_highd):
    env = gym.make("sil_sumo/HighwayReplay-v0", scenario=str(small_highd), direction="l2r",
                   frames_per_action=25)
    try:
        env.reset(seed=2)
        for _ in range(2000):
            _, r, term, trunc, info = env.step(0)
            if term or trunc:
                break
        assert term or trunc
        reason = info["end_reason"]
        assert term == (reason in TERMINAL_ENDS) and trunc == (not term)
        assert info["result"]["end_reason"] == reason and info["result"]["lane_changes"] == 0
        if reason in ("collision", "off_road"):
            assert r < 0
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0)
    finally:
        env.close()


def test_lane_change_actions_change_lanes(small_highd):
    env = gym.make("sil_sumo/HighwayReplay-v0", scenario=str(small_highd), direction="l2r")
    try:
        changed = False
        for seed in range(6):
            _, info = env.reset(seed=seed)
            lane0 = None
            for _ in range(150):
                obs, _, term, trunc, info = env.step(1)      # LLC whenever possible
                if term or trunc:
                    break
                lane0 = info["lane"] if lane0 is None else lane0
                if info["lane"] > lane0:
                    changed = True
                    break
            if changed:
                break
        assert changed, "LLC never moved the AV to a left lane in 6 episodes"
    finally:
        env.close()


def test_bad_config_is_rejected(small_highd):
    with pytest.raises(ValueError, match="direction"):
        gym.make("sil_sumo/HighwayReplay-v0", scenario=str(small_highd), direction="north")
