"""A first start compiles only what the live arm needs, and its progress bar counts that work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

import pytest

from octarm_app.live import warmup

CHILD = """
import json
from octarm_app.live import warmup
seen = []
warmup.warm_up(
    progress=lambda f, w: seen.append((f, w)), controllers=False, diagnostics=False, implicit=False
)
print(json.dumps(seen))
"""


@pytest.mark.slow
def test_a_cold_warm_up_compiles_the_counted_kernels_and_its_bar_only_moves_forward():
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        done = subprocess.run(
            [sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=600
        )
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    fractions = [f for f, _ in seen]
    compiled = [w for _, w in seen if ": " in w]
    assert fractions == sorted(fractions), "the bar went back"
    assert fractions[-1] == 1.0 and max(fractions[:-1]) <= 0.99
    # EXPECTED_COMPILES is what a cold warm-up compiles: a kernel added to the live arm's path (or
    # moved off it) shows here, and the constant is updated with it.
    assert len(compiled) == warmup.EXPECTED_COMPILES, compiled
    stages = [w.split(":")[0] for w in compiled]
    assert {"drawing", "engine", "integrator"} <= set(stages)
    assert not any(w.startswith(("controllers", "diagnostics")) for w in compiled)


IMPLICIT_CHILD = """
import json
from octarm_app.io.presets import load_preset
from octarm_app.kernels import implicit as kim
from octarm_app.live import engine as eng
from octarm_app.live import warmup
from octarm_app.live.integrator_choice import IMPLICIT, IMPLICIT_COMPILING
warmup.warm_up(controllers=False, diagnostics=False, implicit=False)
assert IMPLICIT_COMPILING.is_set()
before = len(kim.ros_advance.signatures)
warmup.warm_up_implicit()  # what the app runs after the arm is live
after = len(kim.ros_advance.signatures)
assert not IMPLICIT_COMPILING.is_set()
engine = eng.SimEngine(load_preset("octarm_interactive"))
engine._state.integrator.current = IMPLICIT  # the engine chose Rodas4
engine._apply(eng.Step(0.05))
print(json.dumps([before, after, len(kim.ros_advance.signatures), engine._state.integrator.steps[IMPLICIT]]))
"""


@pytest.mark.slow
def test_the_implicit_warm_up_compiles_rodas4_before_an_engine_needs_it():
    """After the first start's warm-up (DP5(4) only), `warm_up_implicit` compiles Rodas4, so the engine
    thread's first Rodas4 tick compiles nothing (a compile there would stall the arm for seconds)."""
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        done = subprocess.run(
            [sys.executable, "-c", IMPLICIT_CHILD], env=env, capture_output=True, text=True, timeout=600
        )
    assert done.returncode == 0, done.stderr
    before, after, later, implicit_steps = json.loads(done.stdout.strip().splitlines()[-1])
    assert before == 0 and after == 1, (before, after)
    assert later == after and implicit_steps > 0
