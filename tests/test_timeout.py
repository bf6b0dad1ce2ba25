"""A hanging test fails, named by its stack, instead of running until CI's limit (pytest-timeout)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"

# The hardest hang this project can have: a kernel that never returns. It runs without the GIL in
# native code, where no signal handler runs, so only a timer thread can end it.
HANGING_TEST = """
import numpy as np
from numba import njit


@njit(nogil=True, cache=False)
def _spin(flag):
    n = 0
    while flag[0] == 0:
        n += 1
    return n


def test_spins_in_a_kernel_forever():
    _spin(np.zeros(1))
"""


def test_a_test_hanging_in_a_kernel_fails_with_its_name(tmp_path):
    path = tmp_path / "test_hangs.py"
    path.write_text(HANGING_TEST)
    result = subprocess.run(
        # The project's configuration (its timeout method), with a short timeout instead of its default.
        [sys.executable, "-m", "pytest", "-c", str(PYPROJECT), "--rootdir", str(tmp_path)]
        + ["-p", "no:cacheprovider", "-q", "--timeout", "3", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    output = result.stdout + result.stderr
    assert result.returncode != 0, output
    assert "Timeout" in output and "in test_spins_in_a_kernel_forever" in output, output
