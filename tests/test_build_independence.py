"""A run's bits do not depend on what its process ran before.

Numba links every call to a kernel to the first build of it the process
loaded: the stand-alone one or a copy compiled into another kernel. Each
build must round the same way (strict IEEE arithmetic, `kernels._jit`), so
that a run done alone, in a sweep, in another process or after the model
functions gives the same bits. Two fresh processes run the same work in
opposite orders (model functions and `simulate` first, or the batch kernel
of the sweeps first) and must print the same bytes.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

SETUP = textwrap.dedent(
    """
    import hashlib

    import numpy as np

    import octarm_app as oa
    from octarm_app.kernels import batch as kb

    preset = oa.load_preset("paper_bend_extend")
    params, q0, qd0 = preset.params, preset.q0, preset.qd0
    T_END, DT = 1.0, 1e-3


    def digest(*arrays):
        h = hashlib.sha256()
        for a in arrays:
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return h.hexdigest()


    def model():
        qd = np.linspace(-0.2, 0.2, 6)
        tau = np.linspace(-1e-3, 1e-3, 6)
        return "model " + digest(
            oa.mass_matrix(q0, params), oa.forward_dynamics(q0, qd, tau, params), oa.energy(q0, qd, params)
        )


    def run(method):
        traj = oa.simulate_preset(preset, t_end=T_END, dt=DT, method=method)
        return f"simulate {method} " + digest(traj.q, traj.qd)


    def batch(method):
        grid = np.arange(round(T_END / DT) + 1) * DT
        code = kb.METHOD_RK4 if method == "rk4" else kb.METHOD_ADAPTIVE
        row = np.zeros(kb.N_ROW)
        kb.run_summary(
            code, np.concatenate([q0, qd0]), grid, preset.schedule.breakpoints(T_END), params.to_vector(),
            preset.schedule.table, 1e-8, 1e-10, 10_000_000, 0, np.empty((0, 12)), np.empty((0, 6)), row,
        )  # fmt: skip
        return f"batch {method} " + digest(row)
    """
)

MODEL_FIRST = (
    "print(model()); print(run('adaptive')); print(run('rk4')); print(batch('adaptive')); print(batch('rk4'))"
)
BATCH_FIRST = (
    "print(batch('rk4')); print(batch('adaptive')); print(run('rk4')); print(run('adaptive')); print(model())"
)


def _lines(order: str) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", SETUP + "\n" + order], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return sorted(done.stdout.split("\n")[:-1])


def test_runs_give_the_same_bits_whatever_the_process_ran_first():
    model_first, batch_first = _lines(MODEL_FIRST), _lines(BATCH_FIRST)
    assert len(model_first) == 5
    assert model_first == batch_first
