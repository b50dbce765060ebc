"""Scenario definitions: the shipped ones load; bad files give errors naming file and key."""
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.params import KMH
from sil_sumo.core.scenario import available_scenarios, load_scenario


def test_shipped_scenarios_load():
    assert {"highd_25", "ngsim_us101"} <= set(available_scenarios())
    s = load_scenario("highd_25")
    assert s.info.dataset == "highd" and s.info.recording == 25
    assert s.episode.track_length_m == 2100.0           # paper §5: L = 2100 m
    assert s.episode.directions == ("l2r", "r2l")
    assert s.perception.safe_distance_m == 15.0          # C
    assert abs(s.perception.velocity_threshold_mps - 5 * KMH) < 1e-12   # eta_v = 5 km/h
    assert s.longitudinal.kp == 3 and s.lateral.kp == 4  # paper gains
    n = load_scenario("ngsim_us101")
    assert n.info.dataset == "ngsim"


def test_any_highd_recording():
    s = load_scenario("highd_07")
    assert s.info.recording == 7 and s.name == "highd_07"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BASE = '[scenario]\nname = "x"\ndataset = "highd"\n'


@pytest.mark.parametrize("extra, needle", [
    ('[episode]\ntrack_lenght_m = 10\n', "track_lenght_m"),          # unknown key (typo)
    ('[episode]\ntrack_length_m = "far"\n', "track_length_m"),       # wrong type
    ('[episode]\ntrack_length_m = -5\n', "track_length_m"),          # out of range
    ('[episode]\ndirections = ["up"]\n', "directions"),
    ('[episode]\nstart_speed_mps = [30.0, 20.0]\n', "start_speed_mps"),
    ('[perception]\nsafe_distance_m = 0\n', "safe_distance_m"),
    ('[perception]\nradar_range_m = true\n', "radar_range_m"),
    ('[bogus]\nx = 1\n', "bogus"),
    ('[longitudinal]\nkp = "3"\n', "kp"),
    ('[longitudinal]\nmax_decel_mps2 = 0\n', "max_decel_mps2"),
    ('[lateral]\nmax_lateral_speed_mps = -1\n', "max_lateral_speed_mps"),
])
def test_bad_values_name_file_and_key(tmp_path, extra, needle):
    p = _write(tmp_path, BASE + extra)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert str(p) in str(e.value) and needle in str(e.value)


def test_bad_dataset_and_syntax(tmp_path):
    with pytest.raises(ScenarioError, match="dataset"):
        load_scenario(_write(tmp_path, '[scenario]\nname = "x"\ndataset = "waymo"\n'))
    with pytest.raises(ScenarioError, match="bad.toml"):
        load_scenario(_write(tmp_path, '[scenario\nname = '))
    with pytest.raises(ScenarioError, match="no such scenario"):
        load_scenario("does_not_exist")


def test_c_is_one_parameter_that_perception_and_the_controller_read(tmp_path) -> None:
    import dataclasses

    from sil_sumo.core.errors import SilSumoError
    from sil_sumo.core.scenario import load_scenario

    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    assert "safe_distance_m = 15.0" in text
    wider = tmp_path / "wider_c.toml"
    wider.write_text(text.replace("safe_distance_m = 15.0", "safe_distance_m = 22.0", 1))
    sc = load_scenario(wider)
    assert sc.perception.safe_distance_m == sc.longitudinal.critical_distance_m == 22.0
    moved = dataclasses.replace(sc, perception=dataclasses.replace(sc.perception, safe_distance_m=9.0))
    assert moved.longitudinal.critical_distance_m == 9.0
    second = tmp_path / "second_c.toml"
    second.write_text(text + "\n[longitudinal]\ncritical_distance_m = 20.0\n")
    with pytest.raises(SilSumoError, match=r"\[longitudinal\] critical_distance_m: C is one parameter"):
        load_scenario(second)


def test_a_scenario_written_with_save_scenario_reads_back_equal(tmp_path: Path) -> None:
    """Every shipped scenario, and one changed with dataclasses.replace, round-trips through its .toml."""
    import dataclasses

    from sil_sumo.core.scenario import available_scenarios, save_scenario

    for name in available_scenarios():
        s = load_scenario(name)
        back = load_scenario(save_scenario(s, tmp_path / f"{name}.toml"))
        assert dataclasses.replace(back, source=None) == dataclasses.replace(s, source=None)
    s = load_scenario("highd_25")
    changed = dataclasses.replace(s, perception=dataclasses.replace(s.perception, safe_distance_m=22.0),
                                  episode=dataclasses.replace(s.episode, directions=("r2l",)))
    back = load_scenario(save_scenario(changed, tmp_path / "changed.toml"))
    assert back.perception.safe_distance_m == 22.0 and back.longitudinal.critical_distance_m == 22.0
    assert back.episode.directions == ("r2l",)
    with pytest.raises(ScenarioError, match="must end in .toml"):
        save_scenario(s, tmp_path / "x.txt")
