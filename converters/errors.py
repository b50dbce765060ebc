"""Errors raised on bad dataset input."""
from __future__ import annotations

from pathlib import Path


class DatasetError(ValueError):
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


def read_parquet(path: str | Path, columns: list[str] | None = None) -> "pyarrow.Table":  # noqa: F821
    """A parquet file's table (``columns`` only); a corrupt or truncated file is a ``DatasetError``
    naming it (one line), never a pyarrow traceback."""
    import pyarrow  # lazy: pyarrow (0.1 s): only readers of converted scenarios need it
    import pyarrow.parquet as pq  # lazy: as above

    try:
        return pq.ParquetFile(str(path)).read(columns=columns)
    except (pyarrow.ArrowException, OSError, ValueError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise DatasetError(f"corrupt or unreadable parquet file ({type(exc).__name__}: {str(exc)[:200]}); "
                           f"delete the scenario folder (or the file) to make it again", file=path) from None
