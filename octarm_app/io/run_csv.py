"""Reading a run back: a trajectory CSV (this project's, or measured data: t and q) as a `Trajectory`.

Accepted: any CSV whose header has at least ``t, d1, d2, d3, k1, k2, k3``
(columns in any order; other columns, such as the controller's and the
world's, which may be empty (``nan``), are ignored unless they are this
project's rates ``d1_dot .. k3_dot`` or inputs ``tau1 .. tau6``, which are
used). What a file lacks is derived with the model: the rates by finite
differences of q (`numpy.gradient`, second order), the inputs as zero, the
tip and the energies from the kernels. A ``.csv.gz`` (gzip) is read too.

Nothing in a file is evaluated, used as a path or written anywhere: the bytes
are decoded, split and converted with ``float``. A bad file raises
`RunFileError` naming the file, the line and the column at fault: a number
that is not one, a missing column or field, time not increasing, a section
length not above ``min_length``, a value that is not finite. Limits:
`MAX_RUN_BYTES` (decompressed) and `MAX_RUN_ROWS`, derived from what the app
records (`core.limits.RECORDING_SAMPLES`): a full recording, downloaded, loads
back with a quarter to spare.

A well-formed file is read by pyarrow's CSV reader (C++: a full 30 min
recording, 160 MB of text, in a second or two instead of half a minute) and
checked with whole-array tests; a file any test refuses is read again row by
row, which finds the first fault and names its line and column. Both readers
parse numbers to the nearest double, so a file gives the same arrays either way.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import zlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from ..core.limits import RECORDING_SAMPLES, short_section
from ..core.params import ArmParams
from ..core.trajectory import Trajectory
from ..kernels import layout
from ..kernels.layout import SAMPLE_COLUMNS, SAMPLE_Q, SAMPLE_QD, SAMPLE_T, SAMPLE_TAU
from .trajectory_csv import CONTROLLED_COLUMNS, sidecar_path, world_columns_of

# The widest row the app writes: the sample, the controller's columns and the most world columns (every
# load, every obstacle, the pull), each number at most 24 characters and its separator.
_WORLD = world_columns_of(layout.MAX_LOADS, layout.MAX_OBSTACLES, pull=True)
WIDEST_COLUMNS = CONTROLLED_COLUMNS + tuple(name for name, _ in _WORLD)
WIDEST_ROW_BYTES = len(WIDEST_COLUMNS) * 25
MAX_RUN_ROWS = RECORDING_SAMPLES * 5 // 4  # data rows: a full recording and a quarter more
MAX_RUN_BYTES = (
    MAX_RUN_ROWS * WIDEST_ROW_BYTES
)  # [bytes] of CSV text after decompression: that many widest rows
REQUIRED = (SAMPLE_COLUMNS[SAMPLE_T],) + SAMPLE_COLUMNS[SAMPLE_Q]  # t, d1 .. k3
RATES = SAMPLE_COLUMNS[SAMPLE_QD]  # d1_dot .. k3_dot
INPUTS = SAMPLE_COLUMNS[SAMPLE_TAU]  # tau1 .. tau6


class RunFileError(ValueError):
    """A run file that cannot be read; the message names the file, and the line and column at fault."""


def _text(data: bytes, name: str) -> bytes:
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(data)) as gz:
                data = gz.read(MAX_RUN_BYTES + 1)
        except (OSError, EOFError, zlib.error) as exc:
            raise RunFileError(f"{name}: not a readable gzip file ({exc})") from None
    if len(data) > MAX_RUN_BYTES:
        raise RunFileError(f"{name}: larger than {MAX_RUN_BYTES // 2**20} MB of CSV (the limit)")
    return data


def _decoded(data: bytes, name: str) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RunFileError(f"{name}: not UTF-8 text (byte {exc.start})") from None


def _fast_table(data: bytes, wanted: list[str], min_length: float) -> np.ndarray | None:
    """The ``wanted`` columns of a well-formed file as an (n, len(wanted)) array, or None if any check
    the row-by-row reader makes could fail (that reader then says where)."""
    try:
        table = pacsv.read_csv(
            pa.py_buffer(data),
            convert_options=pacsv.ConvertOptions(
                include_columns=wanted, column_types=dict.fromkeys(wanted, pa.float64())
            ),
        )
    except (pa.ArrowException, ValueError, KeyError):
        return None
    if table.num_rows < 2 or table.num_rows > MAX_RUN_ROWS or any(c.null_count for c in table.columns):
        return None
    values = np.column_stack([table.column(c).to_numpy() for c in wanted])
    t = values[:, 0]
    if not (np.isfinite(values).all() and (np.diff(t) > 0).all() and (values[:, 1:4] > min_length).all()):
        return None
    return values


def read_run(data: bytes, name: str, params: ArmParams | None = None) -> Trajectory:
    """The run in CSV bytes ``data`` as a `Trajectory` with ``params`` (default `ArmParams()`).

    ``name`` only labels the messages. Raises `RunFileError` (see the module).
    """
    params = ArmParams() if params is None else params
    data = _text(data, name)
    text = _decoded(data, name)  # every byte must be UTF-8, whichever reader reads the numbers
    try:
        header = [h.strip() for h in next(csv.reader(io.StringIO(text.split("\n", 1)[0], newline="")))]
    except StopIteration:
        raise RunFileError(
            f"{name}: empty file (a header with t, d1, d2, d3, k1, k2, k3 is needed)"
        ) from None
    except csv.Error as exc:
        raise RunFileError(f"{name}: line 1: {exc}") from None
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise RunFileError(
            f"{name}: line 1: missing column(s) {', '.join(missing)} (needed: {', '.join(REQUIRED)})"
        )
    wanted = list(REQUIRED)
    has_rates = all(c in header for c in RATES)
    has_tau = all(c in header for c in INPUTS)
    wanted += list(RATES) * has_rates + list(INPUTS) * has_tau
    fast = None if data[:3] == b"\xef\xbb\xbf" else _fast_table(data, wanted, params.min_length)
    if fast is None:
        rows = csv.reader(io.StringIO(text, newline=""))
        next(rows)  # the header, read above
        table = _checked_rows(rows, header, wanted, name, params.min_length)
    else:
        table = fast

    def column_block(names: tuple[str, ...]) -> np.ndarray:
        return table[:, [wanted.index(c) for c in names]]  # a new C-ordered array

    t, q = column_block(REQUIRED[:1])[:, 0], column_block(REQUIRED[1:])
    qd = column_block(RATES) if has_rates else np.gradient(q, t, axis=0, edge_order=2)
    tau = column_block(INPUTS) if has_tau else np.zeros_like(q)
    info = {
        "source": name,
        "rates": "from the file" if has_rates else "finite differences of q",
        "inputs": "from the file" if has_tau else "zero (no tau columns)",
    }
    return Trajectory(t=t, q=q, qd=np.ascontiguousarray(qd), tau=tau, params=params, info=info)


def _checked_rows(rows, header: list[str], wanted: list[str], name: str, min_length: float) -> np.ndarray:
    """The row-by-row reader: every check, the first fault named by line and column."""
    index = [header.index(c) for c in wanted]
    values: list[list[float]] = []
    previous_t = -math.inf
    try:
        for row in rows:
            line = rows.line_num
            if not row or all(not f.strip() for f in row):
                continue  # a blank line
            if len(values) >= MAX_RUN_ROWS:
                raise RunFileError(f"{name}: more than {MAX_RUN_ROWS:,} data rows (the limit)")
            if len(row) < len(header):
                raise RunFileError(f"{name}: line {line}: {len(row)} fields, the header has {len(header)}")
            numbers = []
            for column, i in zip(wanted, index):
                text = row[i].strip()
                try:
                    x = float(text)
                except ValueError:
                    raise RunFileError(
                        f"{name}: line {line}, column {column}: {text[:40]!r} is not a number"
                    ) from None
                if not math.isfinite(x):
                    raise RunFileError(f"{name}: line {line}, column {column}: {text!r} is not finite")
                numbers.append(x)
            if numbers[0] <= previous_t:
                raise RunFileError(
                    f"{name}: line {line}, column t: {numbers[0]!r} s does not increase "
                    f"(previous {previous_t!r} s)"
                )
            previous_t = numbers[0]
            j = short_section(numbers[1:4], min_length)  # d1, d2, d3 follow t
            if j is not None:
                raise RunFileError(
                    f"{name}: line {line}, column d{j + 1}: {numbers[1 + j]!r} m is not above "
                    f"min_length = {min_length} m"
                )
            values.append(numbers)
    except csv.Error as exc:
        raise RunFileError(f"{name}: line {rows.line_num}: {exc}") from None
    if len(values) < 2:
        raise RunFileError(f"{name}: {len(values)} data row(s); a run needs at least 2")
    return np.array(values)


def sidecar_params(csv_path) -> ArmParams | None:
    """The parameters a run's JSON sidecar records (`trajectory_csv.sidecar_path`); None without one.

    Raises `RunFileError` naming the sidecar if it exists but cannot be read.
    """
    side = sidecar_path(Path(csv_path))
    if not side.is_file():
        return None
    try:
        params = json.loads(side.read_bytes())["params"]
        return ArmParams(**params)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RunFileError(f"{side}: cannot read the run's parameters ({exc})") from None
