"""The normalised track table and the scenario-folder layout shared by every converter.

Every reader (HighD, NGSIM) produces one track table with the columns below, in SI units and
in the SUMO frame (x along the road, y up, metres; headings in SUMO's navigational degrees,
0 = north, 90 = east). The simulation reads the same table back from ``tracks.parquet``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: Column name -> (dtype, meaning). Order is the order of ``tracks.parquet``.
TRACK_COLUMNS: dict[str, tuple[str, str]] = {
    "vehicle_id": ("string", "SUMO vehicle id, unique in the scenario (e.g. 'h25_17', 'n0750_1203')"),
    "source_id": ("int64", "the vehicle's id in the dataset file"),
    "frame": ("int64", "0-based replay step index: time_s = frame * step_length_s"),
    "time_s": ("float64", "simulation time of this row, s"),
    "x_m": ("float64", "centre x in the SUMO frame, m"),
    "y_m": ("float64", "centre y in the SUMO frame, m"),
    "front_x_m": ("float64", "front-bumper centre x in the SUMO frame, m (what moveToXY takes)"),
    "front_y_m": ("float64", "front-bumper centre y in the SUMO frame, m"),
    "heading_deg": ("float64", "SUMO navigational angle, degrees (0 = north, clockwise, +x = 90)"),
    "speed_mps": ("float64", "speed along the heading, m/s"),
    "accel_mps2": ("float64", "longitudinal acceleration, m/s^2"),
    "length_m": ("float64", "vehicle length, m"),
    "width_m": ("float64", "vehicle width, m"),
    "vclass": ("string", "'car', 'truck' or 'motorcycle'"),
    "direction": ("string", "'l2r' (driving +x) or 'r2l' (driving -x)"),
    "edge_id": ("string", "SUMO edge under the front bumper (where SUMO puts a moveToXY vehicle)"),
    "lane_index": ("int64", "SUMO lane index on edge_id under the front bumper, 0 = rightmost in the driving direction"),
    "dataset_lane": ("int64", "the dataset's own lane id (HighD laneId, NGSIM Lane_ID)"),
}

TRACK_COLUMN_NAMES: tuple[str, ...] = tuple(TRACK_COLUMNS)

#: Driving directions, as named in scenarios and on the CLI.
DIRECTIONS: tuple[str, ...] = ("l2r", "r2l")


@dataclass(frozen=True)
class ScenarioFiles:
    """Paths of one converted scenario folder ``sumo_nets/<name>/``."""

    root: Path

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def net(self) -> Path:
        return self.root / f"{self.name}.net.xml"

    @property
    def routes(self) -> Path:
        return self.root / f"{self.name}.rou.xml"

    @property
    def sumocfg(self) -> Path:
        return self.root / f"{self.name}.sumocfg"

    @property
    def tracks(self) -> Path:
        return self.root / "tracks.parquet"

    @property
    def meta(self) -> Path:
        return self.root / "meta.json"

    def exists(self) -> bool:
        return all(p.is_file() for p in (self.net, self.routes, self.sumocfg, self.tracks, self.meta))
