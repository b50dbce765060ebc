"""Batches of episodes: planning, one process per simulation, resumable result files.

libsumo runs one simulation per process, so each worker process keeps its own SUMO session and
scenario data (``World``) across the episodes it is given. Only the parent process writes
results: one JSON line per finished episode, appended and flushed as it finishes, so a kill
loses no finished episode and a rerun of the same command skips every episode already stored
(a failed episode is stored too, with its message and cause, and is retried only when asked:
``ResultStore.drop_failed``).

Faults: each row carries its inputs (``inputs``: canonical scenario, data source and
hash, rules / checkpoint hash, protocol) and a rerun with other inputs into the same store is
refused (``ResultStore.check_inputs``); one writer per store (``ResultStore.lock``, an flock
released by the kernel when its holder dies); a worker process that dies (SIGKILL, out of
memory) costs only its own episode, which becomes a failed row; workers die with their parent.
"""
from __future__ import annotations

import resource
import sys
from typing import Any, Callable, Iterable, Sequence

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.spec import EpisodeSpec, spec_inputs
from sil_sumo.experiments.failures import run_spec
from sil_sumo.experiments.pool import cap_workers, execute_pool, execute_ray
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import EpisodeResult


def plan(scenario: str, policy: str, directions: Sequence[str], mode: str, seeds: Sequence[int],
         episodes: int, **common: Any) -> list[EpisodeSpec]:
    """Every episode of a batch, in a deterministic order (seed, direction, episode)."""
    return [EpisodeSpec(scenario, d, mode, policy, int(s), e, **common)
            for s in seeds for d in directions for e in range(episodes)]


def cpu_s() -> float:
    """CPU time of this process and its finished children (``execute``'s workers), s."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def execute(specs: Iterable[EpisodeSpec], store: ResultStore, workers: int = 1,
            backend: str = "local", on_result: Callable[[EpisodeResult], None] | None = None,
            ray_address: str | None = None,
            runner: Callable[[EpisodeSpec], EpisodeResult] | None = None, retry_failed: bool = False,
            on_plan: Callable[[list[EpisodeSpec], int], None] | None = None,
            in_process: Callable[[EpisodeSpec], EpisodeResult] | None = None) -> int:
    """Run every spec not yet in ``store``; returns how many were run now.

    The one place that takes the store's lock, refuses stored rows made from other inputs, drops
    the failed rows of ``specs`` first when ``retry_failed`` (so they run again) and finds what
    is left to run; ``on_plan(todo, dropped)`` hears it before any episode runs (a message, a
    progress bar). Local workers are capped by ``cap_workers`` (message on stderr). ``runner``
    (a module-level function, so workers can import it) runs one spec instead of ``failures.RUNNER``:
    e.g. a scenario-suite case. ``in_process`` runs each spec in this process instead, its
    exceptions propagating (``--gui``: the sumo-gui window belongs to this process)."""
    specs = list(specs)
    store.lock()
    store.check_inputs(specs)
    dropped = store.drop_failed(specs) if retry_failed else 0
    todo = [s for s in specs if not store.done(s)]
    if on_plan is not None:
        on_plan(todo, dropped)
    if not todo:
        return 0

    def record(spec: EpisodeSpec, res: EpisodeResult) -> None:
        store.append(res, spec_inputs(spec))
        if on_result:
            on_result(res)

    if in_process is not None:
        for spec in todo:
            record(spec, in_process(spec))
    elif backend == "ray":
        execute_ray(todo, record, workers, ray_address)
    elif backend != "local":
        raise SilSumoError(f"unknown backend {backend!r} (local or ray)")
    else:
        n, msg = cap_workers(workers) if workers > 1 else (1, "")
        if msg:
            print(msg, file=sys.stderr)
        if n <= 1:
            for spec in todo:
                record(spec, run_spec(spec, runner))
        else:
            execute_pool(todo, record, n, runner)
    return len(todo)


__all__ = ["cpu_s", "execute", "plan"]
