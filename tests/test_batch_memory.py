"""The batch kernels keep only what a summary needs, not a run's whole trajectory.

A sweep runs `kernels.batch.run_summary` on each of Numba's threads; a grid of
`MAX_SAMPLES` samples would take 720 MB per thread if a run's samples were
all kept. The check runs in a fresh process whose address space is capped a
little above what it uses once the kernels are loaded: a kernel that
allocated the whole trajectory fails with MemoryError there, even for a run
that stops after a few steps.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs /proc and RLIMIT_AS")

HEADROOM_MB = 200  # far below the 720 MB of a whole trajectory, far above the kernels' scratch

SCRIPT = textwrap.dedent(
    """
    import resource

    import numpy as np

    from octarm_app import ArmParams
    from octarm_app.core.schedule import Schedule
    from octarm_app.kernels import batch as kb
    from octarm_app.kernels import layout
    from octarm_app.sim.simulate import MAX_SAMPLES

    params = ArmParams()
    pvec = params.to_vector()
    table = Schedule().table
    # d1 0.01 m above its minimum, shortening at 0.1 m/s: the run stops after about 100 steps.
    y0 = np.array([params.min_length + 0.01, 0.3, 0.3, 0.0, 0.0, 0.0, -0.1, 0, 0, 0, 0, 0], dtype=float)
    no_traj = np.empty((0, 12)), np.empty((0, 6))


    def summary(n):
        row = np.zeros(kb.N_ROW)
        grid = np.arange(n) * 1e-3
        args = (y0, grid, np.empty(0), pvec, table, 1e-8, 1e-10, 10**7, 0, *no_traj, row)
        kb.run_summary(kb.METHOD_RK4, *args)
        return row


    small = summary(1000)  # loads (or compiles) the kernels before the cap
    with open("/proc/self/status") as f:
        vm = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (vm + HEADROOM_MB * 2**20, resource.RLIM_INFINITY))
    big = summary(MAX_SAMPLES)
    assert big[kb.ROW_STATUS] == layout.STATUS_MIN_LENGTH, big[kb.ROW_STATUS]
    assert np.array_equal(big, small), (big, small)  # the same run, stopped at the same sample
    print("ok")
    """
).replace("HEADROOM_MB", str(HEADROOM_MB))


def test_rk4_summary_of_a_max_samples_grid_fits_in_a_small_address_space():
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]
