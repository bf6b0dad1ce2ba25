"""The Numba options of every kernel, declared once: ``@kernel``, ``@fastmath_kernel``, ``@parallel_kernel``.

``nogil=True`` is required: the browser app integrates in a thread beside
viser's web server, and a kernel that held the GIL would starve the server
(no page loads, no slider events) for as long as it runs.
``cache=True`` keeps the compiled machine code on disk beside the sources, so
only the first start of a new version compiles.

fastmath
--------
Off (strict IEEE 754 arithmetic) for every kernel but `arm.arm_terms`. The
kernels rely on IEEE behaviour that LLVM's ``nnan`` / ``ninf`` ("no NaN / no
inf may occur") would let the compiler fold away: `integrators.state_status`
stops a run at the first non-finite state, `dp54_advance` rejects a step whose
error norm fails ``math.isfinite``, `cholesky_solve` detects a mass matrix that
is not positive definite with ``not s > 0.0`` (false for NaN); ``arcp`` and
``afn`` (approximate reciprocals and cos/sin) would cost accuracy for nothing.

`arm.arm_terms` uses `FASTMATH` = {"contract", "reassoc"} and nothing more:
fused multiply-adds and reordered sums, which let LLVM vectorise the
accumulation of M, h and G (1.96 instead of 2.24 us per call on x86-64). Both
flags change a result only by rounding (at most 7.5e-15 relative, measured
against the same function compiled without fastmath; with ``contract`` the last
bits depend on whether the CPU has FMA). Neither lets the compiler assume
finite values, so a NaN or inf still reaches `state_status`, and the
complex-step dM/dq (`arm.mass_matrix_derivatives`) stays exact to rounding:
its imaginary parts are only rounded differently, like the real ones.

The tests that show it compare the kernels with independent references:
tests/test_model_invariants.py (``test_mass_matrix_matches_independent_reference``
to 1e-9, measured ~1e-15; ``test_straight_arm_hand_values`` to 1e-13;
``test_energy_matches_reference`` to 1e-10; ``test_coriolis_matrix_is_christoffel_form``
and ``test_bias_forces_are_euler_lagrange``: complex-step dM/dq against finite
differences to 1e-8, and against the kinematic route to 1e-10, measured ~1e-15;
``test_kernels_ignore_old_contents_of_scratch_arrays``: NaN or inf left in a
scratch array never reaches a result) and tests/test_simulate.py
(``test_integrators_match_scipy_reference``, the energy-conservation and
energy-balance tests). Changing a flag here changes results in their last
bits: compare a run's arrays byte for byte before and after.
"""

from numba import njit

FASTMATH = frozenset({"contract", "reassoc"})

# The options are spelled out in both calls: numba's type annotations of njit match keywords only.
kernel = njit(cache=True, nogil=True)
fastmath_kernel = njit(cache=True, nogil=True, fastmath=set(FASTMATH))
# A kernel whose ``prange`` loops run on Numba's thread pool (`kernels.batch`, the sweeps).
parallel_kernel = njit(cache=True, nogil=True, parallel=True)
