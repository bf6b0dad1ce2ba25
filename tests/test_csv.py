"""Trajectory CSV files and their JSON sidecar (octarm_app.io.trajectory_csv)."""

from __future__ import annotations

import datetime as dt
import json
import os
import types

import numpy as np
import pytest

import octarm_app as oa
from octarm_app import Schedule, Segment
from octarm_app.io import trajectory_csv as tcsv

# The column list of the brief, spelled out (not taken from the package).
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
    """to_csv, then numpy.genfromtxt(names=True): exactly the columns, values equal to the last bit."""
    path = traj.to_csv(tmp_path / "out.csv")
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
    path = traj.to_csv(tmp_path / "out.csv")
    df = pd.read_csv(path)
    assert list(df.columns) == EXPECTED_COLUMNS
    for name, arr in _expected_arrays(traj).items():
        assert np.array_equal(df[name].to_numpy(), arr), name


def test_sidecar_json(traj, tmp_path):
    """out.csv -> out.json beside it, with params, q0, schedule, integrator, package_version, created.

    The recorded params and schedule rebuild equal objects (enough to reproduce the run).
    """
    path = traj.to_csv(tmp_path / "out.csv")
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
    traj.to_csv(tmp_path / "out.csv", metadata=False)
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

    The writer's ``os`` is replaced (only inside octarm_app.io.trajectory_csv) so
    that the CSV's file receives half its bytes and then is interrupted (or is
    interrupted at fsync, before the rename). metadata=False isolates the CSV.
    """
    path = tmp_path / "out.csv"
    if existing:
        old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
        old.to_csv(path, metadata=False)
        good = path.read_bytes()
    monkeypatch.setattr(tcsv, "os", _interrupting_os(1, mode))
    with pytest.raises(KeyboardInterrupt):
        traj.to_csv(path, metadata=False)
    monkeypatch.undo()
    if existing:
        assert sorted(os.listdir(tmp_path)) == ["out.csv"]
        assert path.read_bytes() == good
    else:
        assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("mode", ["write", "fsync"])
def test_interrupted_sidecar_write_keeps_existing_pair(traj, tmp_path, monkeypatch, mode):
    """Interrupted while writing the sidecar (written first): both old files intact, no temp files."""
    path = tmp_path / "out.csv"
    old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
    old.to_csv(path)
    good_csv, good_json = path.read_bytes(), (tmp_path / "out.json").read_bytes()
    monkeypatch.setattr(tcsv, "os", _interrupting_os(1, mode))
    with pytest.raises(KeyboardInterrupt):
        traj.to_csv(path)
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["out.csv", "out.json"]
    assert path.read_bytes() == good_csv
    assert (tmp_path / "out.json").read_bytes() == good_json


@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_csv_write_keeps_csv_and_sidecar_consistent(traj, tmp_path, monkeypatch, existing):
    """Interrupted while writing the CSV (after the sidecar): the pair on disk must still match.

    Either the old pair is intact, or (no previous file) nothing is left behind.
    """
    path = tmp_path / "out.csv"
    before = {}
    if existing:
        old = oa.simulate(PARAMS, Q0, None, None, t_end=0.01, dt=1e-3)
        old.to_csv(path)
        before = {name: (tmp_path / name).read_bytes() for name in ("out.csv", "out.json")}
    monkeypatch.setattr(tcsv, "os", _interrupting_os(2, "write"))  # the second of the two files
    with pytest.raises(KeyboardInterrupt):
        traj.to_csv(path)
    monkeypatch.undo()
    after = {name: (tmp_path / name).read_bytes() for name in os.listdir(tmp_path)}
    assert after == before
