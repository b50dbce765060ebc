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

import ctypes
import fcntl
import gzip
import hashlib
import json
import os
import re
import signal
import socket
import sys
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import pandas as pd
import pyarrow

from converters.scenario_files import sha256_of
from sil_sumo.core import safe_io
from sil_sumo.core.errors import EpisodeError, SilSumoError
from sil_sumo.core.names import PROTOCOLS, ROW_MODES
from sil_sumo.core.provenance import code_provenance, compared
from sil_sumo.core.scenario import SCENARIOS_DIR, Scenario
from sil_sumo.core.schema import DIRECTIONS
from sil_sumo.core.spec import EpisodeSpec, spec_inputs
from sil_sumo.episode.episode import World, run_episode
from sil_sumo.episode.recorder import finish_fcd
from sil_sumo.metrics import EpisodeResult, episode_key
from sil_sumo.policies.sil import DEFAULT_RULES
from sil_sumo.sim.session import close_outputs

EPISODES_FILE = "episodes.jsonl"

#: The store's lock file (holds the writer's pid, host and command while it runs).
LOCK_FILE = ".lock"

#: Resident memory one worker process needs (libsumo + scenario data + torch), MB; --workers is
#: capped at MemAvailable / this (measured ~330 MB per worker on highd_25, plus a margin).
WORKER_MEMORY_MB = 400

#: Files up to this size are hashed whole (sha256); larger ones by size + first and last MiB.
FULL_HASH_MAX_BYTES = 64 << 20

#: Failure causes stored in a failed row's ``extra['cause']``.
CAUSE_EPISODE = "episode"          #: the episode itself raised (policy, simulation)
CAUSE_INPUT = "input/io"           #: cache, files, I/O, bad input: outside the policy
CAUSE_WORKER_LOST = "worker_lost"  #: the worker process died (killed, out of memory)


#: Fields every stored row has, with the values they may take (a tuple: that vocabulary; a
#: type: any value of it). Report figure and record names are made from these words only.
ROW_FIELDS: dict[str, tuple[str, ...] | type | tuple[type, ...]] = {
    "scenario": str, "direction": DIRECTIONS, "mode": ROW_MODES, "policy": str,
    "seed": int, "episode": int, "status": ("ok", "failed"),
}
#: Optional fields and their vocabulary or type.
ROW_OPTIONAL: dict[str, tuple[str, ...] | type | tuple[type, ...]] = {
    "protocol": PROTOCOLS, "extra": dict, "inputs": dict, "error": str, "collided": bool,
}
#: A policy name: letters, digits and '_' (it is part of file names).
POLICY_TOKEN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


def check_row(row: Any, where: str) -> dict[str, Any]:
    """``row`` if it is a stored row (an object with every key field, each of its type and in its
    vocabulary); else ``SilSumoError`` naming ``where`` (file and line) and the field."""
    if not isinstance(row, dict):
        raise SilSumoError(f"{where}: not a row (a JSON object), got {type(row).__name__}")
    for name, want in (*ROW_FIELDS.items(), *ROW_OPTIONAL.items()):
        if name not in row:
            if name in ROW_FIELDS:
                raise SilSumoError(f"{where}, field {name!r}: missing")
            continue
        v = row[name]
        if isinstance(want, tuple) and all(isinstance(w, str) for w in want):
            if not isinstance(v, str) or v not in want:
                raise SilSumoError(f"{where}, field {name!r}: unknown value {str(v)[:80]!r} "
                                   f"(known: {', '.join(want)})")
        elif not isinstance(v, want) or (want is int and isinstance(v, bool)):   # type: ignore[arg-type]
            raise SilSumoError(f"{where}, field {name!r}: expected {getattr(want, '__name__', want)}, "
                               f"got {type(v).__name__} {str(v)[:40]!r}")
    if not POLICY_TOKEN.fullmatch(row["policy"]):
        raise SilSumoError(f"{where}, field 'policy': not a policy name: {row['policy'][:80]!r}")
    if not row["scenario"] or "\x00" in row["scenario"]:
        raise SilSumoError(f"{where}, field 'scenario': not a scenario name: {row['scenario'][:80]!r}")
    return row


def row_inputs(row: dict[str, Any]) -> dict[str, Any]:
    """The inputs stored with a row (rows from before inputs were recorded: the strict protocol)."""
    return dict(row.get("inputs") or {"protocol": "strict"})


def file_hash(path: str | Path) -> str:
    """Content hash of one file: sha256 of the whole file up to ``FULL_HASH_MAX_BYTES``, else
    of its size + first MiB + last MiB (cheap for multi-GB data; a change that keeps the size and
    both ends is missed). 'missing' for a file that does not exist."""
    p = Path(path)
    if not p.is_file():
        return "missing"
    size = p.stat().st_size
    if size <= FULL_HASH_MAX_BYTES:
        return sha256_of(p)
    h = hashlib.sha256()
    with open(p, "rb") as f:
        h.update(f"size={size}".encode())
        h.update(f.read(1 << 20))
        f.seek(size - (1 << 20))
        h.update(f.read(1 << 20))
    return "partial:" + h.hexdigest()


def canonical_scenario(arg: str, scenario: Scenario) -> str:
    """One name per scenario: a shipped scenario (``highd_25``, ``scenarios/highd_25.toml``, its
    absolute path) or ``highd_NN`` is its name; any other .toml file its absolute path."""
    src = Path(scenario.source).resolve() if scenario.source is not None else None
    if src == (SCENARIOS_DIR / f"{scenario.name}.toml").resolve():
        return scenario.name
    if Path(arg).suffix != ".toml":
        return scenario.name           # highd_NN: the highd_25 protocol on recording NN
    return str(src)


def data_sha256(meta: dict[str, Any]) -> str:
    """A sha256 over the names and sha256 sums of a converted scenario's source files (meta.json)."""
    srcs = sorted((str(s.get("file", "")), str(s.get("sha256", ""))) for s in meta.get("sources", [])
                  if isinstance(s, dict))
    return hashlib.sha256(json.dumps(srcs).encode()).hexdigest()


def run_inputs(scenario: Scenario, meta: dict[str, Any], policy: str,
               options: dict[str, Any], checkpoint: str | Path | None = None) -> dict[str, Any]:
    """What the rows of a batch are made from, besides their key: the scenario file's hash
    (every parameter that changes behaviour lives in it), the data source ('synthetic' with
    the generator's seed, or the real folder) and a hash of the source files used (their sha256
    recorded in meta.json at conversion), the converter version, the replay check's outcome,
    the rules file's hash (SIL) or the checkpoint's (neural), the other policy options, and the
    code that runs them (``core.provenance.code_provenance``: version, source hash, git state)."""
    inputs: dict[str, Any] = dict(code_provenance())
    if scenario.source is not None:
        inputs["scenario_sha256"] = file_hash(scenario.source)
    synthetic = bool(meta.get("synthetic"))
    if synthetic:
        inputs["data"] = (f"synthetic (seed {scenario.data.synthetic_seed}, "
                          f"{scenario.data.synthetic_duration_s:g} s)")
    else:
        folders = sorted({str(Path(s["path"]).parent) for s in meta.get("sources", [])
                          if isinstance(s, dict) and s.get("path")})
        inputs["data"] = "real: " + ", ".join(folders)
    inputs["data_sha256"] = data_sha256(meta)
    inputs["converter_version"] = str(meta.get("converter_version", ""))
    fig = meta.get("replay_fidelity")
    inputs["replay_check"] = "not run" if not fig else ("passed" if fig.get("passed") else "FAILED")
    inputs.update(policy_inputs(policy, options, checkpoint))
    return inputs


def policy_inputs(policy: str, options: dict[str, Any], checkpoint: str | Path | None = None) -> dict[str, Any]:
    """What a policy adds to a row's inputs: the rules file's hash (SIL), the checkpoint's
    (neural) and the other policy options (shared by ``run_inputs`` and the scenario suites)."""
    inputs: dict[str, Any] = {}
    opts = dict(options)
    if policy == "sil":
        inputs["rules_sha256"] = file_hash(opts.pop("rules", None) or DEFAULT_RULES)
    if checkpoint is not None:
        inputs["checkpoint_sha256"] = file_hash(checkpoint)
    opts.pop("checkpoint", None)
    if opts:
        inputs["policy_options"] = json.dumps(opts, sort_keys=True, default=str)
    return inputs


def plan(scenario: str, policy: str, directions: Sequence[str], mode: str, seeds: Sequence[int],
         episodes: int, **common: Any) -> list[EpisodeSpec]:
    """Every episode of a batch, in a deterministic order (seed, direction, episode)."""
    return [EpisodeSpec(scenario, d, mode, policy, int(s), e, **common)
            for s in seeds for d in directions for e in range(episodes)]


class ResultStore:
    """``DIR/episodes.jsonl``: append-only, one row per episode, safe against kills.

    Opening reads the rows and changes nothing. Every change (unpacking ``episodes.jsonl.gz``,
    repairing a partial last line left by a kill, appending) happens under the lock (``lock``).
    ``readonly=True`` (``report``) takes a shared lock and never writes the store."""

    def __init__(self, out_dir: str | Path, readonly: bool = False) -> None:
        self._lock_fd: int | None = None
        self._lock_key = ""
        self.readonly = readonly
        self.dir = Path(out_dir)
        if self.dir.exists() and not self.dir.is_dir():
            raise SilSumoError(f"{self.dir}: is a file, not a results folder (choose another --out)")
        self.path = self.dir / EPISODES_FILE
        safe_io.check_target(self.path)
        if not readonly:
            self.dir.mkdir(parents=True, exist_ok=True)
        self.rows: dict[tuple, dict[str, Any]] = {}
        self._load()

    @property
    def archive(self) -> Path:
        return self.path.with_name(EPISODES_FILE + ".gz")

    def _load(self) -> None:
        self.rows = {}
        for row in self._read():
            self.rows[episode_key(row)] = row

    def _unpack_archive(self) -> None:
        """A store committed as ``episodes.jsonl.gz`` only (e.g. ``results/paper``): unpack it
        (temporary name, then rename) so that resumes and appends use the plain file."""
        if self.path.exists() or not self.archive.is_file():
            return
        safe_io.write_bytes(self.path, gzip.decompress(self.archive.read_bytes()))

    def _repair(self) -> None:
        """Under the lock: end a complete last row that lacks its newline with one; drop a
        partial last line left by a kill mid-write (it does not parse)."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return
        cut = data.rfind(b"\n") + 1
        try:
            json.loads(data[cut:])
            complete = True
        except ValueError:
            complete = False
        fd = safe_io.open_fd(self.path, os.O_RDWR)
        try:
            if complete:
                os.lseek(fd, 0, os.SEEK_END)
                os.write(fd, b"\n")
            else:
                os.ftruncate(fd, cut)
            os.fsync(fd)
        finally:
            os.close(fd)

    def _text(self) -> tuple[Path, bytes]:
        if self.path.exists():
            return self.path, self.path.read_bytes()
        if self.archive.is_file():
            return self.archive, gzip.decompress(self.archive.read_bytes())
        return self.path, b""

    def _read(self) -> Iterator[dict[str, Any]]:
        """The stored rows; a last line without its newline is a row when it parses (a complete
        row), else the partial write of a killed writer (skipped; repaired under the lock)."""
        path, data = self._text()
        lines = data.split(b"\n")
        for lineno, raw in enumerate(lines, 1):
            if not raw.strip():
                continue
            last = lineno == len(lines)
            try:
                row = json.loads(raw.decode("utf-8"))
            except UnicodeDecodeError as exc:
                raise SilSumoError(f"{path}: line {lineno}: not UTF-8 text (byte {exc.start})") from None
            except ValueError as exc:
                if last:
                    continue
                raise SilSumoError(f"{path}: line {lineno}: not a JSON row ({exc})") from None
            yield check_row(row, f"{path}: line {lineno}")

    #: Locks this process holds: resolved lock path -> [fd, number of stores using it]. Stores
    #: of one process share the lock (one process is one writer).
    _held: dict[str, list[int]] = {}

    def lock(self, command: str | None = None) -> None:
        """Become the store's only writer: an exclusive ``flock`` on ``DIR/.lock`` (which then
        names this pid, host and command). Another holder -> ``SilSumoError`` naming it. The
        kernel drops the lock when its holder dies, so a killed run never blocks the next."""
        if self._lock_fd is not None:
            return
        if self.readonly:
            raise SilSumoError(f"{self.dir}: opened read-only")
        self._flock(fcntl.LOCK_EX, command)
        self._unpack_archive()
        self._repair()
        self._load()    # rows another writer appended before this one held the lock

    def lock_shared(self) -> None:
        """A reader's shared lock (``report``): refused while a writer holds the store."""
        if self._lock_fd is None:
            self._flock(fcntl.LOCK_SH, None)
            self._load()

    def _flock(self, kind: int, command: str | None) -> None:
        path = self.dir / LOCK_FILE
        key = str(path.resolve())
        if key in ResultStore._held:
            ResultStore._held[key][1] += 1
            self._lock_fd, self._lock_key = ResultStore._held[key][0], key
            return
        fd = safe_io.open_fd(path, os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, kind | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            try:
                h = json.loads(holder)
                who = (f"pid {h.get('pid')} on {h.get('host')} since {h.get('since')}: "
                       f"{h.get('command')}")
            except ValueError:
                who = "another process"
            raise SilSumoError(f"{self.dir}: results folder in use by {who}; wait for it to finish "
                               f"or use another --out") from None
        if kind == fcntl.LOCK_SH:
            self._lock_fd, self._lock_key = fd, ""
            return
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": command or " ".join([os.path.basename(sys.argv[0]), *sys.argv[1:]])}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        ResultStore._held[key] = [fd, 1]
        self._lock_fd, self._lock_key = fd, key

    def unlock(self) -> None:
        """Release the lock (also released when the process ends)."""
        if self._lock_fd is None:
            return
        entry = ResultStore._held.get(self._lock_key)
        if not self._lock_key:
            os.close(self._lock_fd)
        elif entry is not None:
            entry[1] -= 1
            if entry[1] <= 0:
                del ResultStore._held[self._lock_key]
                os.close(entry[0])
        self._lock_fd = None

    def __del__(self) -> None:
        try:
            self.unlock()
        except Exception:  # noqa: BLE001 - at interpreter exit the kernel releases it anyway
            pass

    def check_inputs(self, specs: Iterable[EpisodeSpec]) -> None:
        """Refuse (``SilSumoError``, one line) when a stored row of one of ``specs`` was made from
        other inputs (data, rules, checkpoint, scenario file, protocol, code...): naming what
        differs. The git commit and dirty flag are recorded, not compared (``provenance.compared``)."""
        diff: set[str] = set()
        n = 0
        for spec in specs:
            row = self.rows.get(spec.key())
            if row is None:
                continue
            have, want = compared(row_inputs(row)), compared(spec_inputs(spec))
            if have != want:
                n += 1
                diff |= {k for k in set(have) | set(want) if have.get(k) != want.get(k)}
        if n:
            code = " (made by other code: python -m sil_sumo verify tells whether it reproduces)" \
                if "code_sha256" in diff else ""
            raise SilSumoError(
                f"{self.path}: {n} stored episode(s) were made from other inputs (differs: "
                f"{', '.join(sorted(diff))}){code}; use another --out, or move {EPISODES_FILE} away to rerun")

    def drop_failed(self, specs: Iterable[EpisodeSpec]) -> int:
        """Forget the failed rows of ``specs`` (rewriting the file atomically) so they run again;
        returns how many were dropped."""
        keys = {s.key() for s in specs}
        drop = [k for k, r in self.rows.items() if k in keys and r.get("status") == "failed"]
        if not drop:
            return 0
        for k in drop:
            del self.rows[k]
        self.lock()
        with safe_io.atomic_open(self.path) as f:
            for row in self.rows.values():
                f.write(json.dumps(row, sort_keys=True, allow_nan=False, default=float) + "\n")
        return len(drop)

    def done(self, spec: EpisodeSpec) -> bool:
        return spec.key() in self.rows

    def append(self, result: EpisodeResult, inputs: dict[str, Any] | None = None) -> None:
        """Store one row (with the ``inputs`` it was made from); a key already stored is ignored."""
        row = result.row()
        if inputs is not None:
            row["inputs"] = dict(inputs)
        self.lock()
        key = episode_key(row)
        if key in self.rows:
            return  # never duplicate an episode
        line = json.dumps(row, sort_keys=True, allow_nan=False, default=float) + "\n"
        with safe_io.named(self.path), safe_io.open_append(self.path) as f:
            f.write(line.encode("utf-8"))
            f.flush()
            os.fsync(f.fileno())
        self.rows[key] = row

    def all_rows(self) -> list[dict[str, Any]]:
        return list(self.rows.values())

    def write_parquet(self) -> Path:
        """Snapshot of every row as ``episodes.parquet`` (written atomically)."""
        out = self.dir / "episodes.parquet"
        df = pd.DataFrame([{k: v for k, v in r.items() if k not in ("extra", "inputs")}
                           for r in self.rows.values()])
        with safe_io.atomic_path(out, ".parquet.tmp") as tmp:
            df.to_parquet(tmp, index=False)
        return out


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
    (a module-level function, so workers can import it) runs one spec instead of ``RUNNER``:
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
        _execute_ray(todo, record, workers, ray_address)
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
            _execute_pool(todo, record, n, runner)
    return len(todo)


def _new_pool(workers: int) -> ProcessPoolExecutor:
    ctx = get_context("spawn")  # a fresh process per worker: one libsumo simulation each
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(os.getpid(),))


def _execute_pool(todo: list[EpisodeSpec], record: Callable[[EpisodeSpec, EpisodeResult], None],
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
                    pending[pool.submit(run_spec, spec, runner or RUNNER)] = spec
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
        return pool.submit(run_spec, spec, runner or RUNNER).result()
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


def _execute_ray(todo: list[EpisodeSpec], record: Callable[[EpisodeSpec, EpisodeResult], None],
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


__all__ = ["EpisodeSpec", "ResultStore", "cap_workers", "canonical_scenario", "execute", "plan",
           "run_inputs", "run_spec", "spec_inputs"]
