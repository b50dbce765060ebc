"""Faults and bad input of ``convert``: never delete what the
converter did not write; bad cells and bad scenario files give one line and exit 2."""
from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest
from helpers import ROOT
from highd_small import write_small

from converters.scenario_files import MARKER_FILE
from sil_sumo import cli
from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.scenario import load_scenario


@pytest.fixture(autouse=True)
def no_data_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SIL_SUMO_DATA", raising=False)


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    d = tmp_path / "data"
    write_small(d, n=3, frames=20)
    return d


def convert(data: Path, out: Path | str, *extra: str) -> int:
    return cli.main(["convert", "highd", "--data-dir", str(data), "--recording", "25",
                     "--out", str(out), "--no-check", *extra])


def one_line_error(capsys: pytest.CaptureFixture) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_out_is_the_data_folder(data: Path, capsys: pytest.CaptureFixture) -> None:
    (data / "notes.txt").write_text("x")
    before = sorted(p.name for p in data.iterdir())
    assert convert(data, data) == 2
    assert "holds the input data" in one_line_error(capsys)
    assert sorted(p.name for p in data.iterdir()) == before


def test_out_is_a_parent_of_the_data(data: Path, capsys: pytest.CaptureFixture) -> None:
    assert convert(data, data.parent) == 2
    assert "holds the input data" in one_line_error(capsys)
    assert (data / "25_tracks.csv").is_file()


def test_out_is_the_current_folder(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("x")
    monkeypatch.chdir(work)
    assert convert(data, ".") == 2
    assert "current folder" in one_line_error(capsys)
    assert (work / "keep.txt").is_file()


def test_out_is_a_file(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    assert convert(data, f) == 2
    assert "existing file" in one_line_error(capsys)
    assert f.read_text() == "keep me"


def test_foreign_folder_kept_own_folder_replaced(data: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("x")
    assert convert(data, foreign) == 2
    assert MARKER_FILE in one_line_error(capsys)
    assert (foreign / "thesis.tex").is_file()
    own = tmp_path / "own"
    assert convert(data, own) == 0 and (own / MARKER_FILE).is_file()
    assert convert(data, own) == 0 and (own / "tracks.parquet").is_file()   # its own: replaced
    # An older converter's folder (no marker, only its own files) is still replaced.
    (own / MARKER_FILE).unlink()
    assert convert(data, own) == 0 and (own / MARKER_FILE).is_file()
    # A stranger's file dropped into it makes it foreign.
    (own / MARKER_FILE).unlink()
    (own / "mine.txt").write_text("x")
    assert convert(data, own) == 2 and (own / "mine.txt").is_file()


@pytest.mark.parametrize("name", ["", "../x", "a/b", ".."])
def test_scenario_name_validated(tmp_path: Path, name: str) -> None:
    text = (ROOT / "scenarios" / "highd_25.toml").read_text().replace('name = "highd_25"', f'name = "{name}"')
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"s\.toml: \[scenario\] name"):
        load_scenario(path)


@pytest.mark.parametrize("key,value", [("time_limit_s", "nan"), ("time_limit_s", "inf"),
                                       ("track_length_m", "-inf")])
def test_scenario_non_finite_refused(tmp_path: Path, key: str, value: str) -> None:
    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    import re
    text = re.sub(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.M)
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=rf"\[episode\] {key}: expected a finite number"):
        load_scenario(path)


def test_out_under_a_file(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert convert(data, f / "sub") == 2
    assert "which is a file" in one_line_error(capsys) and f.read_text() == "x"


def test_full_disk_is_one_line_exit_1(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from converters import scenario_files

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp_path / "out" / "tracks.parquet"))

    monkeypatch.setattr(scenario_files, "write_tracks", full)
    assert convert(data, tmp_path / "out") == 1
    assert "No space left on device" in one_line_error(capsys)
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.tmp-*"))


# ------------------------------------------------------------------ point 6: bad cells (HighD)

def _set_cell(path: Path, line: int, column: str, value: str) -> None:
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    df.loc[line - 2, column] = value
    df.to_csv(path, index=False)


@pytest.mark.parametrize("file,column,value,message", [
    ("25_tracks.csv", "x", "inf", "not a finite number: inf"),
    ("25_tracks.csv", "x", "1e300", "position 1e+300 m is outside the plausible range"),
    ("25_tracks.csv", "width", "-18.8", "vehicle length -18.8 m is not in (0, 40] m"),
    ("25_tracksMeta.csv", "height", "-1.9", "vehicle width -1.9 m is not in (0, 5] m"),
])
def test_highd_bad_cell_one_line(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                 file: str, column: str, value: str, message: str) -> None:
    _set_cell(data / file, 3, column, value)
    out = tmp_path / "out"
    assert convert(data, out) == 2
    err = one_line_error(capsys)
    assert f"{file}, line 3, column '{column}': {message}" in err, err
    assert not out.exists() and not list(tmp_path.glob(".out.tmp-*"))


def test_highd_frame_rate_that_does_not_fit_the_duration(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = tmp_path / "data"
    write_small(data, n=3, frames=200)
    _set_cell(data / "25_recordingMeta.csv", 2, "frameRate", "30")
    assert convert(data, tmp_path / "out") == 2
    assert "column 'frameRate': frameRate 30 Hz makes the frames span" in one_line_error(capsys)


# ------------------------------------------------------------------ point 6: NGSIM units and periods

def test_ngsim_in_metres_refused(tmp_path: Path) -> None:
    from ngsim_small import small_rows, write_raw

    from converters import ngsim
    from converters.errors import DatasetError

    rows = small_rows()
    for r in rows:
        for k in ("Local_X", "Local_Y", "v_Length", "v_Width"):
            r[k] = round(r[k] * 0.3048, 3)
    path = write_raw(tmp_path / "trajectories-0750am-0805am.txt", rows)
    with pytest.raises(DatasetError, match=r"look like metres, not feet \(median car length 4\.57, lane spacing 3\.66"):
        ngsim.read_us101(path)
    ngsim.read_us101(write_raw(tmp_path / "feet.txt", small_rows()))     # the same in feet reads


def test_ngsim_two_periods_in_one_raw_file_refused(tmp_path: Path) -> None:
    from ngsim_small import T0750_MS, small_rows, vehicle_rows, write_raw

    from converters import ngsim
    from converters.errors import DatasetError

    later = T0750_MS + 15 * 60 * 1000        # 08:05, the next period
    rows = small_rows() + [r for v in (11, 12, 13) for r in vehicle_rows(v, 2 + v % 3, 30, f0=9000, t0_ms=later)]
    path = write_raw(tmp_path / "two.txt", rows)
    with pytest.raises(DatasetError, match=r"vehicles of 2 US-101 periods in one raw file") as e:
        ngsim.read_us101(path)
    assert e.value.line == len(small_rows()) + 1 and e.value.column == "Global_Time"


def test_ngsim_inf_refused(tmp_path: Path) -> None:
    from ngsim_small import small_rows, write_raw

    from converters import ngsim
    from converters.errors import DatasetError

    rows = small_rows()
    rows[4]["Local_Y"] = float("inf")
    with pytest.raises(DatasetError, match="implausible value inf") as e:
        ngsim.read_us101(write_raw(tmp_path / "inf.txt", rows))
    assert (e.value.line, e.value.column) == (5, "Local_Y")


# ------------------------------------------------------------------ physical plausibility

def _edit(path: Path, fn) -> None:
    df = pd.read_csv(path, dtype=str, keep_default_na=False)
    fn(df)
    df.to_csv(path, index=False)


def _x_of(df, vid: int, fn) -> None:
    m = df["id"] == str(vid)
    x = df.loc[m, "x"].astype(float).to_numpy()
    df.loc[m, "x"] = [repr(float(v)) for v in fn(x)]


@pytest.mark.parametrize("tracks, meta, message", [
    ("both files", None, "outside the 64-bit integer range"),
    (lambda d: d.__setitem__("id", d["id"].replace("1", "0")), lambda d: d.__setitem__("id", d["id"].replace("1", "0")),
     "HighD ids are >= 1"),
    (lambda d: _x_of(d, 2, lambda x: x[0] - (x - x[0])), None, "drives backwards"),
    (lambda d: _x_of(d, 2, lambda x: x + (x > x[9] + 0.01) * 150.0), None, "faster than 70 m/s"),
    (lambda d: d.__setitem__("xVelocity", d["xVelocity"].where(d["id"] != "2", "-26.0")), None, "flipped sign"),
    (None, lambda d: d.__setitem__("numFrames", d["numFrames"].where(d["id"] != "2", "99")),
     "numFrames 99, but 25_tracks.csv has"),
])
def test_highd_implausible_motion_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture, tracks, meta,
                                             message: str) -> None:
    data = tmp_path / "data"
    write_small(data, n=3, frames=20)
    if tracks is not None:
        if "64-bit" in message:
            for name in ("25_tracks.csv", "25_tracksMeta.csv"):
                _edit(data / name, lambda d: d.__setitem__("id", d["id"].replace("1", str(2**63 + 5))))
        else:
            _edit(data / "25_tracks.csv", tracks)
    if meta is not None:
        _edit(data / "25_tracksMeta.csv", meta)
    assert convert(data, tmp_path / "out") == 2
    assert message in one_line_error(capsys)


def test_highd_persistent_overlap_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = tmp_path / "data"
    write_small(data, n=3, frames=60)
    tr = pd.read_csv(data / "25_tracks.csv")
    one = tr[tr["id"] == 1].assign(id=3)
    pd.concat([tr[tr["id"] != 3], one]).to_csv(data / "25_tracks.csv", index=False)
    tm = pd.read_csv(data / "25_tracksMeta.csv")
    row = tm[tm["id"] == 1].assign(id=3)
    pd.concat([tm[tm["id"] != 3], row]).to_csv(data / "25_tracksMeta.csv", index=False)
    assert convert(data, tmp_path / "out") == 2
    assert "vehicles 1 and 3 overlap in one lane for 60 frames" in one_line_error(capsys)


def test_highd_trailing_blank_line_is_no_row(data: Path, tmp_path: Path) -> None:
    p = data / "25_tracks.csv"
    p.write_text(p.read_text() + "\n\n")
    assert convert(data, tmp_path / "out") == 0


def test_a_cached_scenario_of_another_recording_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture) -> None:
    nets = tmp_path / "nets"
    monkeypatch.setenv("SIL_SUMO_NETS", str(nets))
    data = tmp_path / "data"
    write_small(data, recording=26, n=3, frames=20)
    assert cli.main(["convert", "highd", "--data-dir", str(data), "--recording", "26",
                     "--out", str(nets / "highd_25"), "--no-check"]) == 0
    capsys.readouterr()
    code = cli.main(["run", "--scenario", "highd_25", "--data-dir", str(data), "--policy", "keep",
                     "--episodes", "1", "--out", str(tmp_path / "res")])
    assert code == 2 and "holds HighD recording 26, not 25" in one_line_error(capsys)


def _first_vehicle(rows: list[dict], **change) -> None:
    v = rows[0]["Vehicle_ID"]
    for r in rows:
        if r["Vehicle_ID"] == v:
            r.update({k: f(r) if callable(f) else f for k, f in change.items()})


@pytest.mark.parametrize("edit, message", [
    (lambda rows: _first_vehicle(rows, Vehicle_ID=2**70), "outside the 64-bit integer range"),
    (lambda rows: _first_vehicle(rows, Vehicle_ID=0), "NGSIM ids are >= 1"),
    (lambda rows: _first_vehicle(rows, Total_Frames=999), "Total_Frames 999"),
    (lambda rows: rows[3].update(Global_Time=rows[3]["Global_Time"] + 5000), "Global_Time does not advance"),
    (lambda rows: _first_vehicle(rows, Local_Y=lambda r: 2000.0 - r["Local_Y"]), "drives backwards"),
])
def test_ngsim_implausible_tracks_are_refused(tmp_path: Path, edit, message: str) -> None:
    from ngsim_small import small_rows, write_raw

    from converters import ngsim
    from converters.errors import DatasetError

    rows = small_rows()
    edit(rows)
    with pytest.raises(DatasetError, match=message):
        ngsim.read_us101(write_raw(tmp_path / "bad.txt", rows))
