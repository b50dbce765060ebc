"""The converted-scenario cache: locating a scenario's SUMO files and filling them on first use.

The traffic comes from the user's real dataset or a synthetic stand-in. Real data: ``--data-dir
DIR`` or the ``SIL_SUMO_DATA`` environment variable (the HighD ``data`` folder holding
``NN_tracks.csv`` ...; for NGSIM the folder holding the US-101 files, or a file). Without either, a
seeded synthetic recording in the dataset's exact file format is generated and used instead, and
everything says so ("synthetic"). A scenario whose SUMO files are missing is converted on first use
into ``<nets>/<name>/`` (real) or ``<nets>/<name>-synthetic/``, where ``<nets>`` is
``sil_sumo.core.paths.nets_root()`` (``$SIL_SUMO_NETS``, ...; see docs/install.md).
"""
from __future__ import annotations

import fcntl
import hashlib
import logging
import os
from pathlib import Path

from converters import synth_highd_params, synth_ngsim_params
from sil_sumo.core import paths, safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.scenario import Scenario
from sil_sumo.core.schema import META_LAYOUT, ScenarioFiles, ScenarioMeta

log = logging.getLogger("sil_sumo")

DATA_ENV = "SIL_SUMO_DATA"


def data_source(arg: str | Path | None) -> Path | None:
    """The real data (a folder or file) named by ``arg`` (a ``--data-dir``/``--source`` option),
    else by ``SIL_SUMO_DATA``, ``~`` expanded; None when neither is set. Not checked here."""
    value = str(arg) if arg else os.environ.get(DATA_ENV, "")
    return Path(value).expanduser() if value else None


def data_dir_from(arg: str | Path | None) -> Path | None:
    """The real-data folder from ``--data-dir`` or ``SIL_SUMO_DATA``; None = synthetic."""
    path = data_source(arg)
    if path is None:
        return None
    if not path.exists():
        raise SilSumoError(f"data folder {path} does not exist (from {'--data-dir' if arg else DATA_ENV})")
    return path


#: A file that marks a folder written by the converter (as converters.scenario_files.MARKER_FILE).
SCENARIO_MARKER = ".sil_sumo_scenario"


def check_results_dir(out: str | Path, data_dir: Path | None = None, option: str = "--out") -> None:
    """Refuse a results folder inside the scenario cache, inside a converted scenario folder or
    inside the data folder (a reconversion deletes what is in the cache; data is read-only), one
    line naming it (exit 2)."""
    out_r = Path(out).expanduser().resolve()
    nets = paths.nets_root().expanduser().resolve()

    def inside(parent: Path) -> bool:
        return out_r == parent or parent in out_r.parents

    if inside(nets):
        raise SilSumoError(f"{out}: {option} lies inside the scenario cache {nets}, which a reconversion "
                           f"replaces; choose a folder outside it")
    for d in (out_r, *out_r.parents):
        if (d / SCENARIO_MARKER).is_file() or ((d / "meta.json").is_file() and any(d.glob("*.net.xml"))):
            raise SilSumoError(f"{out}: {option} lies inside the converted scenario folder {d}, which a "
                               f"reconversion replaces; choose a folder outside it")
    if data_dir is not None:
        data_r = Path(data_dir).expanduser().resolve()
        base = data_r if data_r.is_dir() else data_r.parent
        if inside(base):
            raise SilSumoError(f"{out}: {option} lies inside the data folder {base}; results are never "
                               f"written among the input data: choose a folder outside it")


def scenario_dir(scenario: Scenario, data_dir: Path | None) -> Path:
    return paths.nets_root() / (scenario.name if data_dir else f"{scenario.name}-synthetic")


def replay_check(files: ScenarioFiles) -> dict:
    """The replay check of a converted scenario folder (a converter's validate step): its figures."""
    from sil_sumo.sim.replay import check_replay  # lazy: pandas, libsumo (0.5 s)

    return check_replay(files.root)


def synthetic_source_key(scenario: Scenario) -> dict:
    """What the synthetic stand-in of ``scenario`` is made from: generator, version, seed, duration
    and congestion level. It names the cached recording and is compared with the converted
    scenario's meta.json, so a recording or conversion made by another generator is never reused."""
    congestion = scenario.data.synthetic_congestion
    if scenario.info.dataset == "highd":
        gen = synth_highd_params
        digest = gen.params_digest(gen.params_for(congestion))
    elif scenario.info.dataset == "ngsim":
        gen = synth_ngsim_params
        digest = gen.params_digest(gen.period_params(scenario.info.period, congestion))
    else:
        raise SilSumoError(f"unknown dataset {scenario.info.dataset!r}")
    return {"generator": gen.GENERATOR, "version": gen.GENERATOR_VERSION,
            "seed": int(scenario.data.synthetic_seed), "duration_s": float(scenario.data.synthetic_duration_s),
            "congestion": congestion, "params_sha256": digest}


def _synthetic_stem(key: dict) -> str:
    return (f"seed{key['seed']}_{key['duration_s']:g}s_{key['congestion']}_v{key['version']}"
            f"_{key['params_sha256'][:8]}")


#: Scenario folders whose older-layout meta.json this process has already reported.
_OLD_LAYOUT_SAID: set[str] = set()


def read_meta(files: ScenarioFiles) -> ScenarioMeta:
    """The scenario folder's ``ScenarioMeta``; a corrupt meta.json is one line (exit 2) saying how
    to repair. An older layout is mapped, never rewritten (what a row's inputs are computed from
    stays the same), and said once per folder on stderr."""
    meta = ScenarioMeta.read(files)
    if meta.meta_layout < META_LAYOUT and str(files.root) not in _OLD_LAYOUT_SAID:
        _OLD_LAYOUT_SAID.add(str(files.root))
        log.warning("%s: meta.json has the older layout %d (read mapped onto layout %d; delete the folder "
                    "to reconvert it)", files.root, meta.meta_layout, META_LAYOUT)
    return meta


def _stale_synthetic(files: ScenarioFiles, key: dict) -> str:
    """Why the converted synthetic scenario does not come from the recording ``key`` ('' = it does)."""
    gen = read_meta(files).synthetic_generator
    got = {"version": gen.get("version"), "seed": gen.get("seed"),
           "duration_s": None if gen.get("duration_s") is None else float(gen["duration_s"]),
           "congestion": gen.get("congestion", "jam" if str(gen.get("version", "")).startswith("1.") else None),
           "params_sha256": gen.get("params_sha256")}
    diff = [f"{k} {str(got[k])[:12]!r} != {str(key[k])[:12]!r}" for k in got if got[k] != key[k]]
    return ", ".join(diff)


#: Scenario folders this process has pinned: lock path -> open descriptor (holding ``LOCK_SH``).
_PINS: dict[str, int] = {}


#: Folder (under the scenario cache) of the scenario folders' lock files.
LOCKS_DIR = ".locks"


def lock_path(folder: str | Path) -> Path:
    """The lock file of a scenario folder (wherever it lies): ``<nets>/.locks/<name>-<hash>.lock``,
    named by the folder's absolute path, so the folder's own parent gets no extra file."""
    folder = Path(folder).expanduser().resolve()
    digest = hashlib.sha256(str(folder).encode()).hexdigest()[:16]
    return paths.nets_root() / LOCKS_DIR / f"{folder.name}-{digest}.lock"


def _lock_fd(folder: Path) -> int:
    path = lock_path(folder)
    key = str(path)
    if key not in _PINS:
        path.parent.mkdir(parents=True, exist_ok=True)
        _PINS[key] = safe_io.open_fd(path, os.O_RDWR | os.O_CREAT)
    return _PINS[key]


def _flock_waiting(fd: int, kind: int, folder: Path, quiet: bool, why: str) -> None:
    """``flock(fd, kind)``, saying once on stderr when it has to wait (and for what)."""
    try:
        fcntl.flock(fd, kind | fcntl.LOCK_NB)
    except BlockingIOError:
        _say(quiet, f"{folder}: waiting for {why}")
        fcntl.flock(fd, kind)


def lock_for_conversion(folder: str | Path) -> int:
    """An exclusive lock on a scenario folder for ``convert --out``: refused (one line, exit 2)
    while a command uses it or converts it. Released when the process ends (or ``os.close``)."""
    folder = Path(folder)
    if any(p.exists() and not p.is_dir() for p in (folder.parent, *folder.parent.parents)):
        return -1   # lies under a file: the converter refuses it with its own message
    fd = _lock_fd(folder)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SilSumoError(f"{folder}: in use by a running command (run, experiment, train...) or "
                           f"being converted by one; wait for it to finish, or convert elsewhere") from None
    return fd


def ensure_converted(scenario: Scenario, data_dir: Path | None, quiet: bool = False) -> ScenarioFiles:
    """The scenario's converted SUMO files, converting (and synthesising) them if missing or, for
    synthetic data, if they were made from another generator version, seed, duration or congestion.

    The folder is pinned for the rest of this process: a shared ``flock`` on its lock file
    (``lock_path``), which ``convert`` and every other conversion respect, so the scenario a run
    uses cannot change under it. A conversion happens under the exclusive lock, once: a second
    process that needs it waits, then finds it done."""
    out = scenario_dir(scenario, data_dir)
    fd = _lock_fd(out)
    _flock_waiting(fd, fcntl.LOCK_SH, out, quiet, "another command converting it")
    files = _converted_or_none(scenario, data_dir, out, quiet)
    if files is not None:
        return files
    fcntl.flock(fd, fcntl.LOCK_UN)   # never upgrade a shared lock in place (two upgraders deadlock)
    _flock_waiting(fd, fcntl.LOCK_EX, out, quiet, "the commands using it (or converting it) to finish")
    try:
        files = _converted_or_none(scenario, data_dir, out, True)   # another process may have done it
        if files is None:
            files = _convert(scenario, data_dir, out, quiet)
    finally:
        fcntl.flock(fd, fcntl.LOCK_SH)
    return files


def _converted_or_none(scenario: Scenario, data_dir: Path | None, out: Path, quiet: bool) -> ScenarioFiles | None:
    """The converted files of ``scenario`` when they exist and fit (None: convert)."""
    files = ScenarioFiles(out)
    key = synthetic_source_key(scenario) if data_dir is None else None
    if files.exists():
        if data_dir is not None:
            meta = read_meta(files)
            got = meta.recording
            if scenario.info.dataset == "highd" and got is not None and int(got) != scenario.info.recording:
                raise SilSumoError(f"{out}: holds HighD recording {int(got):02d}, not {scenario.info.recording:02d} "
                                   f"(scenario {scenario.name}); delete it to reconvert, or convert recording "
                                   f"{int(got):02d} into its own folder")
            sources = {str(Path(s.path).resolve().parent) for s in meta.sources}
            if sources and str(data_dir.resolve()) not in sources and str(data_dir.resolve()) not in {
                    str(Path(s.path).resolve()) for s in meta.sources}:
                log.warning("%s was converted from %s, not %s; reusing it (delete it to reconvert)",
                            out, ", ".join(sorted(sources)), data_dir)
            return files
        why = _stale_synthetic(files, key)
        if not why:
            return files
        _say(quiet, f"{out} was converted from another synthetic recording ({why}): reconverting")
    return None


def _convert(scenario: Scenario, data_dir: Path | None, out: Path, quiet: bool) -> ScenarioFiles:
    """Convert (and synthesise) ``scenario`` into ``out`` (the caller holds the exclusive lock)."""
    key = synthetic_source_key(scenario) if data_dir is None else None
    paths.nets_root().mkdir(parents=True, exist_ok=True)
    if scenario.info.dataset == "highd":
        from converters import highd  # lazy: pandas, libsumo (0.5 s)

        if data_dir is None:
            from converters import synth_highd  # lazy: pandas, libsumo (0.5 s)

            src = paths.nets_root() / "_synthetic" / f"highd_{scenario.info.recording:02d}_{_synthetic_stem(key)}"
            if not (src / f"{scenario.info.recording:02d}_tracks.csv").exists():
                _say(quiet, f"no real HighD data configured (--data-dir or {DATA_ENV}): generating a "
                            f"SYNTHETIC recording {scenario.info.recording:02d} in HighD's format in {src} "
                            f"(congestion: {key['congestion']})")
                synth_highd.write_recording(src, recording=scenario.info.recording,
                                            seed=scenario.data.synthetic_seed,
                                            duration_s=scenario.data.synthetic_duration_s,
                                            congestion=key["congestion"])
            data = src
        else:
            data = data_dir
        _say(quiet, f"converting HighD recording {scenario.info.recording:02d} from {data} into {out}")
        return highd.convert(data, scenario.info.recording, out, validate=replay_check)
    if scenario.info.dataset == "ngsim":
        from converters import ngsim  # lazy: pandas, libsumo (0.5 s)

        if data_dir is None:
            from converters import synth_ngsim  # lazy: pandas, libsumo (0.5 s)

            src = paths.nets_root() / "_synthetic" / f"us101_{_synthetic_stem(key)}.txt"
            if not src.exists():
                _say(quiet, f"no real NGSIM data configured (--data-dir or {DATA_ENV}): generating a "
                            f"SYNTHETIC US-101 recording in NGSIM's format at {src} "
                            f"(congestion: {key['congestion']})")
                src.parent.mkdir(parents=True, exist_ok=True)
                synth_ngsim.write_us101(src, seed=scenario.data.synthetic_seed,
                                        duration_s=scenario.data.synthetic_duration_s,
                                        period=scenario.info.period, congestion=key["congestion"])
            period = None
        else:
            src, period = data_dir, scenario.info.period
        _say(quiet, f"converting NGSIM US-101 from {src} into {out}")
        return ngsim.convert(src, out, period=period, validate=replay_check)
    raise SilSumoError(f"unknown dataset {scenario.info.dataset!r}")


def _say(quiet: bool, msg: str) -> None:
    """A conversion step, logged (the CLI's handler prints INFO on stderr; ``quiet``: DEBUG)."""
    log.log(logging.DEBUG if quiet else logging.INFO, msg)


def find_converted(scenario: Scenario, data_dir: Path | None) -> ScenarioFiles:
    """The scenario's converted SUMO files, never converting: a clear error, saying which command
    makes them, when they are missing or (synthetic data) made from another recording."""
    out = scenario_dir(scenario, data_dir)
    files = ScenarioFiles(out)
    how = (f"convert it first: `python -m sil_sumo convert {scenario.info.dataset} --data-dir {data_dir}`"
           if data_dir is not None else
           f"the commands that run episodes (run, bench, experiment, train) convert it first, e.g. "
           f"`python -m sil_sumo run --scenario {scenario.source or scenario.name} --episodes 1`")
    if not files.exists():
        raise SilSumoError(f"{scenario.name}: no converted scenario in {out}; {how}")
    if data_dir is None:
        why = _stale_synthetic(files, synthetic_source_key(scenario))
        if why:
            raise SilSumoError(f"{scenario.name}: {out} was converted from another synthetic recording "
                               f"({why}); {how}")
    return files
