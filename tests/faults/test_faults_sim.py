"""Faults in the simulation side: every FCD file written parses,
attach on a lane no car may use is one line."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT
from lxml import etree


def test_every_fcd_file_parses(small_highd: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "sil_sumo", "run", "--scenario", str(small_highd), "--policy", "keep",
                        "--episodes", "2", "--direction", "l2r", "--out", str(out), "--quiet", "--fcd"],
                       capture_output=True, text=True, env=os.environ.copy(), timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("fcd_*.xml"))
    assert len(files) == 2
    for f in files:     # the last one used to stay unclosed (lxml: "AttValue: ' expected")
        root = etree.parse(str(f)).getroot()
        assert root.tag == "fcd-export" and len(root) > 10


def test_attach_on_a_pedestrian_only_edge_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "p.nod.xml").write_text('<nodes><node id="a" x="0" y="0"/><node id="b" x="500" y="0"/></nodes>')
    (tmp_path / "p.edg.xml").write_text('<edges><edge id="ab" from="a" to="b" numLanes="1" speed="3" '
                                        'allow="pedestrian"/></edges>')
    subprocess.run(["netconvert", "-n", "p.nod.xml", "-e", "p.edg.xml", "-o", "p.net.xml"], cwd=tmp_path,
                   check=True, capture_output=True)
    (tmp_path / "p.rou.xml").write_text('<routes><vehicle id="ego" depart="0"><route edges="ab"/></vehicle></routes>')
    (tmp_path / "p.sumocfg").write_text('<configuration><input><net-file value="p.net.xml"/><route-files '
                                        'value="p.rou.xml"/></input><time><end value="100"/></time></configuration>')
    r = subprocess.run([sys.executable, "-m", "sil_sumo", "attach", "--sumocfg", str(tmp_path / "p.sumocfg"),
                        "--vehicle", "ego", "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "not allowed to depart on any lane of edge 'ab'" in r.stderr
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ the gym env refuses what it cannot do

def test_one_live_env_per_process_and_checked_actions_and_seeds(small_highd: Path) -> None:
    import numpy as np

    from sil_sumo.envs.highway import HighwayReplayEnv

    env = HighwayReplayEnv(scenario=str(small_highd), direction="l2r")
    other = HighwayReplayEnv(scenario=str(small_highd), direction="r2l")
    try:
        env.reset(seed=1)
        with pytest.raises(RuntimeError, match="another env is live in this process.*AsyncVectorEnv"):
            other.reset(seed=1)
        for seed in (2**40, -1):
            with pytest.raises(ValueError, match="seed must be an integer in"):
                env.reset(seed=seed)
        env.reset(seed=3)
        for bad in (1.5, "1", 3, True):
            with pytest.raises(ValueError, match="not in Discrete"):
                env.step(bad)
        env.step(np.int64(0))
    finally:
        env.close()
    other.reset(seed=1)                       # the first one is closed: the second may run
    other.close()
    with pytest.raises(ValueError, match="collision_penalty must be a finite number"):
        HighwayReplayEnv(scenario=str(small_highd), collision_penalty=float("nan"))


def test_an_incomplete_fcd_file_fails_its_episode_as_an_io_error(tmp_path: Path) -> None:
    from sil_sumo.core.spec import EpisodeSpec
    from sil_sumo.episode.recorder import fcd_args
    from sil_sumo.experiments.failures import CAUSE_INPUT, run_spec
    from sil_sumo.metrics import EpisodeResult

    def truncated_fcd(spec):      # SUMO stopped writing half-way (full disk, ulimit -f)
        Path(fcd_args(spec, spec.protocol)[1]).write_text('<fcd-export>\n  <timestep time="0.00">\n    <veh')
        return EpisodeResult(spec.scenario, spec.direction, spec.mode, spec.policy, spec.seed, spec.episode)

    spec = EpisodeSpec("highd_25", "l2r", "replay", "keep", 0, 0, record_dir=str(tmp_path), fcd=True)
    res = run_spec(spec, truncated_fcd)
    assert res.status == "failed" and res.extra["cause"] == CAUSE_INPUT and "FCD output is incomplete" in res.error
    assert not list(tmp_path.glob("*.xml")) and not list(tmp_path.glob(".*part"))
