"""The trajectory CSV format and its JSON sidecar (README, "CSV format").

One header row of plain column names, then one row per sample, every number
written as the shortest decimal that reads back as the same float64 (so values
round-trip exactly: ``0.1``, ``-0``, ``5e-324``, ``1.2345678901234568e+17``,
``nan``, ``inf``); ``\\n`` line ends. Rows are formatted by Arrow's CSV writer
(`format_rows`) in chunks, so a long trajectory streams to a file (plain, gzip
or a zip entry) in bounded memory.

The sidecar (``out.csv`` -> ``out.json``; ``out.csv.gz`` -> ``out.json`` too)
records how the run was made and, under ``"csv"``, the CSV's file name, its
number of data rows and the SHA-256 of its uncompressed bytes (header
included). `write_trajectory` writes both files to temporary files in the
target folder (`atomic_files`), then renames the CSV into place, then the sidecar: an
interruption never leaves a partial file under either name, and if it falls
between the two renames the new CSV sits beside an older sidecar whose
checksum does not match it, which `verify_trajectory_files` (and
``octarm-app verify``) reports.
"""

from __future__ import annotations

import datetime as _dt
import gzip
import io
import json
import os
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

# No import cycle: octarm_app/__init__ never imports this module, so the
# package (and its __version__) is complete before this line runs.
from .._version import __version__
from ..core.loads import load_schedule_table
from ..core.params import ArmParams
from ..kernels.layout import CONTROL_COLUMNS, CONTROL_UNITS, SAMPLE_COLUMNS, SAMPLE_UNITS, STATE_NAMES
from ..kernels.world import load_forces_at, world_outputs
from .atomic_files import TempFile, renamed_into_place
from .atomic_files import atomic_write_bytes as atomic_write_bytes  # where the command line has it
from .csv_rows import CHUNK_ROWS as CHUNK_ROWS  # the rows' bytes, where the format's other parts are
from .csv_rows import CsvDigest as CsvDigest
from .csv_rows import csv_header as csv_header
from .csv_rows import format_rows as format_rows

if TYPE_CHECKING:
    from _typeshed import SupportsWrite

    from ..core.trajectory import Trajectory

FORMAT_VERSION = 1
STATE = STATE_NAMES
COLUMNS = SAMPLE_COLUMNS  # the recorder's sample columns, in its order
# A closed-loop run (`octarm_app.core.control`) appends the controller's columns.
CONTROLLED_COLUMNS = SAMPLE_COLUMNS + CONTROL_COLUMNS
UNITS = dict(zip(CONTROLLED_COLUMNS, SAMPLE_UNITS + CONTROL_UNITS))

_READ_BLOCK = 1 << 20  # [bytes] read at a time when verifying


PULL_COLUMNS = (("pull_fx", "N"), ("pull_fz", "N"))  # the live app's pull: its force on the arm


def world_columns_of(loads: int, obstacles: int, pull: bool = False) -> tuple[tuple[str, str], ...]:
    """(name, unit) of the world's columns for ``loads`` point forces and ``obstacles`` obstacles:
    ``load{r}_fx``, ``load{r}_fz`` [N] per point force, then ``contact{o}_fx``, ``contact{o}_fz`` [N]
    (the obstacle's force on the arm) and ``contact{o}_points`` (points in contact) per obstacle, then
    with ``pull`` the live app's `PULL_COLUMNS`."""
    load_columns = [(f"load{r}_{axis}", "N") for r in range(1, loads + 1) for axis in ("fx", "fz")]
    contacts = [
        (f"contact{o}_{what}", unit)
        for o in range(1, obstacles + 1)
        for what, unit in (("fx", "N"), ("fz", "N"), ("points", "1"))
    ]
    return tuple(load_columns + contacts) + (PULL_COLUMNS if pull else ())


def world_columns(params) -> tuple[tuple[str, str], ...]:
    """(name, unit) of the columns a run in ``params``' world appends (`kernels.world.world_outputs`):
    `world_columns_of` its point forces and obstacles."""
    return world_columns_of(len(params.loads), len(params.obstacles))


def unit_of(column: str) -> str:
    """The unit of a CSV column: the recorded sample's, the controller's or the world's."""
    if column in UNITS:
        return UNITS[column]
    return "1" if column.endswith("_points") else "N"


# --------------------------------------------------------------------------- writing


def columns_for(width: int) -> tuple[str, ...]:
    """The columns of a table ``width`` numbers wide: `COLUMNS`, or `CONTROLLED_COLUMNS`."""
    for columns in (COLUMNS, CONTROLLED_COLUMNS):
        if width == len(columns):
            return columns
    raise ValueError(f"a table must have {len(COLUMNS)} or {len(CONTROLLED_COLUMNS)} columns, got {width}")


def write_csv_stream(
    chunks: Iterable[np.ndarray], out: SupportsWrite[bytes], columns: tuple[str, ...] = COLUMNS
) -> tuple[int, str]:
    """Write the header of ``columns`` and every chunk's rows (that wide) to the binary file ``out``.

    ``out`` may be any writable binary file (e.g. a `gzip.GzipFile` or a
    `zipfile.ZipFile.open(name, "w")` entry); it is neither flushed nor closed.
    Returns (data rows written, SHA-256 hex digest of the uncompressed bytes
    written, header included). Memory is bounded by one chunk.
    """
    digest = CsvDigest()
    for data in _csv_pieces(chunks, columns):
        out.write(data)
        digest.update(data)
    return digest.rows, digest.hexdigest()


def _csv_pieces(chunks: Iterable[np.ndarray], columns: tuple[str, ...]) -> Iterator[bytes]:
    yield csv_header(columns)
    for chunk in chunks:
        if len(chunk):
            if chunk.shape[1] != len(columns):
                raise ValueError(f"rows of {chunk.shape[1]} numbers under a header of {len(columns)} columns")
            yield format_rows(chunk)


def _arrays(traj: Trajectory) -> tuple[np.ndarray, ...]:
    out = (traj.t, traj.q, traj.qd, traj.tau, traj.tip, traj.kinetic_energy, traj.potential_energy)
    return out if traj.control is None else out + (traj.control,)


def _world_names(traj: Trajectory) -> tuple[str, ...]:
    if traj.world is not None:  # computed row by row when the samples were taken (the live app)
        return traj.world[0]
    return tuple(name for name, _ in world_columns(traj.params))


def trajectory_columns(traj: Trajectory) -> tuple[str, ...]:
    """The CSV columns of a trajectory: `CONTROLLED_COLUMNS` for a closed-loop run, else `COLUMNS`;
    then its world's: ``traj.world``'s names, or the `world_columns` of its loads and obstacles."""
    base = COLUMNS if traj.control is None else CONTROLLED_COLUMNS
    return base + _world_names(traj)


def world_values(t: np.ndarray, q: np.ndarray, qd: np.ndarray, params, pvec: np.ndarray) -> np.ndarray:
    """The `world_columns` of samples (t [s], q, q' (n, 6)) in ``params``' world, integrated with the
    parameter vector ``pvec``: `kernels.world.world_outputs`, each scheduled force in effect at its time."""
    loads = params.loads
    out = np.empty((t.shape[0], 2 * len(loads) + 3 * len(params.obstacles)))
    world_outputs(np.ascontiguousarray(q), np.ascontiguousarray(qd), pvec, out)
    table = load_schedule_table(loads)
    if table.shape[0]:
        forces = np.empty((t.shape[0], 2 * len(loads)))
        load_forces_at(np.ascontiguousarray(t), pvec, table, forces)
        out[:, : forces.shape[1]] = forces
    return out


def _world_block(traj: Trajectory, a: int, b: int) -> np.ndarray | None:
    if traj.world is not None:
        return traj.world[1][a:b] if traj.world[0] else None
    if not world_columns(traj.params):
        return None
    return world_values(traj.t[a:b], traj.q[a:b], traj.qd[a:b], traj.params, traj.params.to_vector())


def trajectory_table(traj: Trajectory) -> np.ndarray:
    """The CSV's numbers as an (n, len(trajectory_columns(traj))) array."""
    world = _world_block(traj, 0, len(traj))
    return np.column_stack(_arrays(traj) + (() if world is None else (world,)))


def trajectory_chunks(traj: Trajectory, rows: int = CHUNK_ROWS) -> Iterator[np.ndarray]:
    """The rows of `trajectory_table`, ``rows`` at a time (without building the whole table)."""
    columns = _arrays(traj)
    for a in range(0, len(traj), rows):
        world = _world_block(traj, a, min(a + rows, len(traj)))
        block = [c[a : a + rows] for c in columns] + ([] if world is None else [world])
        yield np.column_stack(block).astype(np.float64, copy=False)


def csv_bytes(traj: Trajectory) -> bytes:
    """The whole CSV file as bytes (what the browser download sends)."""
    buf = io.BytesIO()
    write_csv_stream(trajectory_chunks(traj), buf, trajectory_columns(traj))
    return buf.getvalue()


# --------------------------------------------------------------------------- sidecar


def run_metadata(
    params: ArmParams | dict,
    q0: Any,
    qd0: Any,
    info: dict,
    *,
    csv_rows: int,
    csv_sha256: str,
    csv_name: str,
    columns: tuple[str, ...] = COLUMNS,
) -> dict:
    """What the sidecar JSON records: enough to reproduce the run, and what the CSV holds.

    params: the run's `ArmParams` (or its ``to_dict()``); q0, qd0: the first
    sample's state (None when there are no rows); info: the `Trajectory.info`
    of the run; csv_rows, csv_sha256, csv_name: what `write_csv_stream`
    returned and the CSV's file name (without folder); columns: the CSV's
    columns (`COLUMNS`, or `CONTROLLED_COLUMNS` for a closed-loop run).
    """
    return {
        "format": "octarm_app trajectory",
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "params": params.to_dict() if isinstance(params, ArmParams) else dict(params),
        "q0": None if q0 is None else np.asarray(q0, dtype=float).tolist(),
        "qd0": None if qd0 is None else np.asarray(qd0, dtype=float).tolist(),
        "integrator": {k: v for k, v in info.items() if k not in ("schedule", "world_columns")},
        "schedule": info.get("schedule"),
        "samples": int(csv_rows),
        "controller": info.get("controller"),
        "columns": [{"name": c, "unit": unit_of(c)} for c in columns],
        "world_columns": info.get("world_columns"),  # the live app's: how its world's columns are filled
        "csv": {"file": str(csv_name), "rows": int(csv_rows), "sha256": str(csv_sha256)},
    }


def trajectory_metadata(traj: Trajectory, *, csv_rows: int, csv_sha256: str, csv_name: str) -> dict:
    """`run_metadata` for a `Trajectory` (its params, first state and info)."""
    first = len(traj) > 0
    return run_metadata(
        traj.params,
        traj.q[0] if first else None,
        traj.qd[0] if first else None,
        traj.info,
        csv_rows=csv_rows,
        csv_sha256=csv_sha256,
        csv_name=csv_name,
        columns=trajectory_columns(traj),
    )


def sidecar_path(csv_path: str | Path) -> Path:
    """out.csv -> out.json, and out.csv.gz -> out.json (next to it)."""
    path = Path(csv_path)
    name = path.name
    if name.lower().endswith(".csv.gz"):
        return path.with_name(name[: -len(".csv.gz")] + ".json")
    return path.with_suffix(".json")


def _is_gzip_name(path: Path) -> bool:
    return path.name.lower().endswith(".gz")


def write_trajectory(traj: Trajectory, path: str | Path, metadata: bool = True) -> Path:
    """Write the CSV and (unless metadata is False) its sidecar JSON; returns the CSV path.

    A path ending in ``.gz`` is written gzip-compressed. The CSV streams to a
    temporary file (memory bounded by one chunk of rows), the sidecar, which
    records the CSV's row count and SHA-256, to another; only then is the CSV
    renamed into place, then the sidecar. With metadata=False an existing
    sidecar beside ``path`` is removed before the CSV is renamed, so no older
    sidecar is ever left describing a newer CSV.
    """
    path = Path(path)
    side = sidecar_path(path)
    with renamed_into_place() as temps:
        csv_temp = TempFile(path)
        temps.append(csv_temp)
        if _is_gzip_name(path):
            # mtime=0 and no file name in the gzip header: the same rows give the same bytes.
            with gzip.GzipFile(filename="", mode="wb", fileobj=csv_temp.file, mtime=0) as gz:
                rows, sha = write_csv_stream(trajectory_chunks(traj), gz, trajectory_columns(traj))
        else:
            rows, sha = write_csv_stream(trajectory_chunks(traj), csv_temp.file, trajectory_columns(traj))
        csv_temp.finish()
        if metadata:
            meta = trajectory_metadata(traj, csv_rows=rows, csv_sha256=sha, csv_name=path.name)
            side_temp = TempFile(side)
            temps.append(side_temp)
            side_temp.file.write(json.dumps(meta, indent=2).encode())
            side_temp.finish()
        else:
            try:
                os.unlink(side)
            except FileNotFoundError:
                pass
    return path


# --------------------------------------------------------------------------- reading


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory CSV by name (float64 arrays)."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    return {name: np.asarray(data[name], dtype=float) for name in data.dtype.names or ()}


def csv_file_digest(csv_path: str | Path) -> CsvDigest:
    """Row count and SHA-256 of a CSV file's bytes (decompressed first if it is gzip)."""
    digest = CsvDigest()
    with open(csv_path, "rb") as raw:
        compressed = raw.read(2) == b"\x1f\x8b"
        raw.seek(0)
        f = gzip.GzipFile(fileobj=raw, mode="rb") if compressed else raw
        while block := f.read(_READ_BLOCK):
            digest.update(block)
    return digest


def verify_trajectory_files(csv_path: str | Path) -> list[str]:
    """The problems of a CSV and its sidecar (`sidecar_path`) as a pair; empty if they agree.

    Reported: a missing or unreadable CSV or sidecar, a sidecar without the
    "csv" entry (written before this check existed), a sidecar that names
    another file, and a row count or SHA-256 (of the uncompressed bytes, so
    ``out.csv.gz`` is checked by its content) that differs from the sidecar's.
    """
    path = Path(csv_path)
    side = sidecar_path(path)
    problems: list[str] = []
    try:
        meta = json.loads(side.read_bytes())
    except FileNotFoundError:
        problems.append(f"{side}: no sidecar (expected next to {path.name})")
        meta = None
    except (OSError, ValueError) as exc:
        problems.append(f"{side}: cannot read the sidecar: {exc}")
        meta = None
    entry = meta.get("csv") if isinstance(meta, dict) else None
    if meta is not None and not (isinstance(entry, dict) and {"file", "rows", "sha256"} <= entry.keys()):
        problems.append(f"{side}: records no CSV row count and SHA-256 (an older format?)")
        entry = None
    if entry is not None and entry["file"] != path.name:
        problems.append(f"{side}: describes {entry['file']!r}, not {path.name!r}")
    try:
        digest = csv_file_digest(path)
    except FileNotFoundError:
        problems.append(f"{path}: no such file")
        return problems
    except (OSError, EOFError, zlib.error) as exc:  # gzip.BadGzipFile is an OSError
        problems.append(f"{path}: cannot read: {exc}")
        return problems
    if entry is not None:
        if digest.rows != entry["rows"]:
            problems.append(f"{path}: {digest.rows} data rows, the sidecar records {entry['rows']}")
        if digest.hexdigest() != entry["sha256"]:
            problems.append(
                f"{path}: SHA-256 {digest.hexdigest()} differs from the sidecar's {entry['sha256']}"
            )
    return problems
