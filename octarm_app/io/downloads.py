"""Files a browser session hands out: the recording as a gzip CSV, or a zip of the CSV and its sidecar.

Both are built from row chunks (the engine's `SimEngine.export`) and streamed:
`csv_gz_stream` and `run_zip_stream` yield the compressed file piece by piece,
so neither the CSV nor the compressed file ever exists in memory as a whole
(the extra memory of a download is a few chunks), and the first bytes reach
the browser while the last rows are still being formatted. Formatting (Arrow's
CSV writer), compressing and hashing all run without the GIL, so a second
thread formats the next chunks while the caller's compresses, hashes and sends
the last ones (`formatted_pieces`), and the server's other threads run
meanwhile. gzip level 1 is used because it is several times faster than
the default level for a few percent of size. pandas (`read_csv`) and numpy
(`loadtxt`, `genfromtxt`) read a ``.csv.gz`` with no options; the zip holds
``NAME.csv`` and ``NAME.json`` (the same sidecar as `octarm-app simulate`
writes, with the CSV's row count and SHA-256).
"""

from __future__ import annotations

import gzip
import json
import queue
import threading
import zipfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ..kernels.layout import SAMPLE_Q, SAMPLE_QD
from .trajectory_csv import COLUMNS, CsvDigest, csv_header, format_rows, run_metadata

COMPRESS_LEVEL = 1
AHEAD = 4  # formatted chunks the formatting thread may hold ready (a chunk is ~0.5 MB of text)


@dataclass
class StreamResult:
    """Filled in when a stream is exhausted: data rows written and the SHA-256 of the uncompressed CSV."""

    rows: int = 0
    sha256: str = ""


class _Sink:
    """A write-only binary file whose contents the stream hands on and forgets (`take`)."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []

    def write(self, data) -> int:
        self._parts.append(bytes(data))
        return len(data)

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = b"".join(self._parts)
        self._parts.clear()
        return out


def formatted_pieces(chunks: Iterable[np.ndarray], columns: tuple[str, ...]) -> Iterator[bytes]:
    """The CSV's bytes (header, then one piece per chunk), formatted by a thread of its own.

    Closing the iterator early (a browser that went away) stops the thread at its next chunk.
    """
    ready: queue.Queue = queue.Queue(maxsize=AHEAD)
    stop = threading.Event()
    done = object()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                ready.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for chunk in chunks:
                if len(chunk):
                    if chunk.shape[1] != len(columns):
                        raise ValueError(
                            f"rows of {chunk.shape[1]} numbers under a header of {len(columns)} columns"
                        )
                    if not put(format_rows(chunk)):
                        return
            put(done)
        except BaseException as exc:  # handed to the reader, which raises it
            put(exc)

    worker = threading.Thread(target=produce, name="octarm-csv-format", daemon=True)
    worker.start()
    try:
        yield csv_header(columns)
        while True:
            item = ready.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()


def csv_gz_stream(
    chunks: Iterable[np.ndarray], columns: tuple[str, ...] = COLUMNS, result: StreamResult | None = None
) -> Iterator[bytes]:
    """The gzip file of the CSV of chunks ``columns`` wide, piece by piece; ``result`` gets rows, SHA-256."""
    sink = _Sink()
    digest = CsvDigest()
    with gzip.GzipFile(fileobj=sink, mode="wb", compresslevel=COMPRESS_LEVEL, mtime=0) as gz:  # type: ignore[arg-type]
        for piece in formatted_pieces(chunks, columns):
            gz.write(piece)
            digest.update(piece)
            yield sink.take()
    yield sink.take()
    if result is not None:
        result.rows, result.sha256 = digest.rows, digest.hexdigest()


def run_zip_stream(
    chunks: Iterable[np.ndarray],
    stem: str,
    params,
    info: dict,
    columns: tuple[str, ...] = COLUMNS,
    result: StreamResult | None = None,
) -> Iterator[bytes]:
    """A zip of ``stem.csv`` and its sidecar ``stem.json``, piece by piece; ``result`` gets rows and SHA-256.

    ``params`` are the parameters at the first row; ``info`` the run's facts
    (`SimEngine.export`). The sidecar's initial state is the first row's. The
    zip is written to a stream that cannot seek, so each entry's sizes follow
    its data (a data descriptor), which every zip reader accepts.
    """
    sink = _Sink()
    digest = CsvDigest()
    first: list[np.ndarray] = []

    def remember_first(source):
        for block in source:
            if not first and block.shape[0]:
                first.append(block[0].copy())
            yield block

    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=COMPRESS_LEVEL) as zf:  # type: ignore[arg-type]
        with zf.open(f"{stem}.csv", "w", force_zip64=True) as entry:
            for piece in formatted_pieces(remember_first(chunks), columns):
                entry.write(piece)
                digest.update(piece)
                yield sink.take()
        rows, sha = digest.rows, digest.hexdigest()
        q0 = first[0][SAMPLE_Q].tolist() if first else None
        qd0 = first[0][SAMPLE_QD].tolist() if first else None
        meta = run_metadata(
            params, q0, qd0, info, csv_rows=rows, csv_sha256=sha, csv_name=f"{stem}.csv", columns=columns
        )
        zf.writestr(f"{stem}.json", json.dumps(meta, indent=2))
    yield sink.take()
    if result is not None:
        result.rows, result.sha256 = rows, sha


def csv_gz_bytes(chunks: Iterable[np.ndarray], columns: tuple[str, ...] = COLUMNS) -> tuple[bytes, int, str]:
    """(gzip file bytes, data rows, SHA-256 of the uncompressed CSV) of chunks ``columns`` wide."""
    result = StreamResult()
    data = b"".join(csv_gz_stream(chunks, columns, result))
    return data, result.rows, result.sha256


def run_zip_bytes(
    chunks: Iterable[np.ndarray], stem: str, params, info: dict, columns: tuple[str, ...] = COLUMNS
) -> tuple[bytes, int]:
    """`run_zip_stream` as one bytes object; returns (zip bytes, data rows)."""
    result = StreamResult()
    data = b"".join(run_zip_stream(chunks, stem, params, info, columns, result))
    return data, result.rows
