"""Dataset converters: HighD and NGSIM US-101 recordings -> SUMO network, demand and replay tracks."""
from converters.errors import DatasetError
from sil_sumo.core.schema import DIRECTIONS, TRACK_COLUMN_NAMES, TRACK_COLUMNS, ScenarioFiles

__all__ = ["DatasetError", "DIRECTIONS", "TRACK_COLUMNS", "TRACK_COLUMN_NAMES", "ScenarioFiles"]
