"""Files a browser session hands out: the recording as a gzip CSV, or a zip of the CSV and its sidecar.

Both are built from row chunks (the engine's `SimEngine.export`), so the
uncompressed CSV never exists in memory as a whole: the extra memory of a
download is the compressed file plus one chunk. gzip level 1 is used because
it is several times faster than the default level for a few percent of size.
pandas (`read_csv`) and numpy (`loadtxt`, `genfromtxt`) read a ``.csv.gz``
with no options; the zip holds ``NAME.csv`` and ``NAME.json`` (the same
sidecar as `octarm-app simulate` writes, with the CSV's row count and
SHA-256).
"""

from __future__ import annotations

import gzip
import io
import json
import zipfile
from collections.abc import Iterable

import numpy as np

from ..kernels.layout import SAMPLE_Q, SAMPLE_QD
from .trajectory_csv import COLUMNS, run_metadata, write_csv_stream

COMPRESS_LEVEL = 1


def csv_gz_bytes(chunks: Iterable[np.ndarray], columns: tuple[str, ...] = COLUMNS) -> tuple[bytes, int, str]:
    """(gzip file bytes, data rows, SHA-256 of the uncompressed CSV) of chunks ``columns`` wide."""
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", compresslevel=COMPRESS_LEVEL, mtime=0) as gz:
        rows, sha = write_csv_stream(chunks, gz, columns)
    return buf.getvalue(), rows, sha


def run_zip_bytes(
    chunks: Iterable[np.ndarray], stem: str, params, info: dict, columns: tuple[str, ...] = COLUMNS
) -> tuple[bytes, int]:
    """A zip of ``stem.csv`` and its sidecar ``stem.json``; returns (zip bytes, data rows).

    ``params`` are the parameters at the first row; ``info`` the run's facts
    (`SimEngine.export`). The sidecar's initial state is the first row's.
    """
    buf = io.BytesIO()
    first: list[np.ndarray] = []

    def remember_first(source):
        for block in source:
            if not first and block.shape[0]:
                first.append(block[0].copy())
            yield block

    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=COMPRESS_LEVEL) as zf:
        with zf.open(f"{stem}.csv", "w", force_zip64=True) as entry:
            rows, sha = write_csv_stream(remember_first(chunks), entry, columns)
        q0 = first[0][SAMPLE_Q].tolist() if first else None
        qd0 = first[0][SAMPLE_QD].tolist() if first else None
        meta = run_metadata(
            params, q0, qd0, info, csv_rows=rows, csv_sha256=sha, csv_name=f"{stem}.csv", columns=columns
        )
        zf.writestr(f"{stem}.json", json.dumps(meta, indent=2))
    return buf.getvalue(), rows
