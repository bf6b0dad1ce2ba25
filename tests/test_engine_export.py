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


def test_parameters_of_rows_before_any_change_are_the_presets(preset):
    e = eng.SimEngine(preset)
    for _ in range(eng.MAX_EVENTS + 5):
        e._apply(eng.UpdateParams({"radius": 0.02}))  # paused: every change at t = 0
    export, _ = e.export()
    assert export.params == preset.params.replace(radius=0.02)  # a change at a row's time counts for it


def test_param_log_keeps_what_the_kept_rows_need_and_no_more(preset):
    """Trimming to the oldest kept row keeps the entry in force there; changes at one time coalesce."""
    from octarm_app.live.param_log import ParamLog

    base = preset.params
    p1, p2, p3 = (base.replace(mass=m) for m in (1.0, 2.0, 3.0))
    log = ParamLog(base)
    log.change(0.5, p1)
    log.change(1.0, p2)
    log.change(1.0, p3)  # a drag while paused: only the last was ever in force
    assert len(log) == 3
    assert (log.at(0.2), log.at(0.5), log.at(0.9), log.at(1.0)) == (base, p1, p1, p3)
    log.trim(0.7)
    assert len(log) == 2 and log.at(0.7) == p1 and log.at(2.0) == p3
    log.trim(1.0)
    assert len(log) == 1 and log.at(1.0) == p3
    log.clear(p2)
    assert len(log) == 1 and log.at(0.0) == p2
