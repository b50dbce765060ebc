"""Writing outputs that never follow a link or replace what is not a regular file.

Every writer of the project (result store, lock, parquet, explanations, FCD, checkpoints,
learned rules, scenario folders, figures, reports) goes through these functions:

- a final name may be nothing yet or a regular file; a symbolic link, a device, a FIFO or a
  folder there is refused (``UnsafeTarget``, one line naming the path, exit 2), so a crafted
  ``OUT/episodes.jsonl -> ~/.bashrc`` or ``--out /dev/full`` is never written through;
- files are opened with ``O_NOFOLLOW`` and checked with ``fstat`` after opening;
- temporaries are created with ``O_EXCL`` (a fresh name that no one can have prepared), and
  renamed over the final name only after the final name is checked again.
"""
from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import IO, Iterator

from sil_sumo.core.errors import SilSumoError


class UnsafeTarget(SilSumoError):
    """An output path is a symbolic link or not a regular file."""


def _what(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_target(path: str | Path) -> None:
    """Refuse (``UnsafeTarget``) when ``path`` exists and is not a regular file (links included,
    never followed); nothing there or a regular file is fine."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        raise UnsafeTarget(f"{path}: is {_what(st.st_mode)}; outputs are written only to regular "
                           f"files (remove it or choose another output)")


def _check_fd(fd: int, path: str | Path) -> None:
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise UnsafeTarget(f"{path}: is {_what(st.st_mode)}; outputs are written only to regular files")


def open_fd(path: str | Path, flags: int, mode: int = 0o644) -> int:
    """``os.open`` with ``O_NOFOLLOW`` that refuses a link or a non-regular file (``UnsafeTarget``)."""
    check_target(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, mode)
    except OSError as exc:
        if exc.errno == 40:   # ELOOP: the last component became a link
            raise UnsafeTarget(f"{path}: is a symbolic link; outputs are never written through links") from None
        raise
    _check_fd(fd, path)
    return fd


def open_append(path: str | Path) -> IO[bytes]:
    """The file opened for appending (created when missing), never through a link."""
    return os.fdopen(open_fd(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT), "ab")


@contextlib.contextmanager
def named(path: str | Path) -> Iterator[None]:
    """Re-raise an ``OSError`` without a file name (a full disk on write or fsync) naming ``path``."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


def temp_path(final: str | Path, suffix: str = ".tmp") -> Path:
    """A fresh temporary file beside ``final`` (created with ``O_EXCL``; the caller fills and
    renames it with ``commit`` or removes it)."""
    final = Path(final)
    fd, name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=suffix, dir=final.parent)
    os.close(fd)
    return Path(name)


def commit(tmp: str | Path, final: str | Path) -> None:
    """Rename ``tmp`` over ``final`` once ``final`` is checked to be nothing or a regular file."""
    try:
        check_target(final)
    except UnsafeTarget:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    os.replace(tmp, final)


@contextlib.contextmanager
def atomic_path(final: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path to write ``final``'s content to (by any library); renamed over ``final``
    when the block ends without error, removed otherwise."""
    check_target(final)
    tmp = temp_path(final, suffix)
    try:
        yield tmp
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    commit(tmp, final)


@contextlib.contextmanager
def atomic_open(final: str | Path, mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """An open temporary file whose content replaces ``final`` (fsynced) when the block ends."""
    with atomic_path(final) as tmp, named(final):
        with open(tmp, mode, encoding=None if "b" in mode else encoding) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_text(final: str | Path, text: str) -> None:
    """``final`` := ``text`` (UTF-8), atomically and never through a link."""
    with atomic_open(final, "w") as f:
        f.write(text)


def write_bytes(final: str | Path, data: bytes) -> None:
    """``final`` := ``data``, atomically and never through a link."""
    with atomic_open(final, "wb") as f:
        f.write(data)


def replace_dir(src: str | Path, final: str | Path) -> None:
    """Refuse a link at ``final`` before a folder is renamed onto it (a folder there is fine)."""
    try:
        st = os.lstat(final)
    except FileNotFoundError:
        return
    if not stat.S_ISDIR(st.st_mode):
        raise UnsafeTarget(f"{final}: is {_what(st.st_mode)}, not a folder; refusing to replace it")
