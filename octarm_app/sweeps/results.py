"""A sweep's output folder: chunk files as they complete, the merged summary, the manifest.

    OUT_DIR/
      manifest.json                  the spec, the run count, the chunking, how it was executed
      chunks/chunk-000012.parquet    the summary rows of chunk 12 (written when it completes)
      trajectories/chunk-000012.parquet   its downsampled trajectories (if asked)
      summary.parquet                every chunk's rows, sorted by run (written at the end)

Every file is written to a temporary name in its folder (a dot file, which
pyarrow's dataset reader skips) and renamed into place, so a file under its
name is always complete. A chunk's trajectories are written before its
summary rows: a chunk whose summary file exists is done.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .plan import SUMMARY_COUNTS, SUMMARY_NUMBERS, TRAJECTORY_NUMBERS, ChunkResult

MANIFEST = "manifest.json"
SUMMARY = "summary.parquet"
CHUNKS = "chunks"
TRAJECTORIES = "trajectories"
WALL_TIME = "wall_time"  # the one column that differs between two executions of the same sweep


def chunk_name(chunk: int) -> str:
    return f"chunk-{chunk:06d}.parquet"


def summary_schema(keys: tuple[str, ...]) -> pa.Schema:
    """Columns of summary.parquet: run, one per key, status, the numbers, the counts, wall_time."""
    return pa.schema(
        [pa.field("run", pa.int64())]
        + [pa.field(k, pa.float64()) for k in keys]
        + [pa.field("status", pa.string())]
        + [pa.field(c, pa.float64()) for c in SUMMARY_NUMBERS]
        + [pa.field(c, pa.int64()) for c in SUMMARY_COUNTS]
        + [pa.field(WALL_TIME, pa.float64())]
    )


TRAJECTORY_SCHEMA = pa.schema(
    [pa.field("run", pa.int64())] + [pa.field(c, pa.float64()) for c in TRAJECTORY_NUMBERS]
)


def summary_table(keys: tuple[str, ...], result: ChunkResult) -> pa.Table:
    columns = [pa.array(result.runs, pa.int64())]
    columns += [pa.array(result.values[:, j]) for j in range(len(keys))]
    columns.append(pa.array(list(result.status), pa.string()))
    columns += [pa.array(result.numbers[:, j]) for j in range(len(SUMMARY_NUMBERS))]
    columns += [pa.array(result.counts[:, j], pa.int64()) for j in range(len(SUMMARY_COUNTS))]
    columns.append(pa.array(result.wall_time))
    return pa.Table.from_arrays(columns, schema=summary_schema(keys))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()  # what open() would have given the file (mkstemp makes it 0600)


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_parquet(table: pa.Table, path: Path) -> None:
    """Write a Parquet file atomically (temporary file in the same folder, then rename)."""
    _atomic(path, lambda tmp: pq.write_table(table, tmp))


def write_json(data: dict, path: Path) -> None:
    text = json.dumps(data, indent=2, sort_keys=True) + "\n"

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    _atomic(path, write)


def write_chunk(out: Path, keys: tuple[str, ...], result: ChunkResult) -> None:
    """Store a completed chunk: its trajectories (if any), then its summary rows."""
    if result.trajectory is not None:
        traj = pa.table(result.trajectory, schema=TRAJECTORY_SCHEMA)
        write_parquet(traj, out / TRAJECTORIES / chunk_name(result.chunk))
    write_parquet(summary_table(keys, result), out / CHUNKS / chunk_name(result.chunk))


def done_chunks(out: Path, n_chunks: int) -> set[int]:
    """Chunks whose summary file exists."""
    names = {chunk_name(c): c for c in range(n_chunks)}
    folder = out / CHUNKS
    return (
        {names[p.name] for p in folder.glob("chunk-*.parquet") if p.name in names}
        if folder.is_dir()
        else set()
    )


def clean_temporaries(out: Path) -> None:
    """Remove temporary files an interrupted write left behind."""
    for folder in (out, out / CHUNKS, out / TRAJECTORIES):
        if folder.is_dir():
            for p in folder.glob(".*.tmp"):
                p.unlink(missing_ok=True)


def merge(out: Path, keys: tuple[str, ...], n_chunks: int) -> pa.Table:
    """summary.parquet from every chunk's rows, sorted by run; returns the table."""
    schema = summary_schema(keys)
    tables = [pq.read_table(out / CHUNKS / chunk_name(c), schema=schema) for c in range(n_chunks)]
    table = pa.concat_tables(tables) if tables else schema.empty_table()
    order = np.argsort(table.column("run").to_numpy(), kind="stable")
    table = table.take(pa.array(order))
    write_parquet(table, out / SUMMARY)
    return table
