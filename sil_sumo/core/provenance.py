"""Which code made a result row: package version, a hash of the deciding sources, git state.

``code_provenance()`` hashes the Python sources of the installed ``sil_sumo`` and ``converters``
packages (the files Python imports, so a wheel install works the same as a checkout) and, when
those files sit in a git checkout, records its commit and whether the sources differ from it.
It runs once per process (cached): about 150 files, a few milliseconds, and one ``git`` call.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

#: Packages whose sources decide an episode's outcome (simulation, policies, converters).
CODE_PACKAGES: tuple[str, ...] = ("sil_sumo", "converters")
#: The distribution whose version is recorded.
DISTRIBUTION = "sil_sumo"
#: Row input keys of provenance. Only these two must match for a rerun into a store: the git
#: state is recorded but not compared (a commit that changes no source changes no row).
COMPARED_KEYS: tuple[str, ...] = ("code_sha256", "package_version")
RECORDED_KEYS: tuple[str, ...] = ("git_commit", "git_dirty")
#: What a row without a code hash (made before rows carried one) reports as its code.
UNKNOWN = "code unknown"
#: Characters of the hash shown in reports.
SHORT = 12


def package_dir(name: str) -> Path | None:
    """The folder Python imports package ``name`` from (None when it is not importable)."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def source_files(root: Path) -> list[Path]:
    """The ``.py`` files of a package folder, sorted, without caches."""
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def code_hash(dirs: dict[str, Path]) -> str:
    """sha256 over (package/relative path, content) of every source file of ``dirs``."""
    h = hashlib.sha256()
    for name in sorted(dirs):
        for p in source_files(dirs[name]):
            rel = f"{name}/{p.relative_to(dirs[name]).as_posix()}"
            h.update(rel.encode() + b"\0")
            h.update(p.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def _git(cwd: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_state(dirs: dict[str, Path]) -> tuple[str, bool] | None:
    """(commit, dirty) of the git checkout holding the packages (dirty: a tracked or untracked
    source file of them differs from the commit); None outside a checkout or without git."""
    first = next(iter(dirs.values()), None)
    if first is None:
        return None
    top = _git(first, "rev-parse", "--show-toplevel")
    commit = _git(first, "rev-parse", "HEAD")
    if not top or not commit:
        return None
    paths = [str(d) for d in dirs.values()]
    status = _git(Path(top), "status", "--porcelain", "--", *paths)
    return commit, bool(status)


@lru_cache(maxsize=1)
def code_provenance() -> dict[str, Any]:
    """The running code's provenance, as row inputs: ``package_version``, ``code_sha256`` and,
    in a git checkout, ``git_commit`` and ``git_dirty`` (computed once per process)."""
    dirs = {n: d for n in CODE_PACKAGES if (d := package_dir(n)) is not None}
    try:
        version = importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    out: dict[str, Any] = {"package_version": version, "code_sha256": code_hash(dirs)}
    git = git_state(dirs)
    if git is not None:
        out["git_commit"], out["git_dirty"] = git
    return out


def compared(inputs: dict[str, Any]) -> dict[str, Any]:
    """``inputs`` without the recorded-only provenance keys (what a rerun must match)."""
    return {k: v for k, v in inputs.items() if k not in RECORDED_KEYS}


def describe_code(inputs: dict[str, Any]) -> str:
    """One short label of the code that made a row: 'code 1a2b3c4d5e6f (commit 0123abc, dirty)'
    or ``UNKNOWN`` for a row from before code hashes were recorded."""
    h = inputs.get("code_sha256")
    if not h:
        return UNKNOWN
    label = f"code {str(h)[:SHORT]}"
    commit = inputs.get("git_commit")
    if commit:
        label += f" (commit {str(commit)[:7]}{', dirty' if inputs.get('git_dirty') else ''})"
    return label


__all__ = ["COMPARED_KEYS", "RECORDED_KEYS", "UNKNOWN", "code_hash", "code_provenance", "compared",
           "describe_code", "git_state", "package_dir"]
