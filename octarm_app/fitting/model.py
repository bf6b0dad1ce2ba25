"""The simulator sampled at a record's times, many parameter sets per call: `RecordModel`.

Every evaluation runs its parameter sets through the sweeps' batch kernel
(`kernels.batch.run_batch_parallel`: one ``prange`` call over Numba's threads,
so a Jacobian's columns use every core) with the record's own times as the
output grid, the adaptive Dormand-Prince 5(4) at a tolerance tighter than
`simulate`'s default (`FIT_RTOL`, `FIT_ATOL`), so that the finite differences
of the Jacobian see the model and not the step-size controller.

Residuals are output errors scaled by the noise level of each coordinate:
r = (q_model(t_i) - q_measured(t_i)) / sigma_c, over every sample i and
coordinate c (docs/fit.md, "Residual").
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..core.params import ArmParams
from ..core.trajectory import describe_status
from ..kernels import batch as kb
from ..kernels import layout
from ..sim.simulate import DEFAULT_MAX_STEPS
from .unknowns import Unknown, fill_vectors

FIT_RTOL = 1e-10  # relative tolerance of every fit simulation
FIT_ATOL = 1e-12  # absolute tolerance [m, 1/m and their rates]
FD_STEP = 1e-5  # forward-difference step, relative to each value (its scale when it is 0)


@dataclass
class RecordModel:
    """The model of one record: base arrays, unknowns, output times, weights; counts what it runs."""

    unknowns: tuple[Unknown, ...]
    t: np.ndarray  # (m,) output times from 0 [s]
    measured: np.ndarray  # (m, 6)
    sigma: np.ndarray  # (6,) noise level per coordinate [m x3, 1/m x3]
    y0: np.ndarray
    pvec: np.ndarray
    table: np.ndarray
    breaks: np.ndarray
    derived_section_masses: bool
    params: ArmParams  # the base's (a stop at min_length names its value)
    simulations: int = 0
    kernel_seconds: float = 0.0
    last_failure: str = field(default="", repr=False)
    _last: tuple | None = field(default=None, repr=False)  # (values, q, ok) of the last `run_one`

    def simulate(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q at the record's times for each row of values (n, n_unknowns): (n, m, 6), and ok (n,) bool.

        A run that stops early (it left the model's domain) keeps its last
        valid state for the rest of the record, so that its residual is large
        but finite, and `last_failure` says why.
        """
        values = np.atleast_2d(np.asarray(values, dtype=float))
        n, m = values.shape[0], self.t.shape[0]
        y0s, pvecs, tables = fill_vectors(
            self.unknowns, values, self.y0, self.pvec, self.table, self.derived_section_masses
        )
        traj_y = np.zeros((n, m, layout.N_STATE))
        traj_tau = np.zeros((n, m, layout.N_DOF))
        rows = np.zeros((n, kb.N_ROW))
        t0 = time.perf_counter()
        kb.run_batch_parallel(
            kb.METHOD_ADAPTIVE, y0s, self.t, self.breaks, pvecs, tables, FIT_RTOL, FIT_ATOL,
            DEFAULT_MAX_STEPS, 1, traj_y, traj_tau, rows,
        )  # fmt: skip
        self.kernel_seconds += time.perf_counter() - t0
        self.simulations += n
        ok = rows[:, kb.ROW_STATUS] == layout.STATUS_OK
        q = traj_y[:, :, : layout.N_DOF]
        for r in np.flatnonzero(~ok):
            written = max(int(rows[r, kb.ROW_WRITTEN]), 1)
            q[r, written:] = q[r, written - 1]
            if not np.isfinite(q[r]).all():
                q[r] = np.where(np.isfinite(q[r]), q[r], 1e6)
            code = int(rows[r, kb.ROW_STATUS])
            t_stop = float(self.t[min(written, m - 1)])
            self.last_failure = describe_status(code, t_stop, traj_y[r, written - 1], self.params)
        return q, ok

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """The scaled output errors of one run's q (m, 6), flattened (m * 6,)."""
        return ((q - self.measured) / self.sigma).ravel()

    def run_one(self, values: np.ndarray) -> tuple[np.ndarray, bool]:
        """q (m, 6) of one run and whether it completed; the last one is kept for `jacobian`."""
        q, ok = self.simulate(values[None, :])
        self._last = (np.array(values, dtype=float), q[0], bool(ok[0]))
        return q[0], bool(ok[0])

    def jacobian(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, r): the residuals' Jacobian (m * 6, n_unknowns) in the unknowns' own units, and r at values.

        Forward differences with the step `FD_STEP` relative to each value
        (its scale when it is 0), taken backward where the forward point would
        leave the bounds or the model's domain. The p perturbed runs go to the
        batch kernel in one call; the run at ``values`` is the last `run_one`'s
        when it was made there (as `least_squares` asks: the Jacobian where it
        just evaluated the residuals), else it joins the batch.
        """
        values = np.asarray(values, dtype=float)
        p = values.shape[0]
        steps = np.array([FD_STEP * (abs(v) if v != 0.0 else u.scale) for v, u in zip(values, self.unknowns)])
        upper = np.array([u.upper for u in self.unknowns])
        lower = np.array([u.lower for u in self.unknowns])
        steps = np.where(values + steps > upper, -steps, steps)
        last = self._last
        cached = last is not None and np.array_equal(last[0], values)
        stencil = np.tile(values, (p + (0 if cached else 1), 1))
        first = 0 if cached else 1
        stencil[first:][np.arange(p), np.arange(p)] += steps
        q, ok = self.simulate(stencil)
        q0, ok0 = (last[1], last[2]) if cached and last is not None else (q[0], bool(ok[0]))
        if not ok0:
            raise RuntimeError(f"the model cannot run at these values: {self.last_failure}")
        r0 = self.residuals(q0)
        q, ok = q[first:], ok[first:]
        retry = np.flatnonzero(~ok & (values - steps >= lower) & (values - steps <= upper))
        if retry.size:  # the other side, for the columns whose point left the domain
            steps[retry] = -steps[retry]
            back = np.tile(values, (retry.size, 1))
            back[np.arange(retry.size), retry] += steps[retry]
            q_back, ok_back = self.simulate(back)
            q[retry], ok[retry] = q_back, ok_back
        if not ok.all():
            names = [self.unknowns[j].name for j in np.flatnonzero(~ok)]
            raise RuntimeError(
                f"{', '.join(names)}: the model cannot run on either side: {self.last_failure}"
            )
        jac = np.empty((r0.shape[0], p))
        for j in range(p):
            jac[:, j] = (self.residuals(q[j]) - r0) / steps[j]
        return jac, r0
