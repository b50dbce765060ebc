"""The step-time benchmark behind ``python -m sil_sumo bench`` (issue: full loop <= 1.3x bare replay).

(a) bare replay: the recorded traffic alone, ``ReplayEngine.advance`` + ``simulationStep``;
(b) the full loop: the same traffic with the AV, perception, policy and controls (``Episode``),
including each episode's start (SUMO reload, entry placement).
Each episode is followed by bare replay of the same recording window for the same number of
steps, in the same process, so the ratio compares like with like; the figures are ms per
simulation step, the overhead in microseconds per step, and episodes per minute per process.

Times are this process's CPU time (``time.process_time``; libsumo runs in the process): on a
machine shared with other work, wall time mostly measures the others' load. The wall-clock
figures are reported beside them (``*_wall_ms_per_step``).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, Callable, Iterator

from sil_sumo.core.scenario import Scenario
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode import episode as episode_mod
from sil_sumo.episode.episode import Episode, World
from sil_sumo.policies import make_policy

#: The benchmark's clock: CPU time of this process, s (see the module docstring).
CLOCK: Callable[[], float] = time.process_time


def bare_replay_ms_per_step(world: World, t0_s: float, steps: int) -> tuple[float, float]:
    """ms per step of replaying the recorded traffic with no AV: (CPU, wall clock)."""
    conn = world.start(seed=0, begin_s=t0_s, extra=[])
    traffic = world.traffic("replay", conn)   # the same thinned set and vTypes as the episodes
    k = traffic.begin(conn, t0_s)
    last = world.traffic_data.schedule.last_step
    n = min(steps, last - k - 1)
    t, w = CLOCK(), time.perf_counter()
    for i in range(n):
        traffic.advance(conn, k + i)
        conn.simulationStep()
    cpu, wall = CLOCK() - t, time.perf_counter() - w
    return 1000.0 * cpu / max(n, 1), 1000.0 * wall / max(n, 1)


#: Stages of one step of the full loop, in the order the step runs them (``stage_breakdown``).
STAGES: tuple[str, ...] = ("sumo_step", "replay_moves", "neighbour_gather", "perception", "decision",
                           "controls", "collision_check", "recording", "safety_observers", "other")


@contextmanager
def _timed(owner: Any, name: str, acc: dict[str, float], stage: str) -> Iterator[None]:
    """Replace ``owner.name`` by a wrapper adding its wall time to ``acc[stage]``; restore after."""
    fn: Callable[..., Any] = getattr(owner, name)
    own = name in getattr(owner, "__dict__", {})      # a module's function, not a bound method
    clock = CLOCK

    def timed(*a: Any, **k: Any) -> Any:
        t = clock()
        try:
            return fn(*a, **k)
        finally:
            acc[stage] += clock() - t

    setattr(owner, name, timed)
    try:
        yield
    finally:
        if own:
            setattr(owner, name, fn)
        else:
            delattr(owner, name)


def stage_breakdown(world: World, spec: EpisodeSpec, policy: Any) -> tuple[dict[str, float], int]:
    """µs per step of each stage in ``STAGES`` over one episode, and its steps.

    The stages are timed by wrapping the functions the loop calls (SUMO's step, the replay
    moves, the neighbour gather, ``perceive``, the policy, the controllers and the AV's move,
    the collision monitor's box test, the metrics/trace records); 'other' is the rest of the
    loop (the neighbours in the AV's frame, the AV's state, the manoeuvre, the treadmill). The
    wrappers cost ~1 µs per call (two CPU-clock reads), which is why this is a separate pass
    from the timed one."""
    acc = dict.fromkeys(STAGES, 0.0)
    ep = Episode(world, spec, policy)
    obs = ep.start()
    conn, traffic = ep.conn, ep.traffic
    wraps = [(conn, "simulationStep", "sumo_step"), (traffic, "advance", "replay_moves"),
             (traffic, "nearby", "neighbour_gather"), (episode_mod, "perceive", "perception"),
             (policy, "decide", "decision"), (ep.lon, "step", "controls"), (ep.lat, "step", "controls"),
             (ep, "_push", "controls"), (ep.monitor, "hit", "collision_check"),
             (episode_mod, "measure", "recording"), (ep.recorder, "keep", "recording"),
             (ep.monitor, "track_front", "recording")]
    if ep.safety is not None:   # TET/TIT and induced braking (reactive, hybrid), RSS (spec.rss)
        wraps.append((ep.safety, "feed", "safety_observers"))
    t0 = CLOCK()
    with _all(wraps, acc):
        while obs is not None:
            decision = None if policy.sumo_driven else policy.decide(obs.perception, obs.ego)
            ep.act(decision)
            obs = ep.observe()
    total = CLOCK() - t0
    res = ep.finish()
    n = max(res.steps, 1)
    acc["other"] = max(total - sum(v for k, v in acc.items() if k != "other"), 0.0)
    return {k: 1e6 * v / n for k, v in acc.items()}, n


@contextmanager
def _all(wraps: list[tuple[Any, str, str]], acc: dict[str, float]) -> Iterator[None]:
    if not wraps:
        yield
        return
    (owner, name, stage), rest = wraps[0], wraps[1:]
    with _timed(owner, name, acc, stage), _all(rest, acc):
        yield


def run_bench(scenario: Scenario, files: ScenarioFiles, policy_name: str, mode: str,
              episodes: int, data_dir: str = "", breakdown_every: int = 1, rss: bool = False) -> dict[str, Any]:
    """Per episode: the full loop, then bare replay over the same recording window and steps,
    then (every ``breakdown_every``-th episode, 0 = never) the stage breakdown of the same
    episode (``stage_breakdown``), in µs per step; with ``rss``, the same episode once more
    with the RSS judge on (``EpisodeSpec.rss``), its CPU time per step against the full loop's."""
    world = World.get(scenario.name, data_dir)
    full_cpu = bare_cpu = full_wall = bare_wall = rss_cpu = 0.0
    total_steps = breakdown_steps = 0
    breakdown = dict.fromkeys(STAGES, 0.0)
    results = []
    dirs = scenario.episode.directions
    if world.session is None:
        # The process's first episode starts SUMO and finishes lazy imports: not timed (a worker
        # pays that once for hundreds of episodes).
        Episode(world, EpisodeSpec(scenario.name, dirs[0], mode, policy_name, seed=1, episode=0),
                make_policy(policy_name, scenario)).run()
    for e in range(episodes):
        spec = EpisodeSpec(scenario.name, dirs[e % len(dirs)], mode, policy_name, seed=0, episode=e)
        policy = make_policy(policy_name, scenario)
        ep = Episode(world, spec, policy)
        t, w = CLOCK(), time.perf_counter()
        res = ep.run()
        full_cpu += CLOCK() - t
        full_wall += time.perf_counter() - w
        n = max(res.steps, 1)
        total_steps += n
        results.append(res)
        cpu_ms, wall_ms = bare_replay_ms_per_step(world, res.start_time_s, n)
        if rss:
            t = CLOCK()
            with_rss = Episode(world, replace(spec, rss=True), make_policy(policy_name, scenario)).run()
            rss_cpu += CLOCK() - t
            if with_rss.steps != res.steps:
                raise RuntimeError(f"episode {e}: {with_rss.steps} steps with RSS, {res.steps} without")
        bare_cpu += cpu_ms * n / 1000.0
        bare_wall += wall_ms * n / 1000.0
        if breakdown_every and e % breakdown_every == 0:
            # The same episode again, with every stage timed (a separate pass: wrappers cost).
            stages, m = stage_breakdown(world, spec, make_policy(policy_name, scenario))
            for k, v in stages.items():
                breakdown[k] += v * m
            breakdown_steps += m
    bare_ms = 1000.0 * bare_cpu / total_steps
    full_ms = 1000.0 * full_cpu / total_steps
    return {
        "scenario": scenario.name + (" (synthetic)" if world.synthetic else ""),
        "policy": policy_name, "mode": mode, "clock": "process CPU time",
        "bare_replay_ms_per_step": round(bare_ms, 4),
        "full_loop_ms_per_step": round(full_ms, 4),
        "ratio_full_over_bare": round(full_ms / bare_ms, 3),
        "target_ratio": 1.3,
        "overhead_us_per_step": round(1000.0 * (full_ms - bare_ms), 1),
        "bare_replay_wall_ms_per_step": round(1000.0 * bare_wall / total_steps, 4),
        "full_loop_wall_ms_per_step": round(1000.0 * full_wall / total_steps, 4),
        "episodes_per_minute_per_process": round(60.0 * len(results) / full_cpu, 2),
        "mean_steps_per_episode": round(total_steps / len(results), 1),
        "end_reasons": {r: sum(1 for x in results if x.end_reason == r) for r in sorted({x.end_reason for x in results})},
        "breakdown_us_per_step": ({k: round(v / breakdown_steps, 1) for k, v in breakdown.items()}
                                  if breakdown_steps else {}),
        **({"full_loop_rss_ms_per_step": round(1000.0 * rss_cpu / total_steps, 4),
            "ratio_rss_over_full": round(rss_cpu / full_cpu, 3)} if rss else {}),
    }


def format_breakdown(figures: list[dict[str, Any]]) -> str:
    """Markdown table: one row per bench result, bare replay and the full loop in ms (CPU) per
    step, their ratio, then µs (CPU) per step of each stage (the breakdown pass)."""
    head = ["scenario", "policy", "bare replay ms", "full loop ms", "ratio", *STAGES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in figures:
        b = f.get("breakdown_us_per_step") or {}
        lines.append(f"| {f['scenario']} | {f['policy']} | {f['bare_replay_ms_per_step']:.3f} | "
                     f"{f['full_loop_ms_per_step']:.3f} | {f['ratio_full_over_bare']:.2f} | "
                     + " | ".join(f"{b.get(k, float('nan')):.1f}" for k in STAGES) + " |")
    return "\n".join(lines)
