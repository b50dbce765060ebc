"""Errors raised on bad dataset input."""
from __future__ import annotations

from pathlib import Path

from sil_sumo.core.errors import SilSumoError


class DatasetError(SilSumoError, ValueError):
    """Bad dataset input, naming the file, the line (1-based, header = line 1) and the column."""

    def __init__(self, message: str, file: str | Path | None = None,
                 line: int | None = None, column: str | None = None) -> None:
        self.file = str(file) if file is not None else None
        self.line = line
        self.column = column
        self.reason = message
        where = []
        if self.file is not None:
            where.append(self.file)
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column {column!r}")
        super().__init__(f"{': '.join([', '.join(where)] if where else [])}{': ' if where else ''}{message}")


class OutputRefused(DatasetError):
    """The output path is not one the converter may write: it would replace or delete a folder
    it did not write itself (data, notes, the current folder...). Nothing is touched."""

