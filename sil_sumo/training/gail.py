"""GAIL with PPO (paper appendix, algorithm GAIL): rollouts in ``sil_sumo/HighwayReplay-v0``.

Each iteration: roll the policy out for ``steps_per_iteration`` env steps; update the
discriminator d_w(s, a) (= P(expert)) by binary cross-entropy, expert pairs vs the rollout's;
reward r_D = -log(1 - d_w(s, a)); returns and advantages by GAE(gamma, lambda); PPO clipped
surrogate with an entropy bonus over mini-batches. The policy loss uses decision steps only
(the AV not in a lane change; meanwhile the env ignores the action); the discriminator and the
reward use every step with its *effective* action, labelled like the expert pairs: during a lane
change LLC/RLC until the AV's centre crosses into the target lane, LK after. Expert pairs come
from the extracted L2R dataset, unweighted in the discriminator (reweighting them would change
the occupancy measure the policy is driven to match, i.e. ~12 % lane-change frames instead of
0.8 %); rare lane changes are handled in the actor's behaviour-cloning initialisation
(``bc_init_epochs``, class weights as in BC). Same seed -> same weights (env, torch, sampling).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from torch.nn import functional as F

from sil_sumo.core.names import FAILURE_ENDS
from sil_sumo.policies.networks import ActorCritic
from sil_sumo.training.bc import BCParams, class_weights, fit, seed_everything
from sil_sumo.training.discriminator import Discriminator


@dataclass(frozen=True)
class GAILParams:
    """GAIL + PPO hyper-parameters (alpha_w, alpha_theta, lambda, epsilon of the appendix)."""

    iterations: int = 150
    steps_per_iteration: int = 2048
    seed: int = 0
    hidden: tuple[int, ...] = (128, 128)
    policy_lr: float = 3e-4          #: alpha_theta
    disc_lr: float = 3e-4            #: alpha_w
    entropy_weight: float = 0.001    #: lambda
    clip: float = 0.2                #: epsilon
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ppo_epochs: int = 4
    minibatch_size: int = 256
    value_weight: float = 0.5
    disc_steps: int = 32             #: discriminator mini-batch steps per iteration
    class_weight_power: float = 0.5  #: class weights of the BC initialisation, as in BC
    disc_class_weight_power: float = 0.0  #: expert-sample weights in the discriminator (0 = none)
    #: Epochs of behaviour cloning of the actor on the expert pairs before GAIL (0 = from scratch).
    #: Ours, not the appendix's: with a CPU budget of minutes a random start spends most rollouts
    #: in collisions; BC initialisation is the usual remedy (e.g. Kuutti et al. 2021).
    bc_init_epochs: int = 5
    bc_init_lr: float = 1e-3
    direction: str = "l2r"
    mode: str = "replay"


@dataclass
class Rollout:
    obs: np.ndarray
    actions: np.ndarray
    logp: np.ndarray
    values: np.ndarray
    decision: np.ndarray
    done: np.ndarray
    last_value: float
    episodes: list[dict[str, Any]]
    effective: np.ndarray   #: the action in effect: the decision, or the ongoing change


def collect(env: Any, policy: ActorCritic, n_steps: int, gen: torch.Generator,
            state: dict[str, Any]) -> Rollout:
    """``n_steps`` env steps of the stochastic policy; ``state`` carries the env's current obs."""
    n = len(env.observation_space.low)
    obs = np.empty((n_steps, n), np.float32)
    acts = np.empty(n_steps, np.int64)
    logp = np.empty(n_steps, np.float32)
    vals = np.empty(n_steps, np.float32)
    dec = np.empty(n_steps, bool)
    done = np.empty(n_steps, bool)
    eff = np.empty(n_steps, np.int64)
    episodes: list[dict[str, Any]] = []
    o, changing, ongoing = state["obs"], state["changing"], state["ongoing"]
    for t in range(n_steps):
        with torch.no_grad():
            logits, v = policy(torch.as_tensor(o).reshape(1, -1))
            p = F.softmax(logits[0], -1)
            a = int(torch.multinomial(p, 1, generator=gen))
        obs[t], acts[t], logp[t], vals[t], dec[t] = o, a, float(torch.log(p[a])), float(v[0]), not changing
        eff[t] = ongoing if changing else a
        o, _, term, trunc, info = env.step(a)
        done[t] = term or trunc
        if done[t]:
            episodes.append({"end": info.get("end_reason", ""), "steps": info["result"]["steps"],
                             "distance_m": info["result"]["distance_m"]})
            o, _ = env.reset()
            changing, ongoing = False, 0
        else:
            changing = bool(info.get("changing_lanes", False))
            d = int(info.get("target_lane", 0)) - int(info.get("lane", 0))
            ongoing = 1 if d > 0 else (2 if d < 0 else 0)   # LLC / RLC until the lane is crossed
    state["obs"], state["changing"], state["ongoing"] = o, changing, ongoing
    with torch.no_grad():
        last_v = float(policy(torch.as_tensor(o).reshape(1, -1))[1][0])
    return Rollout(obs, acts, logp, vals, dec, done, last_v, episodes, eff)


def gae(rewards: np.ndarray, values: np.ndarray, done: np.ndarray, last_value: float,
        gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """(advantages, returns) by generalised advantage estimation; ``done`` cuts the bootstrap."""
    adv = np.zeros_like(rewards)
    run = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        nxt = last_value if t == len(rewards) - 1 else values[t + 1]
        nonterm = 0.0 if done[t] else 1.0
        delta = rewards[t] + gamma * nxt * nonterm - values[t]
        run = delta + gamma * lam * nonterm * run
        adv[t] = run
    return adv, adv + values


@dataclass
class GAILResult:
    policy: ActorCritic
    discriminator: Discriminator
    history: list[dict[str, float]]


def train_gail(env: Any, expert_states: np.ndarray, expert_actions: np.ndarray,
               cfg: GAILParams = GAILParams(),
               on_iteration: Callable[[int, dict[str, float]], None] | None = None) -> GAILResult:
    """Train a PPO policy against a discriminator on ``env`` (a HighwayReplay env)."""
    gen = seed_everything(cfg.seed)
    n_in = expert_states.shape[1]
    policy, disc = ActorCritic(n_in, cfg.hidden), Discriminator(n_in, cfg.hidden)
    opt_p = torch.optim.Adam(policy.parameters(), lr=cfg.policy_lr)
    opt_d = torch.optim.Adam(disc.parameters(), lr=cfg.disc_lr)
    xe = torch.as_tensor(expert_states, dtype=torch.float32)
    ae = torch.as_tensor(expert_actions, dtype=torch.int64)
    we = torch.as_tensor(class_weights(expert_actions, cfg.disc_class_weight_power), dtype=torch.float32)[ae]
    if cfg.bc_init_epochs > 0:
        bc = BCParams(epochs=cfg.bc_init_epochs, lr=cfg.bc_init_lr, seed=cfg.seed,
                      class_weight_power=cfg.class_weight_power)
        wb = torch.as_tensor(class_weights(expert_actions, cfg.class_weight_power), dtype=torch.float32)[ae]
        fit(policy.actor, "dnnil", xe, ae, wb, bc, gen)
    probe = max(1, len(xe) // 4096)  # every probe-th expert pair for the D(expert) statistic
    o, _ = env.reset(seed=cfg.seed)
    state = {"obs": o, "changing": False, "ongoing": 0}
    history: list[dict[str, float]] = []
    for it in range(cfg.iterations):
        ro = collect(env, policy, cfg.steps_per_iteration, gen, state)
        xs = torch.as_tensor(ro.obs)
        as_ = torch.as_tensor(ro.actions)
        dmask = torch.as_tensor(ro.decision)
        a_eff = torch.as_tensor(ro.effective)
        xd, ad = xs, a_eff
        # Discriminator: ascend log d(expert) + log(1 - d(policy)) (BCE, expert label 1).
        d_loss = torch.zeros(())
        for _ in range(cfg.disc_steps if len(xd) else 0):
            bi = torch.randint(0, len(xe), (cfg.minibatch_size,), generator=gen)
            bp = torch.randint(0, len(xd), (cfg.minibatch_size,), generator=gen)
            le, lp = disc.logits(xe[bi], ae[bi]), disc.logits(xd[bp], ad[bp])
            d_loss = (F.binary_cross_entropy_with_logits(le, torch.ones_like(le), weight=we[bi])
                      + F.binary_cross_entropy_with_logits(lp, torch.zeros_like(lp)))
            opt_d.zero_grad()
            d_loss.backward()
            opt_d.step()
        with torch.no_grad():
            rewards = disc.reward(xs, a_eff).numpy().astype(np.float32)
            d_expert = float(torch.sigmoid(disc.logits(xe[::probe], ae[::probe])).mean())
            d_policy = float(torch.sigmoid(disc.logits(xd, ad)).mean()) if len(xd) else float("nan")
        adv, ret = gae(rewards, ro.values, ro.done, ro.last_value, cfg.gamma, cfg.gae_lambda)
        adv_t = torch.as_tensor(adv)
        ret_t = torch.as_tensor(ret)
        logp_old = torch.as_tensor(ro.logp)
        idx_dec = torch.nonzero(dmask).squeeze(1)
        if len(idx_dec) > 1:
            a_dec = adv_t[idx_dec]
            adv_t[idx_dec] = (a_dec - a_dec.mean()) / (a_dec.std() + 1e-8)
        all_idx = torch.arange(len(xs))
        for _ in range(cfg.ppo_epochs):
            perm = all_idx[torch.randperm(len(xs), generator=gen)]
            for i in range(0, len(perm), cfg.minibatch_size):
                b = perm[i:i + cfg.minibatch_size]
                logits, v = policy(xs[b])
                logp_all = F.log_softmax(logits, -1)
                lp = logp_all.gather(1, as_[b, None]).squeeze(1)
                ratio = torch.exp(lp - logp_old[b])
                m = dmask[b].float()
                surr = torch.min(ratio * adv_t[b], ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv_t[b])
                ent = -(logp_all.exp() * logp_all).sum(-1)
                denom = m.sum().clamp_min(1.0)
                loss = (-(surr * m).sum() / denom - cfg.entropy_weight * (ent * m).sum() / denom
                        + cfg.value_weight * F.mse_loss(v, ret_t[b]))
                opt_p.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                opt_p.step()
        acts_dec = ro.actions[ro.decision]
        row = {"iteration": it + 1, "disc_loss": float(d_loss.detach()), "d_expert": d_expert,
               "d_policy": d_policy, "mean_reward": float(rewards.mean()),
               "episodes": len(ro.episodes),
               "collisions": sum(e["end"] in FAILURE_ENDS for e in ro.episodes),
               "lc_rate": float((acts_dec != 0).mean()) if len(acts_dec) else 0.0}
        history.append(row)
        if on_iteration is not None:
            on_iteration(it + 1, row)
    return GAILResult(policy, disc, history)


__all__ = ["GAILParams", "GAILResult", "train_gail", "collect", "gae"]
