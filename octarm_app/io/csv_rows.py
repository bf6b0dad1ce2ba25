"""The CSV's rows as bytes: `format_rows` (Arrow's CSV writer) and `CsvDigest` (row count and SHA-256).

Every number is the shortest decimal that reads back as the same float64
(`octarm_app.io.trajectory_csv`, the format). Arrow formats in C++ without
holding the GIL, so a download formats while the server's other threads run.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv

from ..kernels.layout import SAMPLE_COLUMNS

CHUNK_ROWS = 8192  # rows formatted at a time when streaming (about 4 MB of text)


def csv_header(columns: tuple[str, ...] = SAMPLE_COLUMNS) -> bytes:
    """The header line (column names joined by commas) with its line end."""
    return (",".join(columns) + "\n").encode("ascii")


_WRITE_OPTIONS = pa_csv.WriteOptions(include_header=False, quoting_style="none", batch_size=CHUNK_ROWS)


def format_rows(table: np.ndarray) -> bytes:
    """The data rows of a (n, len(SAMPLE_COLUMNS)) table, or wider (the controller's and the world's
    columns), as the CSV holds them: each number the shortest decimal that reads back as the same float64.

    Arrow's CSV writer formats them, in C++ and without holding the GIL (about three times faster
    than Python's formatting, and the server's other threads run meanwhile).
    """
    table = np.asarray(table)
    if table.ndim != 2 or table.shape[1] < len(SAMPLE_COLUMNS):
        raise ValueError(f"table must have shape (n, >= {len(SAMPLE_COLUMNS)}), got {table.shape}")
    if table.dtype.kind not in "fiub":
        raise ValueError(f"table must hold real numbers, got dtype {table.dtype}")
    if table.shape[0] == 0:
        return b""
    table = table.astype(np.float64, copy=False)
    columns = [pa.array(table[:, j]) for j in range(table.shape[1])]  # NaN stays NaN (not null)
    sink = pa.BufferOutputStream()
    pa_csv.write_csv(pa.Table.from_arrays(columns, names=[str(j) for j in range(len(columns))]), sink,
                     _WRITE_OPTIONS)  # fmt: skip
    return sink.getvalue().to_pybytes()


class CsvDigest:
    """SHA-256 and data-row count of a CSV's bytes, fed in order with `update`.

    The first line is the header; ``rows`` counts the complete lines after it
    (a last line without its line end is not counted).
    """

    def __init__(self) -> None:
        self._sha = hashlib.sha256()
        self._line_ends = 0
        self.size = 0  # bytes fed

    def update(self, data: bytes) -> None:
        self._sha.update(data)
        self._line_ends += data.count(b"\n")
        self.size += len(data)

    @property
    def rows(self) -> int:
        return max(self._line_ends - 1, 0)

    def hexdigest(self) -> str:
        return self._sha.hexdigest()
