"""The reference path, method="scipy": the solver's own counts, and trial steps outside the domain.

``steps`` are DOP853's accepted steps, not output samples. A trial stage
where the mass matrix is not positive definite makes the solver reject the
step and retry a shorter one (as the adaptive kernel does), instead of
ending the run there with none of its samples.
"""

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


def test_a_trial_stage_outside_the_domain_is_rejected_not_fatal(monkeypatch):
    """straight_start at rest on its rest pose: the error estimate is zero, so DOP853 grows its steps
    until a trial stage lands where M is not positive definite; the run goes on past it."""
    preset = oa.load_preset("straight_start")
    real = ki.state_rate
    refused = [0]

    def counting_rate(*args):
        ok = real(*args)
        refused[0] += not ok
        return ok

    monkeypatch.setattr(ki, "state_rate", counting_rate)
    run = oa.simulate_preset(preset, t_end=T_END, method="scipy", rtol=RTOL, atol=ATOL)
    assert refused[0] >= 1  # the case arose
    assert run.info["status"] == "ok" and len(run.t) == round(T_END / preset.dt) + 1
    monkeypatch.undo()
    reference = oa.simulate_preset(preset, t_end=T_END, method="adaptive", rtol=1e-10, atol=1e-12)
    scale = max(1.0, float(np.abs(reference.qd).max()))
    assert np.abs(run.q - reference.q).max() <= 1e-6 * scale
    assert np.abs(run.qd - reference.qd).max() <= 1e-6 * scale
