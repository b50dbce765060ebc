"""Reading parquet files of converted scenarios and results, with one-line errors."""
from __future__ import annotations

from pathlib import Path

import pyarrow
import pyarrow.parquet as pq

from converters.errors import DatasetError


def read_parquet(path: str | Path, columns: list[str] | None = None) -> pyarrow.Table:
    """A parquet file's table (``columns`` only); a corrupt or truncated file is a ``DatasetError``
    naming it (one line), never a pyarrow traceback. ``ParquetFile.read``, not ``pq.read_table``:
    the latter goes through pyarrow.dataset, which imports pandas."""
    try:
        return pq.ParquetFile(str(path)).read(columns=columns)
    except (pyarrow.ArrowException, OSError, ValueError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise DatasetError(f"corrupt or unreadable parquet file ({type(exc).__name__}: {str(exc)[:200]}); "
                           f"delete the scenario folder (or the file) to make it again", file=path) from None
