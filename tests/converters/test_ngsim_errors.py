"""Every bad-input case for the NGSIM readers: DatasetError naming file, line, column."""
from __future__ import annotations

from pathlib import Path

import pytest
from ngsim_small import small_rows, vehicle_rows, write_combined, write_raw

from converters import ngsim
from converters.errors import DatasetError


def _raw_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _set_raw_cell(path: Path, line: int, column: str, value: str) -> None:
    lines = _raw_lines(path)
    cells = lines[line - 1].split()
    cells[ngsim.RAW_COLUMNS.index(column)] = value
    lines[line - 1] = "  ".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def raw(tmp_path: Path) -> Path:
    return write_raw(tmp_path / "trajectories-0750am-0805am.txt", small_rows())


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(tmp_path / "nope.txt")
    assert e.value.file.endswith("nope.txt") and "not found" in str(e.value)


def test_missing_column_combined(tmp_path: Path) -> None:
    path = write_combined(tmp_path / "c.csv", small_rows())
    text = path.read_text().splitlines()
    head = text[0].split(",")
    k = head.index("Lane_ID")
    path.write_text("\n".join(",".join(c for i, c in enumerate(r.split(",")) if i != k)
                              for r in text) + "\n")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert (e.value.line, e.value.column) == (1, "Lane_ID")


def test_renamed_column_combined(tmp_path: Path) -> None:
    path = write_combined(tmp_path / "c.csv", small_rows(), rename={"Local_Y": "LocalY_ft_pos"})
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert (e.value.line, e.value.column) == (1, "Local_Y")


def test_wrong_column_count_raw(raw: Path) -> None:
    raw.write_text("\n".join(" ".join(r.split()[:17]) for r in _raw_lines(raw)) + "\n")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw)
    assert "18" in str(e.value) and e.value.line == 1


def test_non_numeric_cell(raw: Path) -> None:
    _set_raw_cell(raw, 12, "Local_X", "abc")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw)
    assert (e.value.line, e.value.column) == (12, "Local_X") and "abc" in str(e.value)


def test_non_numeric_cell_combined(tmp_path: Path) -> None:
    rows = small_rows()
    rows[4]["v_Vel"] = "fast"
    path = write_combined(tmp_path / "c.csv", rows)
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    # header + 3 filtered i-80 rows + row index 4 -> line 1 + 3 + 5
    assert (e.value.line, e.value.column) == (9, "v_Vel")


def test_nan(raw: Path) -> None:
    _set_raw_cell(raw, 7, "Local_Y", "NaN")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw)
    assert (e.value.line, e.value.column) == (7, "Local_Y") and "NaN" in str(e.value)


def test_frames_out_of_order(tmp_path: Path) -> None:
    rows = vehicle_rows(1, 2, 20)
    rows[5], rows[6] = rows[6], rows[5]
    path = write_raw(tmp_path / "o.txt", rows)
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert (e.value.line, e.value.column) == (7, "Frame_ID") and "out of order" in str(e.value)


def test_duplicate_vehicle_frame(tmp_path: Path) -> None:
    rows = vehicle_rows(1, 2, 20)
    rows.insert(10, dict(rows[9]))
    path = write_raw(tmp_path / "d.txt", rows)
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert (e.value.line, e.value.column) == (11, "Frame_ID") and "duplicate" in str(e.value)


def test_vehicle_with_one_frame(tmp_path: Path) -> None:
    path = write_raw(tmp_path / "s.txt", vehicle_rows(1, 2, 20) + vehicle_rows(2, 3, 1))
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert (e.value.line, e.value.column) == (21, "Vehicle_ID") and "fewer than 2" in str(e.value)


def test_unknown_lane_id(raw: Path) -> None:
    _set_raw_cell(raw, 33, "Lane_ID", "9")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw)
    assert (e.value.line, e.value.column) == (33, "Lane_ID")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "e.txt"
    path.write_text("")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert e.value.line == 1 and "empty" in str(e.value)


def test_empty_combined_file(tmp_path: Path) -> None:
    path = tmp_path / "e.csv"
    path.write_text(",".join(ngsim.COMBINED_COLUMNS) + "\n")
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert "empty" in str(e.value)


def test_period_that_does_not_exist(raw: Path) -> None:
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw, period="0900am-0915am")
    assert e.value.column == "Global_Time" and "does not exist" in str(e.value)


def test_period_not_in_file(raw: Path) -> None:
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(raw, period="0820am-0835am")
    assert "not in this file" in str(e.value) and e.value.file == str(raw)


def test_only_other_locations(tmp_path: Path) -> None:
    path = write_combined(tmp_path / "c.csv", small_rows(), location="i-80",
                          extra_other_location=False)
    with pytest.raises(DatasetError) as e:
        ngsim.read_us101(path)
    assert e.value.column == "Location"
