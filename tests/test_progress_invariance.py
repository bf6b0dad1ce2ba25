"""A run gives the same bits whether or not a progress callback is shown.

With a callback `simulate` hands control back to Python every
`PROGRESS_CHUNK` samples (the command line always passes one); the
integrator's steps, step size, step budget and smallest step must carry over
from chunk to chunk, so that the chunks leave no trace in the result: open
loop and closed loop, from the API and from the command line.
"""

from __future__ import annotations

import numpy as np
import pytest

import octarm_app as oa
from octarm_app import cli
from octarm_app.io.trajectory_csv import read_trajectory_csv
from octarm_app.kernels import layout
from octarm_app.sim.simulate import PROGRESS_CHUNK

T_END = 2.0  # [s]: four progress chunks at dt = 1 ms


def _assert_same_run(a, b) -> None:
    for name in ("t", "q", "qd", "tau"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    if a.control is not None or b.control is not None:
        assert np.array_equal(a.control, b.control, equal_nan=True)
    for key in ("steps", "rejected_steps", "rhs_evaluations", "status"):
        assert a.info[key] == b.info[key], key


def _with_and_without_progress(run):
    calls = []
    shown = run(progress=lambda done, total: calls.append(done))
    assert len(calls) >= T_END / 1e-3 / PROGRESS_CHUNK  # the callback did split the run
    return shown, run()


@pytest.mark.parametrize("method", ["adaptive", "rk4"])
@pytest.mark.parametrize("name", ["paper_bend_extend", "paper_step_extension", "vertical_gravity"])
def test_open_loop_runs_do_not_depend_on_progress(name, method):
    preset = oa.load_preset(name)
    shown, plain = _with_and_without_progress(
        lambda **kw: oa.simulate_preset(preset, t_end=T_END, method=method, **kw)
    )
    _assert_same_run(shown, plain)


@pytest.mark.parametrize("method", ["adaptive", "rk4"])
@pytest.mark.parametrize("name", ["control_tip_setpoint", "control_tip_circle"])
def test_closed_loop_runs_do_not_depend_on_progress(name, method):
    preset = oa.load_preset(name)
    shown, plain = _with_and_without_progress(
        lambda **kw: oa.simulate_preset(preset, t_end=T_END, method=method, **kw)
    )
    assert shown.control is not None
    _assert_same_run(shown, plain)


def _stopped(run):
    with pytest.raises(oa.SimulationError) as info:
        run()
    return info.value


@pytest.mark.parametrize("name", ["paper_bend_extend", "control_tip_setpoint"])
def test_the_step_budget_covers_the_whole_run_with_progress(name):
    """A budget of half the run's steps (a chunk's steps fit in it) stops the run at the same
    sample with or without a callback."""
    preset = oa.load_preset(name)
    whole = oa.simulate_preset(preset, t_end=T_END, method="adaptive")
    budget = (whole.info["steps"] + whole.info["rejected_steps"]) // 2

    def run(**kw):
        return oa.simulate_preset(preset, t_end=T_END, method="adaptive", max_steps=budget, **kw)

    plain = _stopped(run)
    shown = _stopped(lambda: run(progress=lambda done, total: None))
    assert plain.status == shown.status == layout.STATUS_STEP_BUDGET
    _assert_same_run(shown.trajectory, plain.trajectory)


def test_the_command_line_run_equals_the_api_run(tmp_path):
    """`octarm-app simulate` always shows progress (chunks); its CSV holds the API's run, to the bit."""
    out = tmp_path / "run.csv"
    argv = ["simulate", "paper_bend_extend", "--method", "adaptive", "--t-end", str(T_END), "-o", str(out)]
    assert cli.main([*argv, "--no-progress"]) == 0
    columns = read_trajectory_csv(out)
    api = oa.simulate_preset(oa.load_preset("paper_bend_extend"), t_end=T_END, method="adaptive")
    assert np.array_equal(columns["t"], api.t)
    for j, name in enumerate(layout.STATE_NAMES):
        assert np.array_equal(columns[name], api.q[:, j]), name
        assert np.array_equal(columns[f"{name}_dot"], api.qd[:, j]), name
