"""Where a batch's episodes run: local worker processes (one libsumo simulation each; a worker
that dies costs only its own episode; workers die with their parent) or a Ray cluster.
"""
from __future__ import annotations

import ctypes
import os
import signal
import socket
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Callable

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments import failures
from sil_sumo.experiments.failures import CAUSE_WORKER_LOST, failed_result, run_spec
from sil_sumo.metrics import EpisodeResult

#: Resident memory one worker process needs (libsumo + scenario data + torch), MB; --workers is
#: capped at MemAvailable / this (measured ~330 MB per worker on highd_25, plus a margin).
WORKER_MEMORY_MB = 400


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when its parent dies (SIGKILL/SIGTERM of the parent): Linux
    PR_SET_PDEATHSIG, else a thread polling the parent's pid every second."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, signal.SIGKILL, 0, 0, 0) != 0:   # 1 = PR_SET_PDEATHSIG
            raise OSError(ctypes.get_errno(), "prctl")
    except (OSError, AttributeError):
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent_pid:   # the parent died before the signal was armed
        os._exit(1)


def _worker_init(parent_pid: int | None = None) -> None:
    # Worker processes ignore Ctrl-C; the parent stops them and keeps what finished.

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        _die_with_parent(parent_pid)


def available_memory_mb() -> float | None:
    """MemAvailable from /proc/meminfo, MB (None where unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def cap_workers(requested: int) -> tuple[int, str]:
    """``requested`` capped at the cores and at MemAvailable / ``WORKER_MEMORY_MB``; and the
    message saying so ('' when not capped)."""
    cores = os.cpu_count() or 1
    mem = available_memory_mb()
    by_mem = max(1, int(mem // WORKER_MEMORY_MB)) if mem is not None else requested
    n = max(1, min(requested, cores, by_mem))
    if n == requested:
        return n, ""
    why = []
    if requested > cores:
        why.append(f"{cores} cores")
    if requested > by_mem:
        why.append(f"{mem:.0f} MB available / {WORKER_MEMORY_MB} MB per worker")
    return n, f"--workers {requested} capped at {n} ({', '.join(why)})"


def _new_pool(workers: int) -> ProcessPoolExecutor:
    ctx = get_context("spawn")  # a fresh process per worker: one libsumo simulation each
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(os.getpid(),))


def execute_pool(todo: list[EpisodeSpec], record: Callable[[EpisodeSpec, EpisodeResult], None],
                  workers: int, runner: Callable[[EpisodeSpec], EpisodeResult] | None = None) -> None:
    """Run ``todo`` on ``workers`` processes. When a worker dies the pool breaks and every
    episode in flight is lost: each is rerun alone in a fresh process, so only the one that kills
    its worker again becomes a failed row (``CAUSE_WORKER_LOST``); then the batch goes on."""
    queue = list(todo)
    while queue:
        pool = _new_pool(workers)
        pending: dict[Future, EpisodeSpec] = {}
        lost: list[EpisodeSpec] = []
        try:
            while queue or pending:
                while queue and len(pending) < 2 * workers:
                    spec = queue.pop(0)
                    pending[pool.submit(run_spec, spec, runner or failures.RUNNER)] = spec
                finished, _ = wait(set(pending), return_when=FIRST_COMPLETED)
                for fut in finished:
                    spec = pending.pop(fut)
                    try:
                        res = fut.result()
                    except BrokenProcessPool:
                        lost.append(spec)
                        continue
                    record(spec, res)
                if lost:
                    lost += list(pending.values())
                    pending.clear()
                    break
        except KeyboardInterrupt:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True, cancel_futures=True)
        for spec in lost:
            record(spec, _run_alone(spec, runner))


def _run_alone(spec: EpisodeSpec, runner: Callable[[EpisodeSpec], EpisodeResult] | None = None) -> EpisodeResult:
    """Rerun one episode whose worker died, in a fresh process of its own."""
    pool = _new_pool(1)
    try:
        return pool.submit(run_spec, spec, runner or failures.RUNNER).result()
    except BrokenProcessPool:
        return failed_result(spec, "WorkerLost: the worker process died twice running this episode "
                                   "(killed by a signal or out of memory)", CAUSE_WORKER_LOST)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


#: How long a Ray head address may take to answer, s (``$SIL_SUMO_RAY_TIMEOUT_S`` overrides it):
#: Ray itself retries a dead address for minutes.
RAY_CONNECT_TIMEOUT_S = 30.0
RAY_TIMEOUT_ENV = "SIL_SUMO_RAY_TIMEOUT_S"


def check_ray_address(address: str) -> None:
    """Refuse (one line naming it) a ``HOST:PORT`` where nothing accepts a connection within
    ``RAY_CONNECT_TIMEOUT_S`` (or ``$SIL_SUMO_RAY_TIMEOUT_S``)."""
    raw = os.environ.get(RAY_TIMEOUT_ENV, "")
    try:
        timeout = float(raw) if raw else RAY_CONNECT_TIMEOUT_S
    except ValueError:
        raise SilSumoError(f"${RAY_TIMEOUT_ENV}: not a number: {raw!r}") from None
    if not (timeout > 0 and timeout < float("inf")):
        raise SilSumoError(f"${RAY_TIMEOUT_ENV}: must be a finite number > 0, got {raw!r}")
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise SilSumoError(f"--ray-address {address}: expected HOST:PORT (e.g. 10.0.0.5:6379) or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise SilSumoError(f"--ray-address {address}: no Ray head answers within {timeout:g} s "
                           f"({exc.strerror or exc}); start it with 'ray start --head' or fix the address") from None


def execute_ray(todo: list[EpisodeSpec], record: Callable[[EpisodeSpec, EpisodeResult], None],
                 workers: int, address: str | None) -> None:
    try:
        import ray  # lazy: ray: the optional distributed backend
    except ImportError:
        raise SilSumoError("the ray backend needs Ray: pip install -e '.[ray]'") from None
    if not ray.is_initialized():
        if address and address != "auto":
            check_ray_address(address)
        try:
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False,
                     **({} if address else {"num_cpus": max(workers, 1)}))
        except (RuntimeError, ConnectionError, TimeoutError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SilSumoError(f"--ray-address {address}: Ray could not connect ({first[:200]})") from None
    remote = ray.remote(num_cpus=1, max_calls=0)(run_spec)
    refs = {remote.remote(s): s for s in todo}
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            spec = refs.pop(ref)
            try:
                res = ray.get(ref)
            except ray.exceptions.RayError as exc:   # worker or node lost: this episode fails
                res = failed_result(spec, f"WorkerLost: {type(exc).__name__}: {exc}", CAUSE_WORKER_LOST)
            record(spec, res)
