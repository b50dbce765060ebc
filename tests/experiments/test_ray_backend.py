"""The Ray backend runs the same episodes as the local one, with identical rows."""
from __future__ import annotations

import pytest
from helpers import ROOT

from sil_sumo.experiments.batch import execute, plan
from sil_sumo.experiments.store import ResultStore

pytestmark = pytest.mark.e2e


def test_ray_rows_identical_to_local(small_highd, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is the optional distributed backend (pip install -e '.[ray]')")
    specs = plan(str(small_highd), "keep", ["l2r"], "replay", [7], 2)
    local, remote = ResultStore(tmp_path / "local"), ResultStore(tmp_path / "ray")
    execute(specs, local)
    try:
        execute(specs, remote, backend="ray", workers=2)
    finally:
        ray.shutdown()

    def norm(store):
        return sorted(tuple(sorted((k, str(v)) for k, v in r.items() if k != "wall_s")) for r in store.all_rows())

    assert len(remote.all_rows()) == 2 and all(r["status"] == "ok" for r in remote.all_rows())
    assert norm(local) == norm(remote)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    import socket

    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_ray_real_cluster_through_its_address(small_highd, tmp_path):
    """A real head (`ray start --head`), the CLI through `--backend ray --ray-address`, rows
    equal to the local backend's; the head is always stopped. ~30-60 s (Ray start-up)."""
    import json
    import os
    import shutil
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    pytest.importorskip("ray", reason="Ray is a test dependency")
    ray_bin = shutil.which("ray")
    assert ray_bin, "the ray command is not installed"
    root = ROOT
    port = _free_port()
    # The workers are started by the head: they get this checkout and the session's caches
    # from the head's environment (not from the driver's).
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
           "RAY_USAGE_STATS_ENABLED": "0"}
    temp = Path("/tmp") / f"ray_t13_{port}"      # short: Ray's socket paths are length-limited
    # --block keeps `ray start` in the foreground: ending it (its own process group) ends this
    # head's processes only; `ray stop` would end every Ray instance on the machine.
    start = [ray_bin, "start", "--head", "--block", f"--port={port}", "--num-cpus=1",
             "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}",
             "--node-ip-address=127.0.0.1"]
    head = subprocess.Popen(start, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.time() + 120
        while not _listening(port):
            assert head.poll() is None, "ray start --head exited"
            assert time.time() < deadline, "the Ray head did not come up within 120 s"
            time.sleep(0.5)
        common = ["run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "1",
                  "--direction", "l2r", "--seeds", "5", "--quiet"]
        remote = subprocess.run([sys.executable, "-m", "sil_sumo", *common, "--out", str(tmp_path / "ray"),
                                 "--backend", "ray", "--ray-address", f"127.0.0.1:{port}"],
                                env=env, capture_output=True, text=True, timeout=300, cwd=root)
        assert remote.returncode == 0, remote.stderr[-3000:]
        local = subprocess.run([sys.executable, "-m", "sil_sumo", *common, "--out", str(tmp_path / "local")],
                               env=env, capture_output=True, text=True, timeout=300, cwd=root)
        assert local.returncode == 0, local.stderr[-3000:]
    finally:
        head.terminate()                      # ray start --block stops its head processes
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(head.pid, signal.SIGKILL)   # whatever of this head is left, nothing else
        except ProcessLookupError:
            pass
        head.wait()
        shutil.rmtree(temp, ignore_errors=True)

    def rows(d):
        out = []
        for line in (d / "episodes.jsonl").read_text().splitlines():
            r = json.loads(line)
            r.pop("wall_s")
            out.append(r)
        return out

    got, want = rows(tmp_path / "ray"), rows(tmp_path / "local")
    assert len(got) == 1 and got[0]["status"] == "ok"
    assert got == want


def test_a_wrong_ray_address_fails_fast_with_one_line(tmp_path, monkeypatch):
    import time

    import pytest

    from sil_sumo.core.errors import SilSumoError
    from sil_sumo.experiments.batch import execute, plan
    from sil_sumo.experiments.store import ResultStore

    monkeypatch.setenv("SIL_SUMO_RAY_TIMEOUT_S", "2")
    specs = plan("s", "keep", ["l2r"], "replay", [0], 1)
    for address in ("127.0.0.1:1",):     # nothing listening (Ray itself retries it for minutes)
        t0 = time.monotonic()
        with pytest.raises(SilSumoError, match=rf"--ray-address {address}: no Ray head answers within 2 s"):
            execute(specs, ResultStore(tmp_path / address.replace(":", "_")), backend="ray", ray_address=address)
        assert time.monotonic() - t0 < 10.0
