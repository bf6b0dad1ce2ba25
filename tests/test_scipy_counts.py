"""method="scipy" reports the solver's work: ``steps`` are DOP853's accepted steps, not output samples."""

from __future__ import annotations

import numpy as np
from scipy.integrate import DOP853

import octarm_app as oa
from octarm_app.kernels import integrators as ki

PRESET = oa.load_preset("vertical_gravity")  # the arm swings under gravity: many steps
T_END = 1.0  # [s]; its inputs have no discontinuity before
RTOL, ATOL = 1e-8, 1e-10


def _accepted_steps_of_dop853() -> tuple[int, int]:
    """(accepted steps, evaluations) of scipy's DOP853 stepped by hand over the same right-hand side."""
    assert len(PRESET.schedule.breakpoints(T_END)) == 0  # one solve_ivp piece, as stepped here
    pvec = PRESET.params.to_vector()
    table = PRESET.schedule.table
    ydot, tau = np.empty(12), np.empty(6)
    scratch = (np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6))

    def fun(t, y):
        assert ki.state_rate(t, np.ascontiguousarray(y), pvec, table, False, tau, ydot, *scratch)
        return ydot.copy()

    y0 = np.concatenate([PRESET.q0, PRESET.qd0])
    solver = DOP853(fun, 0.0, y0, T_END, rtol=RTOL, atol=ATOL)
    steps = 0
    while solver.status == "running":
        solver.step()
        steps += 1
    assert solver.status == "finished"
    return steps, solver.nfev


def _scipy_run(dt: float) -> oa.Trajectory:
    return oa.simulate_preset(PRESET, t_end=T_END, dt=dt, method="scipy", rtol=RTOL, atol=ATOL)


def test_scipy_steps_are_the_solvers_accepted_steps():
    fine, coarse = _scipy_run(1e-3), _scipy_run(1e-2)
    steps, nfev = _accepted_steps_of_dop853()
    assert fine.info["steps"] == steps
    # The output grid only samples the dense output: the solver's work does not depend on it.
    assert coarse.info["steps"] == fine.info["steps"]
    assert coarse.info["rhs_evaluations"] == fine.info["rhs_evaluations"]
    # solve_ivp's count adds the dense output's extra stages to the stepping's own.
    assert fine.info["rhs_evaluations"] >= nfev
    assert fine.info["steps"] < len(fine.t) - 1  # a thousand samples from far fewer steps
