"""The Numba options of every kernel, declared once: ``@kernel`` and ``@parallel_kernel``.

``nogil=True`` is required: the browser app integrates in a thread beside
viser's web server, and a kernel that held the GIL would starve the server
(no page loads, no slider events) for as long as it runs.
``cache=True`` keeps the compiled machine code on disk beside the sources, so
only the first start of a new version compiles.

fastmath
--------
Off (strict IEEE 754 arithmetic) for every kernel, `arm.arm_terms` included.
The kernels rely on IEEE behaviour that LLVM's ``nnan`` / ``ninf`` ("no NaN /
no inf may occur") would let the compiler fold away: `integrators.state_status`
stops a run at the first non-finite state, `integrators.dp54_attempt` rejects
a step whose error norm fails ``math.isfinite``, `cholesky_solve` detects a
mass matrix that is not positive definite with ``not s > 0.0`` (false for
NaN); ``arcp`` and ``afn`` (approximate reciprocals and cos/sin) would cost
accuracy for nothing.

The flags that only round differently (``contract``: fused multiply-adds,
``reassoc``: reordered sums, which let LLVM vectorise the accumulation of M,
h and G in `arm_terms`) are off too, because their rounding is not one
function's but one build's. Numba compiles a kernel once on its own and once
more into every kernel that calls it, links each call to the first build the
process loaded, and LLVM contracts and reorders each build differently; so with
those flags a run's last bits would depend on what the process had run before
(the model functions, `simulate` or a sweep's batch kernel first), and on
whether the CPU has FMA. Strict IEEE arithmetic gives every build the same
bits: a run done alone, in a sweep, in another process or after a benchmark
agrees to the bit (tests/test_build_independence.py). It costs about 0.15 us
per forward-dynamics evaluation, 5 to 9 % of it (x86-64, the two builds timed
interleaved in one process on `benchmarks/bench_dynamics.py`'s 1000 states).

The tests that pin the arithmetic compare the kernels with independent
references: tests/test_model_invariants.py
(``test_mass_matrix_matches_independent_reference`` to 1e-9, measured ~1e-15;
``test_straight_arm_hand_values`` to 1e-13; ``test_energy_matches_reference``
to 1e-10; ``test_coriolis_matrix_is_christoffel_form`` and
``test_bias_forces_are_euler_lagrange``: complex-step dM/dq against finite
differences to 1e-8, and against the kinematic route to 1e-10, measured
~1e-15; ``test_kernels_ignore_old_contents_of_scratch_arrays``: NaN or inf
left in a scratch array never reaches a result) and tests/test_simulate.py
(``test_integrators_match_scipy_reference``, the energy-conservation and
energy-balance tests). Changing an option here changes results in their last
bits: compare a run's arrays byte for byte before and after.
"""

import types
from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit
from numba.core.dispatcher import Dispatcher

_F = TypeVar("_F", bound=Callable[..., Any])


def _jit(**options: Any) -> Callable[[_F], _F]:
    # Through Any: numba's type annotations of njit do not name ``no_cfunc_wrapper``.
    jit: Any = njit
    return jit(cache=True, nogil=True, no_cfunc_wrapper=True, **options)


# ``no_cfunc_wrapper``: no C-callable wrapper (a first-class function's entry point), which no kernel is
# used as; each wrapper would be compiled, and again in every kernel that calls it (a first start's time).
kernel = _jit()
# A kernel whose body Numba copies into each kernel that calls it, instead of compiling it as a function
# of its own that LLVM then inlines and optimises again in every caller (a first start's compile time).
inlined_kernel = _jit(inline="always")
# A kernel whose ``prange`` loops run on Numba's thread pool (`kernels.batch`, the sweeps).
parallel_kernel = njit(cache=True, nogil=True, parallel=True)


def callees(kernel: Any) -> dict[str, Dispatcher]:  # a Dispatcher; type checkers see the function
    """The kernels ``kernel`` calls, by the global names its code uses for them."""
    func = kernel.py_func
    found = {name: func.__globals__.get(name) for name in func.__code__.co_names}
    return {name: value for name, value in found.items() if isinstance(value, Dispatcher)}


def as_python(kernel: Any) -> types.FunctionType:  # a Dispatcher; type checkers see the function
    """``kernel`` as plain Python, calling its callees as plain Python too: it runs at once, with
    nothing compiled or loaded, but slower (milliseconds for a drawing of the arm: the page's first,
    before a first start has compiled anything)."""
    done = _AS_PYTHON.get(kernel)
    if done is not None:
        return done
    func = kernel.py_func
    namespace = dict(func.__globals__)
    done = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__)
    _AS_PYTHON[kernel] = done  # before the callees: a kernel that (indirectly) calls itself
    for name, callee in callees(kernel).items():
        namespace[name] = as_python(callee)
    return done


_AS_PYTHON: dict[Any, types.FunctionType] = {}
