"""Trajectory CSV files and their JSON sidecar (octarm_app.io.trajectory_csv)."""

from __future__ import annotations

import datetime as dt
import gzip
import hashlib
import io
import json
import math
import os
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest

import octarm_app as oa
from octarm_app import Schedule, Segment
from octarm_app.io import atomic_files
from octarm_app.io import trajectory_csv as tcsv
from octarm_app.io.trajectory_csv import write_trajectory

# The documented column list (README, "CSV format"), spelled out (not taken from the package).
EXPECTED_COLUMNS = (
    ["t", "d1", "d2", "d3", "k1", "k2", "k3"]
    + ["d1_dot", "d2_dot", "d3_dot", "k1_dot", "k2_dot", "k3_dot"]
    + ["tau1", "tau2", "tau3", "tau4", "tau5", "tau6"]
    + ["tip_x", "tip_z", "tip_angle", "kinetic_energy", "potential_energy"]
)

PARAMS = oa.ArmParams(
    mass=1.2,
    radius=0.03,
    mass_distribution="per_section",
    section_masses=(0.5, 0.4, 0.3),
    stiffness=(1.0, 1.0, 1.0, 0.01, 0.01, 0.01),
    damping=(0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3),
    gravity=(0.0, -9.81),
)
SCHEDULE = Schedule(
    (
        (Segment("sine", 0.0, amplitude=0.3, frequency=1.0),),
        (),
        (Segment("step", 1e-2, start=0.05, end=0.2),),
        (),
        (Segment("ramp", 0.0, start=0.0, end=0.3, end_value=1e-3),),
        (),
    )
)
Q0 = [0.3, 0.35, 0.4, 1.0, -0.5, 2.0]
QD0 = [0.01, 0.0, -0.02, 0.1, 0.2, -0.3]


@pytest.fixture(scope="module")
def traj():
    return oa.simulate(PARAMS, Q0, QD0, SCHEDULE, t_end=0.3, dt=1e-3, method="adaptive", rtol=1e-9)


def _expected_arrays(tr):
    """Column name -> the Trajectory's own array (what the CSV must hold, bit for bit)."""
    out = {"t": tr.t}
    for j, s in enumerate(("d1", "d2", "d3", "k1", "k2", "k3")):
        out[s] = tr.q[:, j]
        out[f"{s}_dot"] = tr.qd[:, j]
    for j in range(6):
        out[f"tau{j + 1}"] = tr.tau[:, j]
    out["tip_x"], out["tip_z"], out["tip_angle"] = tr.tip[:, 0], tr.tip[:, 1], tr.tip[:, 2]
    out["kinetic_energy"] = tr.kinetic_energy
    out["potential_energy"] = tr.potential_energy
    return out


def test_columns_constant_matches_the_format():
    assert list(tcsv.COLUMNS) == EXPECTED_COLUMNS


def test_csv_round_trip_is_bit_exact(traj, tmp_path):
    """write_trajectory, then numpy.genfromtxt(names=True): the columns, values equal to the last bit."""
    path = write_trajectory(traj, tmp_path / "out.csv")
    assert path == tmp_path / "out.csv"
    data = np.genfromtxt(path, names=True, delimiter=",")
    assert list(data.dtype.names) == EXPECTED_COLUMNS
    assert data.shape == (len(traj),)
    for name, arr in _expected_arrays(traj).items():
        assert np.array_equal(data[name], arr), name
    # The package's own reader and in-memory bytes agree with the file.
    cols = tcsv.read_trajectory_csv(path)
    assert list(cols) == EXPECTED_COLUMNS
    for name, arr in _expected_arrays(traj).items():
        assert np.array_equal(cols[name], arr), name
    assert path.read_bytes() == tcsv.csv_bytes(traj)


def test_csv_round_trip_with_pandas(traj, tmp_path):
    """The same file read by pandas.read_csv with no options, to the last bit (pandas >= 3 parses exactly)."""
    pd = pytest.importorskip("pandas", minversion="3.0")
    path = write_trajectory(traj, tmp_path / "out.csv")
    df = pd.read_csv(path)
    assert list(df.columns) == EXPECTED_COLUMNS
    for name, arr in _expected_arrays(traj).items():
        assert np.array_equal(df[name].to_numpy(), arr), name


def test_sidecar_json(traj, tmp_path):
    """out.csv -> out.json beside it, with params, q0, schedule, integrator, package_version, created.

    The recorded params and schedule rebuild equal objects (enough to reproduce the run).
    """
    path = write_trajectory(traj, tmp_path / "out.csv")
    side = tmp_path / "out.json"
    assert tcsv.sidecar_path(path) == side
    assert side.exists()
    meta = json.loads(side.read_text())
    for key in ("params", "q0", "schedule", "integrator", "package_version", "created"):
        assert key in meta, key
    assert oa.ArmParams(**meta["params"]) == PARAMS
    assert meta["q0"] == list(traj.q[0]) == Q0
    assert Schedule.from_dict(meta["schedule"]) == SCHEDULE
    assert meta["integrator"]["method"] == "adaptive"
    assert meta["integrator"]["rtol"] == 1e-9
    assert meta["package_version"] == oa.__version__
    created = dt.datetime.fromisoformat(meta["created"])
    assert created.tzinfo is not None
    assert abs((dt.datetime.now(dt.timezone.utc) - created).total_seconds()) < 3600


def test_no_sidecar_when_metadata_false(traj, tmp_path):
    write_trajectory(traj, tmp_path / "out.csv", metadata=False)
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]


# --------------------------------------------------------------------------- interrupted writes


def _interrupting_os(interrupt_on_call, mode):
    """A stand-in for the writer module's ``os``: its n-th fdopen'd file is interrupted mid-write.

    mode "write": the file receives half of the data, then KeyboardInterrupt;
    mode "fsync": all data is written, then fsync raises KeyboardInterrupt (before the rename).
    """
    calls = {"fdopen": 0}

    class HalfWriter:
        def __init__(self, f):
            self._f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._f.close()
            return False

        def write(self, data):
            self._f.write(data[: len(data) // 2])
            self._f.flush()
            raise KeyboardInterrupt

        def __getattr__(self, name):
            return getattr(self._f, name)

    def fdopen(fd, *args, **kwargs):
        calls["fdopen"] += 1
        f = os.fdopen(fd, *args, **kwargs)
        if calls["fdopen"] == interrupt_on_call and mode == "write":
            return HalfWriter(f)
        return f

    def fsync(fd):
        if calls["fdopen"] == interrupt_on_call and mode == "fsync":
            raise KeyboardInterrupt
        return os.fsync(fd)

    proxy = types.SimpleNamespace(
        **{name: getattr(os, name) for name in dir(os) if not name.startswith("__")}
    )
    proxy.fdopen = fdopen
    proxy.fsync = fsync
    return proxy


@pytest.mark.parametrize("mode", ["write", "fsync"])
@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_csv_write_leaves_no_partial_or_temp_file(traj, tmp_path, monkeypatch, mode, existing):
    """A KeyboardInterrupt while the CSV is being written: no partial out.csv, no temp files, old file kept.

    The writer's ``os`` is replaced (only inside octarm_app.io.atomic_files) so
    that the CSV's file receives half its bytes and then is interrupted (or is
    interrupted at fsync, before the rename). metadata=False isolates the CSV.
    """
    path = tmp_path / "out.csv"
    if existing:
        old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
        write_trajectory(old, path, metadata=False)
        good = path.read_bytes()
    monkeypatch.setattr(atomic_files, "os", _interrupting_os(1, mode))
    with pytest.raises(KeyboardInterrupt):
        write_trajectory(traj, path, metadata=False)
    monkeypatch.undo()
    if existing:
        assert sorted(os.listdir(tmp_path)) == ["out.csv"]
        assert path.read_bytes() == good
    else:
        assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("mode", ["write", "fsync"])
def test_interrupted_sidecar_write_keeps_existing_pair(traj, tmp_path, monkeypatch, mode):
    """Interrupted while writing the sidecar (written second): both old files intact, no temp files."""
    path = tmp_path / "out.csv"
    old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
    write_trajectory(old, path)
    good_csv, good_json = path.read_bytes(), (tmp_path / "out.json").read_bytes()
    monkeypatch.setattr(atomic_files, "os", _interrupting_os(2, mode))
    with pytest.raises(KeyboardInterrupt):
        write_trajectory(traj, path)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["out.csv", "out.json"]
    assert path.read_bytes() == good_csv
    assert (tmp_path / "out.json").read_bytes() == good_json


@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_csv_write_keeps_csv_and_sidecar_consistent(traj, tmp_path, monkeypatch, existing):
    """Interrupted while writing the CSV (written first): the pair on disk must still match.

    Either the old pair is intact, or (no previous file) nothing is left behind.
    """
    path = tmp_path / "out.csv"
    before = {}
    if existing:
        old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
        write_trajectory(old, path)
        before = {name: (tmp_path / name).read_bytes() for name in ("out.csv", "out.json")}
    monkeypatch.setattr(atomic_files, "os", _interrupting_os(1, "write"))  # the first of the two files
    with pytest.raises(KeyboardInterrupt):
        write_trajectory(traj, path)
    monkeypatch.undo()
    after = {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)}
    assert after == before


# --------------------------------------------------------------------------- streaming writer


def _reference_bytes(table) -> bytes:
    """The whole CSV of a table in one piece: what the streaming paths must reproduce chunk by chunk."""
    return tcsv.csv_header() + tcsv.format_rows(table)


def _significant_digits(field: str) -> int:
    """Significant digits of a decimal written as text ("-1.50e-3" -> 2, "0.0012" -> 2, "-0" -> 1)."""
    mantissa = field.lstrip("+-").lower().split("e")[0].replace(".", "").lstrip("0").rstrip("0")
    return max(len(mantissa), 1)


def _awkward_table(n=500, seed=7):
    """Random float64 rows with negative zero, subnormals, tiny and huge values, integers, nan and inf."""
    rng = np.random.default_rng(seed)
    ncols = len(EXPECTED_COLUMNS)
    table = rng.standard_normal((n, ncols)) * 10.0 ** rng.integers(-300, 300, size=(n, ncols))
    specials = np.array(
        [-0.0, 0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, -1e300, 1e-300]
        + [1.0, -3.0, 0.1, 1 / 3, 123456789012345678.0, 2.0**53 + 2, np.nan, np.inf, -np.inf]
    )
    mask = rng.random((n, ncols)) < 0.2
    table[mask] = rng.choice(specials, size=int(mask.sum()))
    table[0, : len(specials)] = specials
    return table


def test_every_number_reads_back_to_the_same_float64_in_its_shortest_decimal():
    """The format's definition: each field, read by Python's float(), is the table's value bit for bit
    (the sign of zero, NaN, infinities, subnormals included), with no more significant digits than
    repr() needs (the shortest decimal that round-trips); plain commas and line ends."""
    table = _awkward_table()
    assert np.signbit(table[0, 0]) and table[0, 0] == 0.0  # a negative zero is in it
    assert tcsv.csv_header() == (",".join(EXPECTED_COLUMNS) + "\n").encode()
    text = tcsv.format_rows(table).decode("ascii")
    assert text.endswith("\n") and '"' not in text
    rows = [line.split(",") for line in text[:-1].split("\n")]
    assert len(rows) == table.shape[0] and {len(r) for r in rows} == {table.shape[1]}
    back = np.array([[float(x) for x in row] for row in rows])
    assert np.array_equal(back.view(np.uint64)[~np.isnan(back)], table.view(np.uint64)[~np.isnan(table)])
    assert np.array_equal(np.isnan(back), np.isnan(table))
    for row, values in zip(rows, table.tolist()):
        for field, x in zip(row, values):
            if math.isfinite(x):
                assert _significant_digits(field) <= _significant_digits(repr(x)), (field, repr(x))
    assert rows[0][0] == "-0"
    # non-contiguous views and slices format like copies
    assert tcsv.format_rows(np.asfortranarray(table)[5:9]) == tcsv.format_rows(table[5:9].copy())
    assert tcsv.format_rows(table[:9]) + tcsv.format_rows(table[9:]) == tcsv.format_rows(table)


def test_csv_bytes_is_the_header_and_rows_of_the_trajectory_table(traj):
    columns = _expected_arrays(traj)
    table = np.column_stack([columns[name] for name in EXPECTED_COLUMNS])
    data = tcsv.csv_bytes(traj)
    assert data == _reference_bytes(table)
    back = np.loadtxt(io.BytesIO(data), delimiter=",", skiprows=1)
    assert np.array_equal(back, table)


def test_format_rows_of_no_rows_and_bad_shapes():
    assert tcsv.format_rows(np.empty((0, len(EXPECTED_COLUMNS)))) == b""
    with pytest.raises(ValueError, match="shape"):
        tcsv.format_rows(np.zeros((3, len(EXPECTED_COLUMNS) - 1)))
    with pytest.raises(ValueError, match="shape"):
        tcsv.format_rows(np.zeros(len(EXPECTED_COLUMNS)))
    with pytest.raises(ValueError, match="real numbers"):
        tcsv.format_rows(np.zeros((2, len(EXPECTED_COLUMNS)), dtype=complex))


def _chunks_of(table, sizes):
    a = 0
    for size in sizes:
        yield table[a : a + size]
        a += size
    assert a == len(table)


@pytest.mark.parametrize("sizes", [[500], [1, 0, 2, 97, 400], [250, 250]])
def test_write_csv_stream_returns_rows_and_sha256_of_what_it_wrote(sizes):
    table = _awkward_table()
    reference = _reference_bytes(table)
    buf = io.BytesIO()
    rows, sha = tcsv.write_csv_stream(_chunks_of(table, sizes), buf)
    assert buf.getvalue() == reference
    assert rows == len(table) == reference.count(b"\n") - 1
    assert sha == hashlib.sha256(reference).hexdigest()


def test_write_csv_stream_with_no_chunks_writes_the_header():
    buf = io.BytesIO()
    assert tcsv.write_csv_stream([], buf) == (0, hashlib.sha256(buf.getvalue()).hexdigest())
    assert buf.getvalue() == (",".join(EXPECTED_COLUMNS) + "\n").encode()


def test_write_csv_stream_writes_each_chunk_before_taking_the_next():
    """Streaming: when chunk k is requested, chunks 0 .. k-1 are already written (bounded memory)."""
    table = _awkward_table(n=40)
    written: list[bytes] = []

    class Sink:
        def write(self, data):
            written.append(bytes(data))
            return len(data)

    def chunks():
        for k in range(4):
            assert len(written) == 1 + k  # the header, then one write per earlier chunk
            yield table[10 * k : 10 * k + 10]

    rows, _ = tcsv.write_csv_stream(chunks(), Sink())
    assert rows == 40 and b"".join(written) == _reference_bytes(table)


def test_write_csv_stream_into_gzip_and_zip_hashes_the_uncompressed_bytes():
    table = _awkward_table(n=200)
    reference = _reference_bytes(table)
    gz_buf = io.BytesIO()
    with gzip.GzipFile(fileobj=gz_buf, mode="wb") as gz:
        rows, sha = tcsv.write_csv_stream(_chunks_of(table, [64, 64, 72]), gz)
    assert gzip.decompress(gz_buf.getvalue()) == reference
    assert (rows, sha) == (200, hashlib.sha256(reference).hexdigest())
    zip_buf = io.BytesIO()
    with zipfile.ZipFile(zip_buf, "w", compression=zipfile.ZIP_DEFLATED) as zf, zf.open("run.csv", "w") as f:
        rows, sha = tcsv.write_csv_stream(_chunks_of(table, [200]), f)
    with zipfile.ZipFile(zip_buf) as zf:
        assert zf.read("run.csv") == reference
    assert (rows, sha) == (200, hashlib.sha256(reference).hexdigest())


def test_csv_digest_counts_complete_data_rows_fed_in_any_pieces():
    data = _reference_bytes(_awkward_table(n=30))
    digest = tcsv.CsvDigest()
    for a in range(0, len(data), 7):
        digest.update(data[a : a + 7])
    assert digest.rows == 30 and digest.size == len(data)
    assert digest.hexdigest() == hashlib.sha256(data).hexdigest()
    cut = tcsv.CsvDigest()
    cut.update(data[:-5])  # the last row without its end
    assert cut.rows == 29


# --------------------------------------------------------------------------- sidecar checksum, verify


def test_sidecar_records_the_csv_name_rows_and_sha256(traj, tmp_path):
    path = write_trajectory(traj, tmp_path / "run 1.csv")
    meta = json.loads((tmp_path / "run 1.json").read_text())
    data = path.read_bytes()
    assert meta["csv"] == {
        "file": "run 1.csv",
        "rows": len(traj),
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    assert meta["samples"] == len(traj) == data.count(b"\n") - 1
    assert tcsv.verify_trajectory_files(path) == []


def test_run_metadata_without_rows():
    meta = tcsv.run_metadata(
        PARAMS,
        None,
        None,
        {"method": "rk4", "dt": 0.001, "schedule": SCHEDULE.to_dict()},
        csv_rows=0,
        csv_sha256=hashlib.sha256(tcsv.csv_header()).hexdigest(),
        csv_name="empty.csv",
    )
    assert meta["q0"] is None and meta["qd0"] is None
    assert meta["samples"] == 0
    assert meta["integrator"] == {"method": "rk4", "dt": 0.001}
    assert Schedule.from_dict(meta["schedule"]) == SCHEDULE
    assert oa.ArmParams(**meta["params"]) == PARAMS
    assert meta["csv"]["file"] == "empty.csv"
    assert [c["name"] for c in meta["columns"]] == EXPECTED_COLUMNS
    json.dumps(meta)  # JSON-ready


def test_trajectory_metadata_matches_run_metadata(traj):
    kw = dict(csv_rows=len(traj), csv_sha256="0" * 64, csv_name="x.csv")
    a = tcsv.trajectory_metadata(traj, **kw)
    b = tcsv.run_metadata(traj.params, traj.q[0], traj.qd[0], traj.info, **kw)
    a.pop("created"), b.pop("created")
    assert a == b
    assert a["qd0"] == QD0


def _replace_one_digit(path):
    data = bytearray(path.read_bytes())
    i = data.index(b"\n") + 3  # inside the first data row, a digit of t = 0 or after it
    while not chr(data[i]).isdigit():
        i += 1
    data[i] = ord("7") if data[i] != ord("7") else ord("8")
    path.write_bytes(bytes(data))


def test_verify_reports_a_changed_value(traj, tmp_path):
    path = write_trajectory(traj, tmp_path / "out.csv")
    _replace_one_digit(path)
    problems = tcsv.verify_trajectory_files(path)
    assert len(problems) == 1 and "SHA-256" in problems[0], problems


def test_verify_reports_a_missing_row(traj, tmp_path):
    path = write_trajectory(traj, tmp_path / "out.csv")
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:-1]))
    problems = tcsv.verify_trajectory_files(path)
    assert any(f"{len(traj) - 1} data rows, the sidecar records {len(traj)}" in p for p in problems)
    assert any("SHA-256" in p for p in problems)


def test_verify_reports_a_missing_sidecar_and_a_missing_csv(traj, tmp_path):
    path = write_trajectory(traj, tmp_path / "out.csv", metadata=False)
    [problem] = tcsv.verify_trajectory_files(path)
    assert "no sidecar" in problem and "out.json" in problem
    problems = tcsv.verify_trajectory_files(tmp_path / "other.csv")
    assert any("no such file" in p for p in problems)


def test_verify_reports_a_sidecar_that_names_another_file(traj, tmp_path):
    write_trajectory(traj, tmp_path / "a.csv")
    os.rename(tmp_path / "a.csv", tmp_path / "b.csv")
    os.rename(tmp_path / "a.json", tmp_path / "b.json")
    [problem] = tcsv.verify_trajectory_files(tmp_path / "b.csv")
    assert "'a.csv'" in problem and "'b.csv'" in problem


def test_verify_reports_a_sidecar_without_checksum(traj, tmp_path):
    path = write_trajectory(traj, tmp_path / "out.csv")
    side = tmp_path / "out.json"
    meta = json.loads(side.read_text())
    del meta["csv"]
    side.write_text(json.dumps(meta))
    [problem] = tcsv.verify_trajectory_files(path)
    assert "no CSV row count and SHA-256" in problem
    side.write_text("{not json")
    [problem] = tcsv.verify_trajectory_files(path)
    assert "cannot read the sidecar" in problem


def test_gzip_csv_pair(traj, tmp_path):
    """out.csv.gz holds the same bytes compressed; its sidecar is out.json and hashes the plain bytes."""
    path = write_trajectory(traj, tmp_path / "out.csv.gz")
    assert sorted(os.listdir(tmp_path)) == ["out.csv.gz", "out.json"]
    assert tcsv.sidecar_path(path) == tmp_path / "out.json"
    plain = gzip.decompress(path.read_bytes())
    assert plain == tcsv.csv_bytes(traj)
    meta = json.loads((tmp_path / "out.json").read_text())
    assert meta["csv"] == {
        "file": "out.csv.gz",
        "rows": len(traj),
        "sha256": hashlib.sha256(plain).hexdigest(),
    }
    assert tcsv.verify_trajectory_files(path) == []
    # the same content compressed differently still verifies; other content does not
    path.write_bytes(gzip.compress(plain, compresslevel=1))
    assert tcsv.verify_trajectory_files(path) == []
    path.write_bytes(gzip.compress(plain[:-1] + b"5\n"))
    [problem] = tcsv.verify_trajectory_files(path)
    assert "SHA-256" in problem
    path.write_bytes(gzip.compress(plain)[:-20])  # truncated
    [problem] = tcsv.verify_trajectory_files(path)
    assert "cannot read" in problem


# --------------------------------------------------------------------------- rename order


def _os_failing_replace(fail_on_call):
    """A stand-in for the writer module's ``os`` whose n-th ``replace`` raises (a crash between renames)."""
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == fail_on_call:
            raise KeyboardInterrupt
        return os.replace(src, dst)

    proxy = types.SimpleNamespace(
        **{name: getattr(os, name) for name in dir(os) if not name.startswith("__")}
    )
    proxy.replace = replace
    return proxy, calls


@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_between_the_two_renames_verify_reveals_it(traj, tmp_path, monkeypatch, existing):
    """The CSV is renamed first, then the sidecar: stopped in between, the new CSV sits beside
    the old sidecar (or none), and verify says they do not belong together."""
    path = tmp_path / "out.csv"
    side = tmp_path / "out.json"
    if existing:
        write_trajectory(oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3), path)
        old_json = side.read_bytes()
        assert tcsv.verify_trajectory_files(path) == []
    proxy, calls = _os_failing_replace(2)
    monkeypatch.setattr(atomic_files, "os", proxy)
    with pytest.raises(KeyboardInterrupt):
        write_trajectory(traj, path)
    monkeypatch.undo()
    assert [Path(c).name for c in calls] == ["out.csv", "out.json"]
    # the new CSV is in place, complete; no temporary file is left
    assert path.read_bytes() == tcsv.csv_bytes(traj)
    problems = tcsv.verify_trajectory_files(path)
    if existing:
        assert sorted(os.listdir(tmp_path)) == ["out.csv", "out.json"]
        assert side.read_bytes() == old_json  # the old sidecar, untouched
        assert any("SHA-256" in p for p in problems), problems
        assert any(f"{len(traj)} data rows, the sidecar records 11" in p for p in problems), problems
    else:
        assert sorted(os.listdir(tmp_path)) == ["out.csv"]
        assert len(problems) == 1 and "no sidecar" in problems[0], problems


def test_no_metadata_removes_an_older_sidecar(traj, tmp_path):
    path = tmp_path / "out.csv"
    write_trajectory(oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3), path)
    assert sorted(os.listdir(tmp_path)) == ["out.csv", "out.json"]
    write_trajectory(traj, path, metadata=False)
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]
    assert path.read_bytes() == tcsv.csv_bytes(traj)


def test_no_metadata_removes_the_old_sidecar_before_the_new_csv_is_renamed(traj, tmp_path, monkeypatch):
    path = tmp_path / "out.csv"
    write_trajectory(oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3), path)
    old_csv = path.read_bytes()
    proxy, _calls = _os_failing_replace(1)  # stop at the CSV's rename
    monkeypatch.setattr(atomic_files, "os", proxy)
    with pytest.raises(KeyboardInterrupt):
        write_trajectory(traj, path, metadata=False)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["out.csv"]  # no temporary file, the sidecar already gone
    assert path.read_bytes() == old_csv
