"""``python -m sil_sumo attach`` on studies not made by our converters (own processes: libsumo is
one simulation per process): metrics and explanations written, libsumo and traci agree, bad
input exits 2 with one line and leaves nothing behind."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.plugin.studies import grid_study, merge_study

pytestmark = pytest.mark.e2e


def _attach(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sil_sumo", "attach", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def merge(tmp_path_factory: pytest.TempPathFactory):
    return merge_study(tmp_path_factory.mktemp("attach_merge"))


def _read(out: Path) -> tuple[dict, list[dict]]:
    metrics = json.loads((out / "metrics.json").read_text())
    steps = [json.loads(ln) for ln in (out / "explanations.jsonl").read_text().splitlines()]
    assert not list(out.glob("*.tmp"))
    return metrics, steps


def test_attach_libsumo_and_traci_agree(merge, tmp_path: Path) -> None:
    runs = {}
    for backend in ("libsumo", "traci"):
        out = tmp_path / backend
        done = _attach("--sumocfg", str(merge.sumocfg), "--vehicle", "ego", "--out", str(out),
                       *(["--traci"] if backend == "traci" else []), cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert "ego: arrived" in done.stdout
        runs[backend] = _read(out)
    (m, steps), (m2, steps2) = runs["libsumo"], runs["traci"]
    assert m["end_reason"] == "arrived" and m["collided"] is False
    assert m["collisions"] == [] and m["overlaps"] == []
    assert m["distance_m"] > 4000 and m["time_s"] > 100 and m["lane_changes"] >= 1
    assert m["min_gap_m"] > 0
    assert m["mean_speed_mps"] == pytest.approx(m["distance_m"] / m["time_s"])
    # One JSON line per controlled step (+ the terminal one), each with its explanation.
    assert len(steps) == m["steps"] + 1 and steps[-1]["status"] == "arrived"
    assert all(s["explanation"] and "decision" in s for s in steps[:-1])
    # The same study through a traci socket gives the same run.
    assert {k: m[k] for k in ("distance_m", "time_s", "lane_changes", "steps")} == \
        {k: m2[k] for k in ("distance_m", "time_s", "lane_changes", "steps")}
    assert [s["lane_action"] for s in steps[:-1]] == [s["lane_action"] for s in steps2[:-1]]


def _attach_here(*args: str) -> int:
    """The CLI in this process (faster than a subprocess; each run closes its simulation)."""
    from sil_sumo.cli import main

    return main(["attach", *args])


def test_attach_grid_until(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    study = grid_study(tmp_path / "grid")
    out = tmp_path / "out"
    code = _attach_here("--sumocfg", str(study.sumocfg), "--vehicle", "ego", "--until", "150",
                        "--out", str(out), "--rules", str(ROOT / "rules" / "sil_rules.pl"))
    assert code == 0, capsys.readouterr().err
    m, steps = _read(out)
    assert m["end_reason"] == "until" and m["end_time_s"] == pytest.approx(150.0)
    assert m["time_s"] == pytest.approx(150.0 - m["depart_time_s"]) and not m["collided"]
    assert steps[-1]["t"] == pytest.approx(150.0) and steps[-1]["status"] == "driving"


@pytest.mark.parametrize("case", ["missing_cfg", "unknown_vehicle", "broken_cfg", "bad_rules", "gui_no_display"])
def test_attach_bad_input(merge, tmp_path: Path, case: str, capfd: pytest.CaptureFixture,
                          monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    cfg, vehicle, extra = str(merge.sumocfg), "ego", []
    if case == "missing_cfg":
        cfg, expect = str(tmp_path / "nope.sumocfg"), "nope.sumocfg: no such .sumocfg"
    elif case == "unknown_vehicle":
        vehicle, extra, expect = "no_such_car", ["--until", "30"], "vehicle 'no_such_car' did not depart by t=30 s"
    elif case == "broken_cfg":
        broken = tmp_path / "broken.sumocfg"
        broken.write_text('<configuration><input><net-file value="missing.net.xml"/></input></configuration>')
        cfg, expect = str(broken), "missing.net.xml"
    elif case == "gui_no_display":
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        monkeypatch.setattr(sys, "platform", "linux")
        extra, expect = ["--gui"], "--gui needs a display"
    else:
        bad = tmp_path / "bad.pl"
        bad.write_text("brake(S) :- front_isBusy(S).\n")
        extra, expect = ["--rules", str(bad)], "bad.pl"
    code = _attach_here("--sumocfg", cfg, "--vehicle", vehicle, "--out", str(out), *extra)
    err = capfd.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expect in lines[0], err
    assert not out.exists()


def test_attach_bad_input_in_a_process(tmp_path: Path) -> None:
    """Through ``python -m sil_sumo``: exit code 2, one line, no traceback."""
    done = _attach("--sumocfg", str(tmp_path / "nope.sumocfg"), "--vehicle", "ego", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0
    assert "nope.sumocfg: no such .sumocfg" in done.stderr and "Traceback" not in done.stderr


def test_attach_stops_at_the_study_end(merge, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The study's own --end bounds the run (libsumo would step on past it)."""
    cfg = tmp_path / "short.sumocfg"
    text = merge.sumocfg.read_text().replace('<end value="600"/>', '<end value="60"/>')
    assert '<end value="60"/>' in text
    net_dir = merge.sumocfg.parent
    cfg.write_text(text.replace('value="merge.net.xml"', f'value="{net_dir / "merge.net.xml"}"')
                   .replace('value="merge.rou.xml"', f'value="{net_dir / "merge.rou.xml"}"'))
    out = tmp_path / "out"
    assert _attach_here("--sumocfg", str(cfg), "--vehicle", "ego", "--out", str(out)) == 0
    m, _ = _read(out)
    assert m["end_reason"] == "simulation_end" and m["end_time_s"] == pytest.approx(60.0)
    late = tmp_path / "late.sumocfg"
    late.write_text(cfg.read_text().replace('<end value="60"/>', '<end value="10"/>'))
    assert _attach_here("--sumocfg", str(late), "--vehicle", "ego", "--out", str(tmp_path / "o2")) == 2
    assert "did not depart by the study's end (t=10 s)" in capsys.readouterr().err
