"""The reference path of `simulate` (method "scipy"): scipy's DOP853 over the kernels' right-hand side."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from ..kernels import integrators as ki
from ..kernels import layout


class _LengthEvent:
    """solve_ivp's terminal event of section i reaching min_length while it shortens."""

    terminal = True
    direction = -1

    def __init__(self, i: int, min_length: float):
        self.i, self.min_length = i, min_length

    def __call__(self, t: float, y: np.ndarray) -> float:
        return y[self.i] - self.min_length


def run_scipy(
    y0, t_grid, schedule_table, breaks, pvec, rtol, atol, out_y, out_tau, stats,
    progress: Callable[[float, float], None] | None = None,
    report_times: np.ndarray | None = None,
):  # fmt: skip
    """scipy's DOP853 over the same right-hand side, restarted at breaks; returns (samples, status).

    Within a piece (a, b) between input discontinuities the input is smooth;
    at t = b the right-hand side takes the input's limit from the left. A
    terminal event stops the run where a section reaches the minimum length.
    stats receives [accepted steps, 0, right-hand-side calls] of the solver.
    ``progress(t_done, t_end)`` is called each time the solver's evaluations
    pass one of ``report_times`` [s] (and at the end): the pieces, and so the
    result, are the same with or without it.
    """
    from scipy.integrate import solve_ivp  # deferred: only this path needs scipy.integrate

    ydot = np.empty(layout.N_STATE)
    tau = np.empty(6)
    scratch = (np.empty((6, 6)), np.empty(6), np.empty(6), np.empty(6))
    min_length = pvec[layout.P_MIN_LENGTH]

    events = [_LengthEvent(i, min_length) for i in range(3)]
    inner = breaks[(breaks > t_grid[0]) & (breaks < t_grid[-1])]
    edges = np.unique(np.concatenate([t_grid[:1], inner, t_grid[-1:]]))
    y = y0.copy()
    written = 0
    t_end = float(t_grid[-1])
    marks = [] if progress is None or report_times is None else [float(x) for x in report_times[::-1]]

    def report(t: float) -> None:
        if progress is None or not marks or t < marks[-1]:
            return
        done = marks.pop()
        while marks and t >= marks[-1]:
            done = marks.pop()
        progress(done, t_end)

    last_not_spd = [False]  # whether the latest evaluation met a mass matrix not positive definite
    for a, b in itertools.pairwise(edges):

        def fun(t, y, b=b):
            report(t)
            # ki.state_rate is looked up at each call, so that a test can wrap it.
            spd = ki.state_rate(t, np.ascontiguousarray(y), pvec, schedule_table, t >= b, tau, ydot, *scratch)
            last_not_spd[0] = not spd
            # A trial stage where M is not positive definite: NaN rates make the solver reject the
            # step and shrink it, as the adaptive kernel does; only if it cannot get past does the run stop.
            return ydot.copy() if spd else np.full(layout.N_STATE, np.nan)

        sel = np.nonzero(((t_grid > a) | ((t_grid == a) & (written == 0))) & (t_grid <= b))[0]
        sol = solve_ivp(
            fun,
            (a, b),
            y,
            method="DOP853",
            t_eval=t_grid[sel],
            rtol=rtol,
            atol=atol,
            dense_output=True,
            events=events,
        )
        stats[0] += len(sol.sol.ts) - 1  # the dense output has one segment per accepted step
        stats[2] += sol.nfev
        for j in range(sol.t.shape[0]):
            yj = np.ascontiguousarray(sol.y[:, j])
            status = ki.state_status(yj, pvec)
            if status != layout.STATUS_OK:
                return written, status
            out_y[sel[j]] = yj
            ki.tau_at(t_grid[sel[j]], schedule_table, out_tau[sel[j]], False)
            written = sel[j] + 1
        if sol.status == 1:  # a length event fired
            return written, layout.STATUS_MIN_LENGTH
        if sol.status != 0:  # the step collapsed: at M not positive definite, or at non-finite rates
            return written, layout.STATUS_NOT_SPD if last_not_spd[0] else layout.STATUS_NONFINITE
        y = np.ascontiguousarray(sol.sol(b))  # the last step ends exactly at b
    if progress is not None:
        progress(t_end, t_end)
    return written, layout.STATUS_OK
