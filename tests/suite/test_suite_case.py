"""The suite's case model, the family files and their grid expansion (no simulation)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from sil_sumo.core.errors import ScenarioError
from sil_sumo.suite import critical
from sil_sumo.suite.case import transition, transition_duration_s
from sil_sumo.suite.critical import BUILDERS, FamilyParams, case_of, families, load_family

GOOD = """
[family]
name = "lb"
builder = "lead_braking"
seed = 5

[grid]
decel_mps2 = [2.0, 9.0]
thw_s = [0.8, 1.6, 3.0]

[fixed]
ego_speed_kmh = 100

[map]
x = "thw_s"
y = "decel_mps2"
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "fam.toml"
    p.write_text(text)
    return p


def test_transition_shapes_start_at_0_end_at_1_and_are_monotone() -> None:
    for shape in ("linear", "cubic", "sinusoidal"):
        us = [i / 20 for i in range(21)]
        vals = [transition(shape, u) for u in us]
        assert vals[0] == 0.0 and vals[-1] == pytest.approx(1.0)
        assert all(b >= a for a, b in zip(vals, vals[1:]))
    assert transition("step", 0.0) == 1.0
    # sinusoidal peaks at pi/2 x the mean rate: slope at u = 0.5
    h = 1e-6
    assert (transition("sinusoidal", 0.5 + h) - transition("sinusoidal", 0.5 - h)) / (2 * h) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError):
        transition("zigzag", 0.5)


def test_transition_durations_by_rate_time_and_distance() -> None:
    assert transition_duration_s("rate", 2.0, 3.5, 30.0) == pytest.approx(1.75)     # 3.5 m at 2 m/s
    assert transition_duration_s("time", 4.0, 3.5, 30.0) == 4.0
    assert transition_duration_s("distance", 60.0, 3.5, 30.0) == pytest.approx(2.0)  # 60 m at 30 m/s


def test_grid_expands_in_file_order_with_ids_and_params(tmp_path: Path, nets_dir: Path) -> None:
    fam = load_family(_write(tmp_path, GOOD))
    assert fam.size == 6 and (fam.map_x, fam.map_y) == ("thw_s", "decel_mps2")
    case = case_of(fam, 4)
    # product order: decel (outer) x thw (inner): index 4 = decel 9, thw 1.6
    assert case.id == "lb/004" and case.param_dict == {"decel_mps2": 9.0, "thw_s": 1.6}
    v = 100 / 3.6
    lead = case.actors[0]
    assert lead.start.ds_m == pytest.approx(1.6 * v + critical.CAR_LENGTH_M)   # bumper gap = thw x v
    assert lead.maneuvers[0].action.value == 9.0 and case.seed == 5
    assert case.ego.start.speed_mps == pytest.approx(v)
    assert Path(case.road.net_file).is_file()
    with pytest.raises(ScenarioError, match="case 6 does not exist"):
        case_of(fam, 6)


@pytest.mark.parametrize("change, message", [
    ('builder = "lead_braking"', None),
    ('builder = "nope"', r"\[family\] builder: must be one of"),
    ("thw_s = [0.8, 1.6, 3.0]", None),
    ("thw_s = [0.8, 1.6, 9.0]", r"\[grid\] thw_s\[2\]: 9.0 is outside"),
    ("thw_s = [0.8, 1.6, 3.0]\nttc_s = [1.0]", r"\[grid\] ttc_s: builder lead_braking reads no such parameter"),
    ("ego_speed_kmh = 100", None),
    ('ego_speed_kmh = "fast"', r"\[fixed\] ego_speed_kmh: expected a finite number"),
    ('x = "thw_s"', None),
    ('x = "speed"', r"\[map\] x: 'speed' is not a grid parameter"),
    ("seed = 5", None),
    ("seed = -1", r"\[family\] seed"),
])
def test_bad_family_files_name_file_and_key(tmp_path: Path, change: str, message: str | None) -> None:
    key = change.split(" =")[0].split("\n")[0]
    line = next(l for l in GOOD.splitlines() if l.startswith(key + " ="))
    path = _write(tmp_path, GOOD.replace(line, change))
    if message is None:
        load_family(path)
        return
    with pytest.raises(ScenarioError, match=message) as err:
        load_family(path)
    assert str(path) in str(err.value)


def test_unknown_section_and_key(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"unknown section \[extra\]"):
        load_family(_write(tmp_path, GOOD + "\n[extra]\na = 1\n"))
    with pytest.raises(ScenarioError, match=r"\[road\] width: unknown key"):
        load_family(_write(tmp_path, GOOD + "\n[road]\nwidth = 3.0\n"))


def test_the_shipped_suite_has_six_families_and_300_cases() -> None:
    fams = families()
    builders = {f.builder for f in fams}
    assert builders == set(BUILDERS)          # every builder is used by a shipped family
    assert len(fams) >= 6 and sum(f.size for f in fams) >= 300
    for f in fams:                              # every grid parameter is one its builder reads
        reads = BUILDERS[f.builder][1]
        assert all(k in reads for k, _ in f.grid) and all(k in FamilyParams.__dataclass_fields__ for k in reads)


def test_desired_speed_is_a_row_input_only_when_it_differs() -> None:
    from sil_sumo.commands.run import desired_speed_inputs
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.core.spec import EpisodeSpec
    from sil_sumo.episode.protocol import spec_scenario

    sc = load_scenario("highd_25")
    assert desired_speed_inputs(sc, None) == {} and desired_speed_inputs(sc, 110.0) == {}
    assert desired_speed_inputs(sc, 130.0) == {"desired_speed_kmh": 130.0}
    with pytest.raises(ScenarioError.__mro__[1], match="outside"):
        desired_speed_inputs(sc, 500.0)
    plain = EpisodeSpec("highd_25", "l2r", "replay", "sil", 0, 0)
    fast = EpisodeSpec("highd_25", "l2r", "replay", "sil", 0, 0, inputs=(("desired_speed_kmh", 130.0),))
    assert spec_scenario(sc, plain).longitudinal.desired_speed_mps == sc.longitudinal.desired_speed_mps
    assert spec_scenario(sc, fast).longitudinal.desired_speed_mps == pytest.approx(130 / 3.6)


def test_progress_reference_distance_by_hand() -> None:
    from sil_sumo.metrics import free_distance_m, row_progress

    # 20 -> 30 m/s at 3 m/s^2: 3.33 s and 83.3 m, then 6.67 s at 30 m/s: 200 m.
    assert free_distance_m(20.0, 10.0, 30.0) == pytest.approx(283.33, abs=0.01)
    assert free_distance_m(30.0, 10.0, 30.0) == pytest.approx(300.0)
    assert free_distance_m(36.0, 1.0, 30.0) == pytest.approx(36.0 * 0.75 - 4.0 * 0.75 ** 2 + 30.0 * 0.25)  # 8 m/s^2 down
    row = {"protocol": "strict", "time_s": 10.0, "start_speed_mps": 20.0, "distance_m": 141.665,
           "inputs": {"desired_speed_kmh": 108.0}}
    assert row_progress(row) == pytest.approx(0.5, abs=1e-4)
    assert math.isnan(row_progress({**row, "protocol": "paper"}))
