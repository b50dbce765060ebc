"""One exception root and one end-reason enum (sil_sumo.core.errors, sil_sumo.core.names)."""
from __future__ import annotations

import json

import pytest

from converters.errors import DatasetError, OutputRefused
from converters.netbuild import NetconvertError
from sil_sumo.cli import USER_ERRORS
from sil_sumo.core.errors import EpisodeError, NoEntryGapError, SilSumoError
from sil_sumo.core.names import FAILURE_ENDS, EndReason
from sil_sumo.experiments.failures import CAUSE_EPISODE, CAUSE_INPUT, failure_cause
from sil_sumo.suite.alks import Unsupported


@pytest.mark.parametrize("cls, builtin", [(DatasetError, ValueError), (OutputRefused, ValueError),
                                          (NetconvertError, RuntimeError), (NoEntryGapError, RuntimeError),
                                          (Unsupported, Exception)])
def test_every_project_error_is_a_sil_sumo_error_and_keeps_its_builtin_base(cls, builtin) -> None:
    exc = cls("x")
    assert isinstance(exc, SilSumoError) and isinstance(exc, builtin)
    assert isinstance(exc, USER_ERRORS)   # the CLI reports each as one line, exit 2


def test_an_episode_error_is_the_episodes_failure_and_bad_input_is_the_inputs() -> None:
    assert failure_cause(NoEntryGapError("no free entry gap at t=1.00 s in any lane")) == CAUSE_EPISODE
    assert isinstance(NoEntryGapError("x"), EpisodeError)
    assert failure_cause(DatasetError("bad", "f.csv", 3, "x")) == CAUSE_INPUT
    assert failure_cause(ZeroDivisionError()) == CAUSE_EPISODE


def test_end_reasons_are_their_stored_strings() -> None:
    assert [e.value for e in EndReason] == ["collision", "off_road", "track_length", "time_limit", "data_end",
                                            "no_reentry", "stopped"]
    for e in EndReason:
        assert e == e.value and f"{e}" == e.value and json.dumps(e) == json.dumps(e.value)
        assert EndReason(e.value) is e
    assert "collision" in FAILURE_ENDS and "track_length" not in FAILURE_ENDS
