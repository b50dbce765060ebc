"""The installed package works outside the checkout: a wheel built from this checkout,
installed into a fresh venv, runs the main command from another folder, reading its scenario and
rules as package data and writing its caches and results to the documented default places."""
from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import venv
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from sil_sumo.experiments.inputs import file_hash

ROOT = Path(__file__).resolve().parents[1]
#: What pyproject.toml packages. The build writes build/ and *.egg-info into its source folder,
#: so it runs on a copy and the checkout is never written to.
BUILD_INPUTS = ("pyproject.toml", "README.md", "sil_sumo", "converters", "scenarios", "rules")
#: The issue's command, run by the venv's python from an empty folder.
COMMAND = ("-m", "sil_sumo", "run", "--scenario", "highd_25", "--policy", "sil", "--episodes", "1")


def _offline_build() -> list[str]:
    """pip options that build with this environment's setuptools, without downloads, when it can
    (>= 70.1, or >= 64 with ``wheel``); else none: pip fetches the build backend from PyPI."""
    def ver(name: str) -> tuple[int, ...]:
        try:
            return tuple(int(x) for x in metadata.version(name).split(".")[:2] if x.isdigit())
        except metadata.PackageNotFoundError:
            return ()
    setuptools = ver("setuptools")
    ok = setuptools >= (70, 1) or (setuptools >= (64,) and ver("wheel") != ())
    return ["--no-build-isolation", "--no-index"] if ok else []


def _make_venv(env_dir: Path) -> Path:
    """A fresh venv that sees this environment's packages (libsumo, torch, pip ...) but holds none
    of its own; returns its python. --system-site-packages shows the base interpreter's packages;
    when the tests run inside a venv, a .pth adds that venv's site folders too."""
    venv.create(env_dir, system_site_packages=True, with_pip=False)
    python = env_dir / "bin" / "python"
    if sys.prefix != sys.base_prefix:
        purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                                 check=True, capture_output=True, text=True).stdout.strip()
        dirs = [d for d in site.getsitepackages() if Path(d).is_dir()]
        # One plain statement per line: site.py runs a .pth line with exec() inside a function, where a
        # comprehension cannot see the names that line imported (NameError on 'site' in Python 3.11).
        (Path(purelib) / "_outer_env.pth").write_text(
            "".join(f"import site; site.addsitedir({d!r})\n" for d in dirs))
    return python


def _build_wheel(tmp_path: Path) -> Path:
    """The wheel of a copy of the checkout (no downloads: no build isolation, no index)."""
    src = tmp_path / "src"
    src.mkdir()
    skip = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in BUILD_INPUTS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, symlinks=True, ignore=skip)
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", *_offline_build(), "-q", "-w", str(dist),
                    str(src)], check=True, capture_output=True, text=True)
    (wheel,) = dist.glob("sil_sumo-*.whl")
    return wheel


def _clean_env(tmp_path: Path) -> dict[str, str]:
    """The environment of a user with the package installed: no PYTHON* variables (no checkout on
    sys.path), no sil_sumo location variables, and a private per-user cache (XDG_CACHE_HOME)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "SIL_SUMO_"))}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg_cache")
    return env


@pytest.mark.e2e
def test_wheel_in_a_fresh_venv_runs_the_main_command_from_another_folder(tmp_path: Path) -> None:
    wheel = _build_wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"sil_sumo/_data/scenarios/highd_25.toml", "sil_sumo/_data/rules/sil_rules.pl"} <= names
    # The venv sees the system's packages (libsumo, torch, ...) and pip; only the wheel is new.
    env_dir = tmp_path / "venv"
    python = _make_venv(env_dir)
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)],
                   check=True, capture_output=True, text=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = _clean_env(tmp_path)
    # The wheel, not an editable install of a checkout (the system's may point at one), is imported.
    where = subprocess.run([str(python), "-c", "import sil_sumo, converters; from sil_sumo.core import paths; "
                            "print(sil_sumo.__file__, converters.__file__, paths.checkout_root())"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout.split()
    assert all(Path(p).resolve().is_relative_to(env_dir.resolve()) for p in where[:2]), where
    assert where[2] == "None"

    r = subprocess.run([str(python), *COMMAND], cwd=work, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "highd_25 L2R replay sil" in r.stdout and "highd_25 R2L replay sil" in r.stdout
    # Results default to ./results of the current folder; the converted scenario to the user cache.
    rows = [json.loads(line) for line in
            (work / "results" / "runs" / "highd_25_sil_replay" / "episodes.jsonl").read_text().splitlines()]
    assert sorted(row["direction"] for row in rows) == ["l2r", "r2l"]
    for row in rows:
        assert (row["scenario"], row["policy"], row["status"], row["synthetic"]) == ("highd_25", "sil", "ok", True)
        assert row["steps"] > 0 and row["distance_m"] > 0
        # The shipped scenario and rules are this checkout's files, byte for byte.
        assert row["inputs"]["scenario_sha256"] == file_hash(ROOT / "scenarios" / "highd_25.toml")
        assert row["inputs"]["rules_sha256"] == file_hash(ROOT / "rules" / "sil_rules.pl")
    assert (tmp_path / "xdg_cache" / "sil_sumo" / "sumo_nets" / "highd_25-synthetic" / "meta.json").is_file()


def test_locations_follow_the_documented_precedence(tmp_path: Path, monkeypatch) -> None:
    """Specific variable > SIL_SUMO_HOME > the checkout (here) > the per-user cache; empty = unset."""
    from sil_sumo.core import paths

    for var in (paths.HOME_ENV, paths.NETS_ENV, paths.MODELS_ENV, paths.RESULTS_ENV):
        monkeypatch.delenv(var, raising=False)
    assert paths.checkout_root() == ROOT
    assert (paths.nets_root(), paths.models_root(), paths.results_root()) == \
        (ROOT / "sumo_nets", ROOT / "models", Path("results"))
    assert paths.scenarios_dir() == (ROOT / "scenarios").resolve()
    assert paths.default_rules() == (ROOT / "rules" / "sil_rules.pl").resolve()
    monkeypatch.setenv(paths.HOME_ENV, str(tmp_path / "home"))
    monkeypatch.setenv(paths.MODELS_ENV, "")
    assert (paths.nets_root(), paths.models_root(), paths.results_root()) == \
        (tmp_path / "home" / "sumo_nets", tmp_path / "home" / "models", tmp_path / "home" / "results")
    monkeypatch.setenv(paths.NETS_ENV, str(tmp_path / "nets"))
    monkeypatch.setenv(paths.RESULTS_ENV, str(tmp_path / "res"))
    assert (paths.nets_root(), paths.results_root()) == (tmp_path / "nets", tmp_path / "res")
    monkeypatch.delenv(paths.HOME_ENV)
    monkeypatch.setattr(paths, "checkout_root", lambda: None)          # as an installed package
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert paths.models_root() == tmp_path / "xdg" / "sil_sumo" / "models"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    assert paths.home() == Path.home() / ".cache" / "sil_sumo"
