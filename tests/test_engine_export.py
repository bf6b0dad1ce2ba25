"""What a live export states: the parameters in force at its first row, however many changes came before;
and the world's columns of every row (point forces, contact per obstacle, the pull)."""

from __future__ import annotations

import gzip
import io
import json
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from octarm_app.core.trajectory import Trajectory
from octarm_app.core.world import Disc, Plane
from octarm_app.io import trajectory_csv
from octarm_app.io.downloads import csv_gz_bytes, run_zip_bytes
from octarm_app.io.presets import load_preset
from octarm_app.io.run_csv import read_run
from octarm_app.io.trajectory_csv import (
    COLUMNS,
    csv_bytes,
    trajectory_columns,
    trajectory_table,
    world_columns,
)
from octarm_app.kernels import layout
from octarm_app.kernels.layout import SAMPLE_T
from octarm_app.kernels.world import world_contacts
from octarm_app.live import engine as eng
from octarm_app.live.world_inputs import PULL_MAX_FORCE

CHANGES = 1200  # parameter changes: more than the engine keeps events of (MAX_EVENTS)


@pytest.fixture(scope="module")
def preset():
    return load_preset("octarm_interactive")


def in_force(log: list[tuple[float, float]], t: float, initial: float) -> float:
    """The mass [kg] of the last change at or before simulated time t [s] in ``log`` ((t, mass) pairs)."""
    chosen = initial
    for t_change, mass in log:
        if t_change <= t:
            chosen = mass
    return chosen


@pytest.mark.parametrize("capacity", [eng.RECORDER_CAPACITY, 1_100])
def test_sidecar_states_the_parameters_in_force_at_the_first_kept_row(preset, capacity):
    """A long slider drag (one change per event) between recorded rows, then a download: the sidecar's
    parameters are those in force at the first row the recording kept, whether that is the reset's
    row or, once the ring is full, a later one."""
    assert CHANGES > eng.MAX_EVENTS
    e = eng.SimEngine(preset, recorder_capacity=capacity)
    e._apply(eng.Step(eng.PHYSICS_DT))  # the changes fall between recorded rows
    log = []
    for i in range(CHANGES):
        mass = preset.params.mass + 0.001 * (i + 1)
        log.append((e.snapshot().t, mass))
        e._apply(eng.UpdateParams({"mass": mass}))
        e._apply(eng.Step(eng.RECORD_EVERY * eng.PHYSICS_DT))
    export, chunks = e.export()
    data, rows = run_zip_bytes(chunks, "run", export.params, export.info, export.columns)
    assert rows == min(capacity, CHANGES + 1)
    archive = zipfile.ZipFile(io.BytesIO(data))
    meta = json.loads(archive.read("run.json"))
    csv_rows = np.loadtxt(io.StringIO(archive.read("run.csv").decode()), delimiter=",", skiprows=1)
    t_first = float(csv_rows[0, 0])
    expected = in_force(log, t_first, preset.params.mass)
    assert meta["params"]["mass"] == expected
    assert export.params.mass == expected
    traj = e.trajectory()
    assert traj.t[0] == t_first and traj.params.mass == expected
    assert traj.t[0] == e.recent(1e9)[0, SAMPLE_T]


def test_changes_at_a_rows_time_count_for_that_row(preset):
    """While paused every change falls at the time of the reset's row: the last one is that row's."""
    e = eng.SimEngine(preset)
    radii = [0.02 + 1e-5 * i for i in range(eng.MAX_EVENTS + 5)]
    for radius in radii:
        e._apply(eng.UpdateParams({"radius": radius}))  # paused: every change at t = 0
    export, _ = e.export()
    assert export.params == preset.params.replace(radius=radii[-1])


def test_param_log_keeps_what_the_kept_rows_need_and_no_more(preset):
    """Trimming to the oldest kept row keeps the entry in force there; a change no row saw alone (the
    next came before the next row) is replaced, so the log holds at most one entry per row plus one."""
    from octarm_app.live.param_log import ParamLog

    dt, every = 0.5, 2  # rows at t = 0, 1, 2, ...
    base = preset.params
    p1, p2, p3, p4 = (base.replace(mass=m) for m in (1.0, 2.0, 3.0, 4.0))
    log = ParamLog(base, dt, every)
    log.change(1, p1)  # t = 0.5: the row at t = 1 sees it
    log.change(3, p2)  # t = 1.5: the row at t = 2 would see it, but p3 comes first
    log.change(4, p3)  # t = 2.0: a change at a row's time counts for that row
    assert len(log) == 3
    assert (log.at(0.0), log.at(1.0), log.at(2.0)) == (base, p1, p3)
    log.change(4, p4)  # paused: only the last change at one time was ever in force
    assert len(log) == 3 and log.at(2.0) == p4
    log.trim(1.0)
    assert len(log) == 2 and log.at(1.0) == p1 and log.at(3.0) == p4
    log.trim(2.0)
    assert len(log) == 1 and log.at(2.0) == p4


def test_the_parameter_log_of_a_long_drag_is_bounded_by_the_rows_kept(preset):
    """A thousand changes between two rows keep one entry; with a small ring, the log is no longer
    than the rows kept plus one."""
    e = eng.SimEngine(preset, recorder_capacity=50)
    for i in range(1000):
        e._apply(eng.UpdateParams({"mass": preset.params.mass + 0.001 * (i + 1)}))
    e._apply(eng.Step(eng.PHYSICS_DT))
    for i in range(300):
        e._apply(eng.UpdateParams({"mass": preset.params.mass - 0.001 * (i + 1)}))
        e._apply(eng.Step(eng.PHYSICS_DT))
    kept = e.snapshot().recorded
    assert kept == 50
    assert len(e._state.param_log) <= kept + 1


# --------------------------------------------------------------------------- the world's columns

GRAVITY = (0.0, -9.81)  # [m/s^2] the interactive preset has none: an arm that rests on a floor needs it
FLOOR = Plane(point=(0.0, -0.08), normal=(0.0, 1.0))  # below the straight arm, within its sag
DISC = Disc(center=(0.6, 0.06), radius=0.05)  # overlaps the straight arm's tube (radius 0.03)


def _download(e: eng.SimEngine) -> tuple[dict[str, np.ndarray], bytes]:
    """The live ``.csv.gz`` download as the browser gets it, read back by column; and its bytes."""
    export, chunks = e.export()
    data, rows, _ = csv_gz_bytes(chunks, export.columns)
    text = gzip.decompress(data).decode()
    header = text.split("\n", 1)[0].split(",")
    assert tuple(header) == export.columns and rows == export.rows
    table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    return {name: table[:, j] for j, name in enumerate(header)}, data


def _state(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    q = np.column_stack([cols[s] for s in layout.STATE_NAMES])
    qd = np.column_stack([cols[f"{s}_dot"] for s in layout.STATE_NAMES])
    return q, qd


def _contacts(params, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Per row, `world_contacts`' summary (obstacles, 6) called directly at the row's q, q'."""
    pvec = params.to_vector()
    out = np.zeros((q.shape[0], len(params.obstacles), layout.CONTACT_SUMMARY_SIZE))
    for n in range(q.shape[0]):
        world_contacts(q[n].copy(), qd[n].copy(), pvec, np.zeros(layout.N_DOF), out[n])
    return out


def _contact_columns(cols: dict[str, np.ndarray], o: int) -> np.ndarray:
    return np.column_stack([cols[f"contact{o}_{what}"] for what in ("fx", "fz", "points")])


def test_an_arm_resting_on_a_floor_downloads_its_contact_row_by_row(preset):
    """A payload-laden arm let down onto a floor: each row's contact columns are `world_contacts` at
    that row's q, q' with the parameters set (built here, not read from the engine), points in
    contact where it rests; the whole-trajectory CSV has the same bytes, and the file loads back."""
    params = preset.params.replace(gravity=GRAVITY, payload=0.3, obstacles=(FLOOR,))
    e = eng.SimEngine(preset, recorder_capacity=2000)
    e._apply(eng.UpdateParams({"gravity": GRAVITY, "payload": 0.3, "obstacles": (FLOOR,)}))
    assert e.snapshot().params == params
    for _ in range(2):
        e._apply(eng.Step(1.0))
    assert e.snapshot().failure is None
    cols, data = _download(e)
    assert tuple(cols)[len(COLUMNS) :] == ("contact1_fx", "contact1_fz", "contact1_points")
    q, qd = _state(cols)
    expected = _contacts(params, q, qd)[:, 0, :3]
    np.testing.assert_allclose(_contact_columns(cols, 1), expected, rtol=1e-12, atol=1e-12)
    resting = cols["t"] >= 1.5  # let down within the first second, at rest on the floor since
    assert np.all(cols["contact1_points"][resting] > 0)
    assert np.all(cols["contact1_fz"][resting] > 0)  # the floor pushes up
    assert csv_bytes(e.trajectory()) == gzip.decompress(data)
    back = read_run(data, "live.csv.gz", params)  # as "Load CSV" and `octarm-app render` read it
    np.testing.assert_array_equal(back.t, cols["t"])
    np.testing.assert_array_equal(back.q, q)


def test_obstacles_added_and_removed_while_recording_fill_their_columns_only_while_they_exist(preset):
    """Columns for the most obstacles any row had: empty (nan) before an obstacle is added and after
    it is removed, the kernels' values (for the parameters of that row) while it exists."""
    e = eng.SimEngine(preset, recorder_capacity=2000)
    far_floor = Plane(point=(0.0, -0.5), normal=(0.0, 1.0))  # out of the arm's reach: no contact
    with_disc = preset.params.replace(obstacles=(DISC,))
    with_both = preset.params.replace(obstacles=(DISC, far_floor))
    times = []
    for obstacles in ((DISC,), (DISC, far_floor), (DISC,)):
        e._apply(eng.Step(0.5))
        times.append(e.snapshot().t)
        e._apply(eng.UpdateParams({"obstacles": obstacles}))
    e._apply(eng.Step(0.3))
    cols, data = _download(e)
    names = tuple(cols)[len(COLUMNS) :]
    assert names == tuple(f"contact{o}_{w}" for o in (1, 2) for w in ("fx", "fz", "points"))
    np.testing.assert_array_equal(read_run(data, "live.csv.gz").t, cols["t"])  # empty cells load back
    t = cols["t"]
    q, qd = _state(cols)
    before, after = t < times[0], t >= times[2]
    disc, both = (t >= times[0]) & (t < times[1]), (t >= times[1]) & (t < times[2])
    assert before.sum() > 50 and disc.sum() > 50 and both.sum() > 50 and after.sum() > 50
    assert (
        np.isnan(_contact_columns(cols, 1)[before]).all() and np.isnan(_contact_columns(cols, 2)[~both]).all()
    )
    first_with_disc = int(np.argmax(disc))
    assert t[first_with_disc] == times[0] and cols["contact1_points"][first_with_disc] > 0  # in the arm's way
    for rows, params in ((disc | after, with_disc), (both, with_both)):
        expected = _contacts(params, q[rows], qd[rows])[:, :, :3]
        for o in range(len(params.obstacles)):
            np.testing.assert_allclose(
                _contact_columns(cols, o + 1)[rows], expected[:, o], rtol=1e-12, atol=1e-12
            )
    assert np.all(cols["contact2_points"][both] == 0) and np.all(cols["contact2_fx"][both] == 0)


def _spring(anchor: tuple[float, float], tip: np.ndarray, k: float) -> np.ndarray:
    """k (anchor - tip) [N] per row, its size capped at the pull's largest force."""
    force = k * (np.asarray(anchor) - tip)
    size = np.hypot(force[:, 0], force[:, 1])[:, None]
    return np.where(size > PULL_MAX_FORCE, force * (PULL_MAX_FORCE / np.maximum(size, 1e-300)), force)


def test_a_pull_downloads_its_spring_force_from_each_rows_tip_and_anchor(preset):
    """The tip pulled to an anchor, the anchor moved far away (the force capped), then released:
    pull_fx, pull_fz are k (anchor - tip) at each row's tip (the CSV's own tip columns), capped, and 0
    before the pull and after its release."""
    k = 30.0
    e = eng.SimEngine(preset, recorder_capacity=2000)
    e._apply(eng.SetPullStiffness(k))
    e._apply(eng.Step(0.2))
    times, anchors = [], [(0.6, 0.4), (5.0, 5.0)]
    for command in (eng.StartPull(2, 1.0, *anchors[0]), eng.MovePull(*anchors[1]), eng.EndPull()):
        times.append(e.snapshot().t)
        e._apply(command)
        e._apply(eng.Step(0.4))
    cols, _ = _download(e)
    assert tuple(cols)[len(COLUMNS) :] == ("pull_fx", "pull_fz")
    t, force = cols["t"], np.column_stack([cols["pull_fx"], cols["pull_fz"]])
    tip = np.column_stack([cols["tip_x"], cols["tip_z"]])
    idle = (t < times[0]) | (t >= times[2])
    assert idle.sum() > 50 and np.all(force[idle] == 0.0)
    for anchor, start, end in ((anchors[0], times[0], times[1]), (anchors[1], times[1], times[2])):
        rows = (t >= start) & (t < end)
        assert rows.sum() > 50
        np.testing.assert_allclose(force[rows], _spring(anchor, tip[rows], k), rtol=1e-9, atol=1e-9)
    moved = (t >= times[1]) & (t < times[2])
    np.testing.assert_allclose(np.hypot(*force[moved].T), PULL_MAX_FORCE, rtol=1e-12)  # far: capped
    assert np.all(np.hypot(*force[(t >= times[0]) & (t < times[1])].T) < PULL_MAX_FORCE * 1.01)


def test_a_recording_without_a_world_has_exactly_todays_columns(preset):
    """A payload (no column of its own) and a pull started and released before any row was recorded
    under it add nothing: the download's columns, rows and sidecar are as before the world existed."""
    e = eng.SimEngine(preset, recorder_capacity=2000)
    e._apply(eng.UpdateParams({"payload": 0.3}))
    e._apply(eng.StartPull(2, 1.0, 0.6, 0.4))
    e._apply(eng.EndPull())
    e._apply(eng.Step(0.5))
    export, chunks = e.export()
    assert export.columns == COLUMNS and export.info["world_columns"] is None
    assert all(chunk.shape[1] == len(COLUMNS) for chunk in chunks)
    traj = e.trajectory()
    assert traj.world is None and trajectory_columns(traj) == COLUMNS
    export, chunks = e.export()
    data, _ = run_zip_bytes(chunks, "run", export.params, export.info, export.columns)
    meta = json.loads(zipfile.ZipFile(io.BytesIO(data)).read("run.json"))
    assert [c["name"] for c in meta["columns"]] == list(COLUMNS) and meta["world_columns"] is None


def test_the_pull_log_of_a_long_drag_is_bounded_by_the_rows_kept(preset):
    """A thousand anchor moves between two rows keep one entry; with a small ring, the pull's log is
    no longer than the rows kept plus one."""
    e = eng.SimEngine(preset, recorder_capacity=50)
    e._apply(eng.StartPull(2, 1.0, 0.6, 0.4))
    for i in range(1000):
        e._apply(eng.MovePull(0.6, 0.4 + 1e-4 * i))
    assert len(e._state.pull_log) == 1
    for i in range(300):
        e._apply(eng.MovePull(0.6, 0.4 - 1e-4 * i))
        e._apply(eng.Step(eng.PHYSICS_DT))
    kept = e.snapshot().recorded
    assert kept == 50
    assert len(e._state.pull_log) <= kept + 1


def test_point_forces_come_first_and_match_what_simulate_writes_for_the_same_rows():
    """A preset with two point forces, a floor and a disc, the disc removed mid-recording: the load
    columns are the forces, and while both obstacles exist each row's world columns are those the
    `octarm-app simulate` writer computes for the same q, q' (`trajectory_table`); after the removal
    the disc's columns are empty and the floor's still follow the loads."""
    world = load_preset(str(Path(__file__).with_name("world_preset.toml")))
    params = world.params
    assert len(params.loads) == 2 and len(params.obstacles) == 2
    e = eng.SimEngine(world, recorder_capacity=2000)
    e._apply(eng.Step(0.4))
    removed = e.snapshot().t
    e._apply(eng.UpdateParams({"obstacles": params.obstacles[:1]}))
    e._apply(eng.Step(0.4))
    cols, _ = _download(e)
    names = tuple(cols)[len(COLUMNS) :]
    assert names == tuple(name for name, _ in world_columns(params))  # as simulate names them
    for r, load in enumerate(params.loads, start=1):
        assert np.all(cols[f"load{r}_fx"] == load.force[0]) and np.all(cols[f"load{r}_fz"] == load.force[1])
    t = cols["t"]
    q, qd = _state(cols)
    both = t < removed
    run = Trajectory(t=t[both], q=q[both], qd=qd[both], tau=np.zeros_like(q[both]), params=params)
    written = trajectory_table(run)[:, len(COLUMNS) :]
    np.testing.assert_array_equal(np.column_stack([cols[n][both] for n in names]), written)
    assert np.isnan(_contact_columns(cols, 2)[~both]).all()
    floor_only = params.replace(obstacles=params.obstacles[:1])
    expected = _contacts(floor_only, q[~both], qd[~both])[:, 0, :3]
    np.testing.assert_allclose(_contact_columns(cols, 1)[~both], expected, rtol=1e-12, atol=1e-12)


def _free(lock) -> bool:
    """Whether another thread could take ``lock`` now."""
    free = []

    def attempt() -> None:
        taken = lock.acquire(blocking=False)
        if taken:
            lock.release()
        free.append(taken)

    thread = threading.Thread(target=attempt)
    thread.start()
    thread.join()
    return free[0]


def test_the_world_columns_are_computed_outside_the_engines_lock(preset, monkeypatch):
    """Every call of the contact kernel a download makes finds the engine's lock free: physics never
    waits for the world's columns."""
    e = eng.SimEngine(preset, recorder_capacity=20_000)
    e._apply(eng.UpdateParams({"obstacles": (DISC,)}))
    for _ in range(20):
        e._apply(eng.Step(1.0))
    free = []
    kernel = trajectory_csv.world_outputs  # what the download's `world_values` calls

    def probed(*args) -> None:
        free.append(_free(e._lock))
        kernel(*args)

    monkeypatch.setattr(trajectory_csv, "world_outputs", probed)
    export, chunks = e.export()
    assert sum(chunk.shape[0] for chunk in chunks) == export.rows > eng.EXPORT_CHUNK_ROWS
    assert len(free) >= export.rows // eng.EXPORT_CHUNK_ROWS and all(free)
