"""Every section of a scenario file is range-checked: one line naming the file, section and
key, exit 2, before anything is converted or run."""
from __future__ import annotations

from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.core.errors import ScenarioError
from sil_sumo.core.scenario import load_scenario


def scenario_with(tmp_path: Path, section: str, line: str) -> Path:
    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    if f"[{section}]" in text:
        text = text.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1)
    else:
        text += f"\n[{section}]\n{line}\n"
    key = line.split("=")[0].strip()
    lines = text.splitlines()
    # drop the file's own value of the key in that section (the first one after the header wins otherwise)
    out, in_sec, seen = [], False, False
    for x in lines:
        if x.startswith("["):
            in_sec = x.strip() == f"[{section}]"
        if in_sec and x.split("=")[0].strip() == key:
            if seen:
                continue
            seen = True
        out.append(x)
    p = tmp_path / "s.toml"
    p.write_text("\n".join(out) + "\n")
    return p


@pytest.mark.parametrize("section, line", [
    ("data", "synthetic_seed = -5"), ("data", "synthetic_seed = 2147483648"),
    ("data", "synthetic_seed = 100000000000000000000"),
    ("data", "synthetic_duration_s = 0"), ("data", "synthetic_duration_s = -10"),
    ("data", "synthetic_duration_s = 1e12"),
    ("traffic", "thinning_seed = -3"),
    ("episode", "entry_margin_m = 5000"),
    ("av", "length_m = -1"), ("av", "max_speed_mps = 1e9"),
])
def test_out_of_range_values_name_their_key(tmp_path: Path, section: str, line: str) -> None:
    path = scenario_with(tmp_path, section, line)
    key = line.split("=")[0].strip()
    with pytest.raises(ScenarioError, match=rf"s\.toml: \[{section}\] {key}: "):
        load_scenario(path)


def test_cli_out_of_range_seed_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from sil_sumo.cli import main

    path = scenario_with(tmp_path, "data", "synthetic_seed = -5")
    code = main(["run", "--scenario", str(path), "--policy", "keep", "--episodes", "1", "--out",
                 str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "[data] synthetic_seed" in err
