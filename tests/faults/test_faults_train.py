"""Training refuses NaN or out-of-range options before any work, never saves non-finite weights
or an accuracy it did not measure, leaves no temporary behind; a malformed checkpoint is one
line naming the file and the field."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
from helpers import one_line

from sil_sumo.core.errors import SilSumoError
from sil_sumo.policies.checkpoint import build, load_checkpoint, save_checkpoint
from sil_sumo.training.bc import classification_report


@pytest.mark.parametrize("option, value", [("--class-weight-power", "nan"), ("--class-weight-power", "-1"),
                                           ("--horizon", "nan"), ("--horizon", "inf"), ("--seed", "-1")])
def test_bad_training_options_are_refused_at_once(option: str, value: str, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture) -> None:
    from sil_sumo.cli import main

    monkeypatch.setenv("SIL_SUMO_MODELS", str(tmp_path / "models"))
    monkeypatch.setenv("SIL_SUMO_NETS", str(tmp_path / "nets"))    # nothing may be converted either
    code = main(["train", "--policy", "dnnil", "--scenario", "highd_25", "--epochs", "1", option, value])
    assert code == 2 and option in one_line(capsys.readouterr().err)
    assert not (tmp_path / "models").exists() and not (tmp_path / "nets").exists()


def test_train_out_on_a_folder_is_refused_and_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture) -> None:
    from sil_sumo.cli import main

    monkeypatch.setenv("SIL_SUMO_NETS", str(tmp_path / "nets"))
    out = tmp_path / "ckpt"
    out.mkdir()
    code = main(["train", "--policy", "dnnil", "--scenario", "highd_25", "--epochs", "1", "--out", str(out)])
    assert code == 2 and "is a folder" in one_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt"]


def test_non_finite_weights_are_never_saved(tmp_path: Path) -> None:
    model = build("dnnil", {"n_in": 4, "hidden": [8]})
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    path = tmp_path / "m.pt"
    with pytest.raises(SilSumoError, match="non-finite weights"):
        save_checkpoint(path, "dnnil", model, {"n_in": 4, "hidden": [8]})
    assert list(tmp_path.iterdir()) == []


def test_an_accuracy_without_held_out_pairs_is_not_measured() -> None:
    import numpy as np

    assert classification_report(np.array([], int), np.array([], int))["accuracy"] is None


@pytest.mark.parametrize("payload, field", [
    ([1, 2], "holds a list"),
    ({"kind": "dnnil", "state_dict": {}, "model_args": "x"}, "field 'model_args': expected dict"),
    ({"kind": "resnet", "state_dict": {}, "model_args": {}}, "field 'kind': unknown model kind"),
    ({"kind": "dnnil", "state_dict": {}, "model_args": {"n_in": 4, "widths": [3]}}, "field 'model_args'"),
])
def test_a_malformed_checkpoint_is_one_line_naming_the_field(tmp_path: Path, payload, field: str) -> None:
    path = tmp_path / "bad.pt"
    torch.save(payload, path)
    with pytest.raises(SilSumoError, match=rf"bad\.pt: .*{field}"):
        load_checkpoint(path)
