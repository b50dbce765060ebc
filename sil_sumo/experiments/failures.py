"""One episode in this process, with its failure classified: any exception becomes a 'failed'
row with its message and cause (the episode's own, its input's, or a lost worker).
"""
from __future__ import annotations

import traceback
from typing import Callable

import pyarrow

from sil_sumo.core.errors import EpisodeError, SilSumoError
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import World, run_episode
from sil_sumo.episode.recorder import finish_fcd
from sil_sumo.experiments.inputs import data_sha256
from sil_sumo.metrics import EpisodeResult
from sil_sumo.sim.session import close_outputs

#: Failure causes stored in a failed row's ``extra['cause']``.
CAUSE_EPISODE = "episode"          #: the episode itself raised (policy, simulation)
CAUSE_INPUT = "input/io"           #: cache, files, I/O, bad input: outside the policy
CAUSE_WORKER_LOST = "worker_lost"  #: the worker process died (killed, out of memory)


def check_pinned(spec: EpisodeSpec) -> None:
    """Refuse (``SilSumoError``: a failure outside the policy) to run ``spec`` on a converted
    scenario other than the one its run started with (its data_sha256 in the spec's inputs)."""
    want = dict(spec.inputs).get("data_sha256")
    if not want:
        return
    world = World.get(spec.scenario, spec.data_dir)
    got = data_sha256(world.meta)
    if got != want:
        raise SilSumoError(f"{world.files.root}: the converted scenario changed since this run started "
                           f"(data_sha256 {got[:12]} != {want[:12]}); its episodes are not run on it")


def _run_episode(spec: EpisodeSpec) -> EpisodeResult:
    check_pinned(spec)
    return run_episode(spec)


#: What runs one episode in this process (replaceable in tests of the batch machinery).
RUNNER: Callable[[EpisodeSpec], EpisodeResult] = _run_episode


def failure_cause(exc: BaseException) -> str:
    """``CAUSE_INPUT`` for failures outside the policy (files, cache, I/O, bad input, memory),
    else ``CAUSE_EPISODE``."""
    if isinstance(exc, EpisodeError):
        return CAUSE_EPISODE
    outside: tuple[type[BaseException], ...] = (OSError, MemoryError, ImportError, SilSumoError,
                                                pyarrow.ArrowException)
    return CAUSE_INPUT if isinstance(exc, outside) else CAUSE_EPISODE


def failed_result(spec: EpisodeSpec, error: str, cause: str, tb: str = "") -> EpisodeResult:
    """The 'failed' row of ``spec``."""
    return EpisodeResult(scenario=spec.scenario, direction=spec.direction, mode=spec.mode,
                         policy=spec.policy, seed=spec.seed, episode=spec.episode, protocol=spec.protocol,
                         status="failed", error=error, extra={"cause": cause, "traceback": tb})


def run_spec(spec: EpisodeSpec, runner: Callable[[EpisodeSpec], EpisodeResult] | None = None) -> EpisodeResult:
    """Run one episode in this process (with ``runner``, default ``RUNNER``); any exception
    becomes a 'failed' row with its message and cause. With FCD output, SUMO completes the file
    only when it closes: it is closed, checked to parse and renamed (``finish_fcd``); an
    incomplete file fails the episode as an I/O error."""
    try:
        res = (runner or RUNNER)(spec)
        if spec.fcd:
            close_outputs()
            finish_fcd(spec, spec.protocol)
        return res
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - one episode's failure must not stop the batch
        return failed_result(spec, f"{type(exc).__name__}: {exc}", failure_cause(exc),
                             traceback.format_exc(limit=6))
    finally:
        if spec.fcd:
            close_outputs()
