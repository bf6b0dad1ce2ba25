"""What a live export states: the parameters in force at its first row, however many changes came before."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from octarm_app.io.downloads import run_zip_bytes
from octarm_app.io.presets import load_preset
from octarm_app.kernels.layout import SAMPLE_T
from octarm_app.live import engine as eng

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
