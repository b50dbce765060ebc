"""The result store: ``DIR/episodes.jsonl``, one row per episode, append-only and safe against
kills, with one writer at a time (``ResultStore.lock``: an flock the kernel releases when its
holder dies) and the rows' inputs checked against a rerun's (``ResultStore.check_inputs``).
"""
from __future__ import annotations

import fcntl
import gzip
import json
import os
import re
import socket
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Iterator

import pandas as pd

from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import PROTOCOLS, ROW_MODES
from sil_sumo.core.provenance import compared
from sil_sumo.core.schema import DIRECTIONS
from sil_sumo.core.spec import EpisodeSpec, spec_inputs
from sil_sumo.experiments.inputs import row_inputs
from sil_sumo.metrics import EpisodeResult, episode_key

EPISODES_FILE = "episodes.jsonl"

#: The store's lock file (holds the writer's pid, host and command while it runs).
LOCK_FILE = ".lock"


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


class ResultStore:
    """``DIR/episodes.jsonl``: append-only, one row per episode, safe against kills.

    Opening reads the rows and changes nothing. Every change (unpacking ``episodes.jsonl.gz``,
    repairing a partial last line left by a kill, appending) happens under the lock (``lock``).
    ``readonly=True`` (``report``) takes a shared lock and never writes the store.

    Args:
        out_dir: the results folder (created unless ``readonly``); a file there is a
            ``SilSumoError``.
        readonly: read the rows only (a shared lock; nothing is unpacked, repaired or appended).
    Rows are keyed by ``metrics.episode_key`` (scenario, direction, mode, protocol, policy, seed, episode).
    """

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
