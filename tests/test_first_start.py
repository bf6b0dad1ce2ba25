"""A first start compiles only what the live arm needs, and its progress bar counts that work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

import pytest

from octarm_app.live import warmup


def _run_cold(child: str):
    """Run ``child`` in a fresh interpreter with an empty Numba cache; the JSON of its last line."""
    with tempfile.TemporaryDirectory(prefix="octarm-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        argv = [sys.executable, "-c", child]
        done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


CHILD = """
import json
from numba.core import event
from octarm_app.live import warmup
from octarm_app.live.compile_progress import compiled_with
package = []
class Seen(event.Listener):
    def on_start(self, ev):
        pass
    def on_end(self, ev):
        func = ev.data["dispatcher"].py_func
        if func.__module__.startswith("octarm_app"):
            package.append(f"{func.__module__}.{func.__qualname__}")
event.register("numba:compile", Seen())
seen = []
warmup.warm_up(
    progress=lambda f, w: seen.append((f, w)), controllers=False, diagnostics=False, implicit=False
)
roots = compiled_with(warmup.LIVE_ARM_ROOTS)
expected = sorted(f"{k.py_func.__module__}.{k.py_func.__qualname__}" for k in roots)
print(json.dumps([seen, sorted(package), expected]))
"""


@pytest.mark.slow
def test_a_cold_warm_up_compiles_the_counted_kernels_and_its_bar_only_moves_forward():
    seen, package, expected = _run_cold(CHILD)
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
    # The bar's total is the weight of what compiling the live arm's roots compiles: exactly the
    # package's kernels compiled here, each once, so the bar neither stalls short of its total nor
    # passes it (a root missing from LIVE_ARM_ROOTS, or one too many, shows here).
    assert package == expected
    assert fractions[-2] == 0.99, "the bar's total was more than what compiled"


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
    before, after, later, implicit_steps = _run_cold(IMPLICIT_CHILD)
    assert before == 0 and after == 1, (before, after)
    assert later == after and implicit_steps > 0


DRAW_CHILD = """
import json
import numpy as np
from numba.core import event
from octarm_app.core.model import backbone, section_samples
compiled = []
class Seen(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Seen())
q = np.array([0.3, 0.25, 0.2, 0.0, -1.5, 0.4])
points = backbone(q, 96, interpreted=True)
xyz, heading = section_samples(q, 9, interpreted=True)
before = list(compiled)
same = bool(
    np.array_equal(points, backbone(q, 96))
    and all(np.array_equal(a, b) for a, b in zip((xyz, heading), section_samples(q, 9)))
)
print(json.dumps([before, same, len(compiled)]))
"""


def test_the_first_drawing_of_the_arm_compiles_nothing_and_draws_what_the_kernels_draw():
    """The page draws the initial pose with the drawing kernels run as plain Python: in a process with
    an empty Numba cache it compiles (or loads) nothing, and gives the compiled kernels' points to the
    bit, a straight section (the series branch) and bent ones (the closed forms) included."""
    before, same, after = _run_cold(DRAW_CHILD)
    assert before == [], before
    assert after > 0  # the compiled path did compile: the listener sees compiles
    assert same


def test_the_bar_weighs_the_kernels_a_compile_builds_and_not_the_inlined_ones():
    from octarm_app.kernels import arm, integrators
    from octarm_app.live.compile_progress import _own_bytes, compile_weight, compiled_with

    built = compiled_with([integrators.dp54_advance])
    assert {integrators.dp54_step, integrators.state_rate, arm.arm_terms} <= built
    # dp54_begin is copied into its callers (inline="always"): no compile of its own, its bytes in theirs
    assert integrators.dp54_begin not in built
    own = len(integrators.dp54_advance.py_func.__code__.co_code)
    assert _own_bytes(integrators.dp54_advance) > own
    # a kernel that links the dynamics weighs more than its own code; a leaf weighs its own code
    assert compile_weight(integrators.dp54_advance) > _own_bytes(integrators.dp54_advance)
    assert compile_weight(integrators.min_step) == _own_bytes(integrators.min_step)
