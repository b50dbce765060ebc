"""Neural baselines as policies: decisions, checkpoint lookup, and the CLI end to end."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import run_cli

from sil_sumo.core.decision import EgoState
from sil_sumo.core.params import LongitudinalParams, PerceptionParams
from sil_sumo.core.perception import Ego, Neighbours, perceive
from sil_sumo.policies import make_policy
from sil_sumo.policies.networks import BCMDN, DNNIL
from sil_sumo.policies.neural import NeuralPolicy
from sil_sumo.policies.reference import paper_phase


def _scene():
    nb = Neighbours(np.array([30.0, -25.0]), np.array([0.0, 3.7]), np.array([0, 1]),
                    np.array([20.0, 28.0]), np.full(2, 4.5), np.full(2, 1.8))
    perc = perceive(Ego(27.0, 4.5, 1.8, True, True), nb)
    ego = EgoState(27.0, 1, 3, False, 1, 1, 0.0, 10.0)
    return perc, ego


def test_decision_is_the_networks_lane_action_with_the_paper_phase():
    torch.manual_seed(0)
    model = DNNIL(17)
    with torch.no_grad():
        model.net[-1].bias.copy_(torch.tensor([0.0, 50.0, 0.0]))   # force LLC
    pol = NeuralPolicy("dnnil", model, PerceptionParams(), LongitudinalParams())
    perc, ego = _scene()
    d = pol.decide(perc, ego)
    assert d.lane_action == "LLC" and d.phase == paper_phase(perc, PerceptionParams())
    assert len(d.info["output"]) == 3 and d.info["output"][1] > 0.99


def test_stochastic_mdn_policy_is_seeded_by_reset():
    torch.manual_seed(1)
    pol = NeuralPolicy("bcmdn", BCMDN(17), PerceptionParams(), LongitudinalParams(), stochastic=True)
    perc, ego = _scene()
    pol.reset(11)
    a = [pol.decide(perc, ego).lane_action for _ in range(40)]
    pol.reset(11)
    b = [pol.decide(perc, ego).lane_action for _ in range(40)]
    assert a == b and len(set(a)) > 1


def test_missing_checkpoint_names_the_train_command(small_highd, tmp_path, monkeypatch):
    from sil_sumo.core.errors import SilSumoError
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.policies.neural import load_neural_policy

    monkeypatch.setenv("SIL_SUMO_MODELS", str(tmp_path))
    with pytest.raises(SilSumoError, match="python -m sil_sumo train --policy gail"):
        load_neural_policy("gail", load_scenario(small_highd))
    # The registry only builds: no checkpoint is an error, never a 10-minute training run.
    with pytest.raises(SilSumoError, match="python -m sil_sumo train --policy dnnil"):
        make_policy("dnnil", load_scenario(small_highd))
    assert not any(tmp_path.iterdir())
    with pytest.raises(SilSumoError, match="no such checkpoint"):
        make_policy("dnnil", load_scenario(small_highd), checkpoint=str(tmp_path / "none.pt"))


def cli(*args: str, models: Path) -> subprocess.CompletedProcess:
    return run_cli(*args, env={**os.environ, "SIL_SUMO_MODELS": str(models)})


@pytest.mark.e2e
def test_run_dnnil_trains_first_then_drives(small_highd, tmp_path):
    models = tmp_path / "models"
    out = tmp_path / "run"
    r = cli("run", "--scenario", str(small_highd), "--policy", "dnnil", "--episodes", "1",
            "--direction", "l2r", "--out", str(out), "--quiet", models=models)
    assert r.returncode == 0, r.stderr
    assert "no dnnil checkpoint" in r.stderr and "training one first" in r.stderr
    ckpt = models / "highd_test-synthetic" / "dnnil.pt"
    assert ckpt.is_file()
    meta = torch.load(ckpt, weights_only=True)
    assert meta["train_directions"] == ["l2r"] and len(meta["data_hash"]) == 64
    assert meta["config"]["lr"] == 1e-4 and meta["config"]["batch_size"] == 256
    assert "SR_c (%)" in r.stdout and "dnnil" in r.stdout
    row = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert row["status"] == "ok" and row["policy"] == "dnnil" and row["steps"] > 0
    # A second run loads the checkpoint (no training message).
    r2 = cli("run", "--scenario", str(small_highd), "--policy", "dnnil", "--episodes", "1",
             "--direction", "r2l", "--out", str(out), "--quiet", models=models)
    assert r2.returncode == 0 and "training" not in r2.stderr


@pytest.mark.e2e
def test_train_cli_gail_and_bcmdn_then_run(small_highd, tmp_path):
    models = tmp_path / "models"
    r = cli("train", "--policy", "gail", "--scenario", str(small_highd), "--iterations", "1",
            "--steps-per-iteration", "128", "--seed", "2", "--json", "--quiet", models=models)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["kind"] == "gail" and Path(summary["checkpoint"]).is_file()
    assert set(summary["class_balance"]) == {"LK", "LLC", "RLC"} and summary["n_pairs"] > 10000
    r = cli("train", "--policy", "bcmdn", "--scenario", str(small_highd), "--epochs", "1", models=models)
    assert r.returncode == 0, r.stderr
    assert "held-out accuracy" in r.stdout and "LLC: precision" in r.stdout
    assert "train bcmdn" in r.stderr          # progress bar
    out = tmp_path / "run"
    r = cli("run", "--scenario", str(small_highd), "--policy", "gail", "--episodes", "1",
            "--direction", "l2r", "--out", str(out), "--quiet", models=models)
    assert r.returncode == 0, r.stderr
    assert "training" not in r.stderr and "gail" in r.stdout


def test_train_cli_bad_input_is_one_line_exit_2(tmp_path):
    r = cli("train", "--policy", "dnnil", "--scenario", "highd_25", "--epochs", "0", models=tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == "error: --epochs must be >= 1"
    r = cli("train", "--policy", "dnnil", "--scenario", "no_such_scenario", models=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "no_such_scenario" in r.stderr


@pytest.mark.parametrize("kind", ["dnnil", "bcmdn", "gail"])
def test_numpy_inference_gives_torchs_actions_on_a_held_out_batch(kind):
    """The hot path's numpy twin of each network picks the same action as torch, state by state."""
    from sil_sumo.policies.networks import ActorCritic
    from sil_sumo.policies.numpy_nets import export

    torch.manual_seed(3)
    model = {"dnnil": DNNIL, "bcmdn": BCMDN, "gail": ActorCritic}[kind](17)
    # A few optimiser steps on random targets, so the weights are not at their initial values.
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    x_train = torch.rand(256, 17) * 2 - 1
    y_train = torch.randint(0, 3, (256,))
    for _ in range(20):
        if kind == "bcmdn":
            loss = model.nll(x_train, y_train).mean()
        else:
            logits = model(x_train) if kind == "dnnil" else model(x_train)[0]
            loss = torch.nn.functional.cross_entropy(logits, y_train)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    held_out = (np.random.default_rng(7).random((500, 17), dtype=np.float32) * 2 - 1)
    fast = export(model)
    torch_actions, numpy_actions, diffs = [], [], []
    for s in held_out:
        a_t, out_t = model.act(s)
        a_n, out_n = fast.act(s)
        torch_actions.append(a_t)
        numpy_actions.append(a_n)
        diffs.append(float(np.abs(np.asarray(out_t) - out_n).max()))
    assert numpy_actions == torch_actions
    assert len(set(torch_actions)) > 1          # the batch exercises more than one action
    assert max(diffs) < 1e-4


def test_deterministic_policy_runs_without_torch_in_the_step(monkeypatch):
    """decide() of a deterministic policy never calls the torch module (numpy weights)."""
    torch.manual_seed(0)
    model = DNNIL(17)
    pol = NeuralPolicy("dnnil", model, PerceptionParams(), LongitudinalParams())
    monkeypatch.setattr(model, "act", lambda *a, **k: (_ for _ in ()).throw(AssertionError("torch")))
    perc, ego = _scene()
    assert pol.decide(perc, ego).lane_action in {"LK", "LLC", "RLC"}
