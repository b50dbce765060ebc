"""Outputs go only where they belong: no path is built from data, no output follows a link or
replaces a device, ``--out`` never lies in the scenario cache or the data, and per-episode file
names carry the whole key (scenario included)."""
from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest
from helpers import ROOT, cli_here, one_line

from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import EpisodeResult


def row(**over) -> dict:
    r = EpisodeResult("highd_25", "l2r", "replay", "keep", 0, 0, distance_m=10.0, time_s=1.0).row()
    r.update(over)
    return r


def write_rows(out: Path, rows: list[dict]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / "episodes.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return p


# ------------------------------------------------------------------ no path from data

def test_report_refuses_a_row_with_an_unknown_mode(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "shared"
    evil = "../../../escaped"
    write_rows(out, [row(), row(mode=evil, episode=1)])
    code, err = cli_here(capsys, "report", str(out))
    line = one_line(err)
    assert code == 2 and "line 2" in line and "'mode'" in line and "escaped" in line
    assert not list(tmp_path.rglob("*escaped*"))
    assert not (out / "figures").exists()


def test_a_figure_path_outside_its_folder_is_refused(tmp_path: Path) -> None:
    from sil_sumo.experiments.plots import figure_path

    assert figure_path(tmp_path, "bars", "replay-paper") == tmp_path / "bars_replay-paper.png"
    for bad in ("../x", "a/b", "", ".."):
        with pytest.raises(SilSumoError, match="figure name"):
            figure_path(tmp_path, "bars", bad)


# ------------------------------------------------------------------ outputs never follow a link

def _victim(tmp_path: Path) -> Path:
    v = tmp_path / "victim.txt"
    v.write_text("precious\n")
    return v


def test_lock_store_and_parquet_never_follow_links(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    for name in (".lock", "episodes.jsonl", "episodes.parquet"):
        out = tmp_path / f"out_{name.strip('.')}"
        out.mkdir()
        (out / name).symlink_to(victim)
        with pytest.raises(SilSumoError, match="symbolic link"):
            s = ResultStore(out)
            s.lock()
            s.append(EpisodeResult("s", "l2r", "replay", "keep", 0, 0))
            s.write_parquet()
        assert victim.read_text() == "precious\n"
        assert (out / name).is_symlink()


def test_explanations_and_fcd_never_follow_links(tmp_path: Path) -> None:
    from sil_sumo.episode.recorder import Recorder, episode_stem, fcd_args

    victim = _victim(tmp_path)
    spec = EpisodeSpec("highd_25", "l2r", "replay", "keep", 0, 0, record_dir=str(tmp_path), explain=True,
                       fcd=True)
    (tmp_path / "explanations").mkdir()
    (tmp_path / "explanations" / (episode_stem(spec, "strict") + ".jsonl")).symlink_to(victim)
    with pytest.raises(SilSumoError, match="symbolic link"):
        Recorder(spec, "strict", 0.04).write()
    from sil_sumo.episode.recorder import fcd_path, finish_fcd

    args = fcd_args(spec, "strict")
    final = fcd_path(spec, "strict")
    assert Path(args[1]) != final and Path(args[1]).parent == final.parent
    final.symlink_to(victim)
    Path(args[1]).write_text("<fcd-export>\n</fcd-export>\n")
    with pytest.raises(SilSumoError, match="symbolic link"):
        finish_fcd(spec, "strict")
    assert victim.read_text() == "precious\n" and final.is_symlink()


def test_an_atomic_write_never_replaces_a_device_or_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(SilSumoError, match="FIFO"):
        safe_io.write_text(fifo, "x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    with pytest.raises(SilSumoError, match="device"):
        safe_io.write_text("/dev/null", "x")
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name != "fifo"]     # no temporary left


def test_learn_out_on_a_fifo_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    fifo = tmp_path / "rules.pl"
    os.mkfifo(fifo)
    code, err = cli_here(capsys, "learn", "--all", "--out", str(fifo))
    assert code == 2 and "FIFO" in one_line(err)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


# ------------------------------------------------------------------ --out not in the cache or the data

def test_run_out_inside_the_scenario_cache_or_the_data_is_refused(small_highd: Path, nets_dir: Path,
                                                                  tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture) -> None:
    data = tmp_path / "data"
    data.mkdir()
    for out, extra, what in ((nets_dir / "highd_test-synthetic" / "res", (), "scenario"),
                             (nets_dir / "elsewhere", (), "cache"),
                             (data / "res", ("--data-dir", str(data)), "data")):
        code, err = cli_here(capsys, "run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "1",
                             "--out", str(out), *extra)
        line = one_line(err)
        assert code == 2 and what in line and str(out) in line, line
        assert not out.exists()


# ------------------------------------------------------------------ file names carry the whole key

def test_record_names_carry_the_scenario_and_explain_finds_paper_records(tmp_path: Path) -> None:
    from sil_sumo.commands.explain import find_record_file
    from sil_sumo.episode.recorder import episode_stem, fcd_path

    a = EpisodeSpec("highd_25", "l2r", "replay", "sil", 0, 3, record_dir=str(tmp_path))
    b = EpisodeSpec("ngsim_us101", "l2r", "replay", "sil", 0, 3, record_dir=str(tmp_path))
    assert episode_stem(a, "strict") != episode_stem(b, "strict")
    assert fcd_path(a, "strict") != fcd_path(b, "strict")
    ext = EpisodeSpec(str(tmp_path / "my scen.toml"), "l2r", "replay", "sil", 0, 3)
    assert "/" not in episode_stem(ext, "strict")
    (tmp_path / "explanations").mkdir()
    f = tmp_path / "explanations" / (episode_stem(a, "paper") + ".jsonl")
    f.write_text(json.dumps({"t": 1.0}) + "\n")
    assert find_record_file(tmp_path, 3, None, None) == f


def test_a_scenario_folder_is_never_written_through_a_link(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    from highd_small import write_small

    data = tmp_path / "data"
    write_small(data, n=3, frames=20)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "scen").symlink_to(elsewhere)
    code, err = cli_here(capsys, "convert", "highd", "--data-dir", str(data), "--recording", "25",
                         "--out", str(tmp_path / "scen"), "--no-check")
    assert code == 2 and "symbolic link" in one_line(err)
    assert (tmp_path / "scen").is_symlink() and list(elsewhere.iterdir()) == []
