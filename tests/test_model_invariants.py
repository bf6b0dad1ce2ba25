"""Invariants of the model (MODEL.md, "Invariants every implementation must show").

Everything here is checked against independent computations: finite differences
of `mass_matrix` (never the package's own complex-step derivatives when those
are what is being checked), the plain-NumPy reference of tests/reference.py,
hand-derived closed forms, or exact algebraic identities.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
from conftest import (
    angles,
    arm_params,
    central_diff4,
    configurations,
    lengths,
    natural_scale,
    ref_mass_args,
    rel_max,
    velocities,
)
from hypothesis import example, given, settings
from hypothesis import strategies as st

import octarm_app as oa
from octarm_app.kernels import arm as arm_kernels
from octarm_app.kernels import geometry as geometry_kernels

# Relative step of the 4th-order central differences, in natural units (d_i for a
# length, 1/d_i for a curvature, i.e. bending angles move by FD_STEP rad). Its
# truncation error is ~ C FD_STEP^4 with C ~ 1e2 (measured: the error at 4x this
# step is 2.7e-9), i.e. ~1e-11, and its rounding error ~ 1.5 eps / FD_STEP ~ 1e-12
# relative; so FD_TOL = 1e-8 leaves a margin of ~100-1000 and still exposes any
# real modelling error (those are O(1) relative).
FD_STEP = 5e-4
FD_TOL = 1e-8


def _fd_rate(p, q, qd):
    """M' = dM/dt along q' by a 4th-order central difference of mass_matrix (time step s)."""
    s = FD_STEP / float(np.max(np.abs(qd) / natural_scale(q)))
    return central_diff4(lambda x: oa.mass_matrix(x, p), q, qd, s)


def _fd_partials(p, q):
    """dM/dq_l (6, 6, 6) by 4th-order central differences of mass_matrix."""
    scale = natural_scale(q)
    return np.array(
        [central_diff4(lambda x: oa.mass_matrix(x, p), q, np.eye(6)[l], FD_STEP * scale[l]) for l in range(6)]
    )


def _rate(q, qd):
    """Largest rate of q' in natural units [1/s]."""
    return float(np.max(np.abs(qd) / natural_scale(q)))


def _generic_scale(M, q, qd):
    """The size |M| |q'| rate that velocity-dependent terms (M', V, V q') have at this speed.

    Used as a floor of the normalizations, for states where those terms vanish
    exactly (e.g. a straight arm extending with fixed section masses): there the
    FD's rounding noise (~1.5 eps rate |M| / FD_STEP ~ 7e-13 of this) must not
    be divided by zero.
    """
    return _rate(q, qd) * float(np.max(np.abs(M) @ np.abs(qd)))


# --------------------------------------------------------------------------- 1. M is SPD


# The worst-conditioned corner of the domain found by a grid search over d_i in {0.05, 0.3, 1},
# theta_i in {0, 1e-3, +-pi, +-2 pi}, both distributions, r = 0: a short, light first section
# coiled by a full turn (its end point then does not move when d_1 and k_1 change at fixed
# theta_1, so only its own small mass resists that motion).
COIL_CORNER = dict(
    q=np.array([0.05, 1.0, 1.0, -2 * math.pi / 0.05, 0.001, 0.001]),
    p=oa.ArmParams(
        mass=1.0,
        radius=0.0,
        mass_distribution="per_section",
        section_masses=(0.05 / 2.1, 1 / 2.1, 1.05 / 2.1),
    ),
)


@given(q=configurations(), p=arm_params())
@example(**COIL_CORNER)
@settings(max_examples=150)
def test_mass_matrix_symmetric_positive_definite(q, p, errlog):
    """M(q) is symmetric and positive definite (MODEL.md invariant 1).

    Symmetry to 1e-14 relative (rounding of a 10-node quadrature sum; the kernel
    in fact symmetrizes exactly). Positive definiteness: all eigenvalues of M > 0,
    det M > 0, and Cholesky succeeds. In the mixed units of q, M can be extremely
    ill-conditioned (lambda_min / lambda_max ~ 1e-14 at COIL_CORNER, only ~40x
    above eigvalsh's rounding), so positivity is also checked where it is
    numerically meaningful: for S M S with S = diag(d_i, 1/d_i) (natural units; a
    congruence, so it is positive definite iff M is), whose eigenvalue ratio is
    >= 1.4e-9 over the whole domain (same grid search); asserted > 1e-12, i.e.
    ~4000x above rounding.
    """
    M = oa.mass_matrix(q, p)
    assert np.all(np.isfinite(M))
    errlog.check("M symmetry (rel)", rel_max(M - M.T, M), 1e-14)
    eig = np.linalg.eigvalsh(M)
    assert eig[0] > 0.0, f"eigenvalues {eig}"
    assert np.linalg.det(M) > 0.0
    np.linalg.cholesky(M)  # raises LinAlgError if not positive definite
    sc = natural_scale(q)
    eig_s = np.linalg.eigvalsh(sc[:, None] * M * sc[None, :])
    errlog.note("M condition number, raw units (largest seen)", eig[-1] / eig[0])
    errlog.note("M condition number, natural units (largest seen)", eig_s[-1] / eig_s[0])
    assert eig_s[0] > 1e-12 * eig_s[-1], f"eigenvalues in natural units {eig_s}"


# --------------------------------------------------------------------------- 2. M' - 2V skew


@given(data=st.data(), q=configurations(), p=arm_params())
def test_mdot_minus_2v_is_skew_symmetric(data, q, p, errlog):
    """M' - 2V is skew-symmetric (MODEL.md invariant 2; the paper's Remark 1).

    M' is a 4th-order central difference of `mass_matrix` along q' (independent of
    the complex-step dM/dq from which `coriolis_matrix` builds V); V from
    `coriolis_matrix`. Residual max|S + S^T| / max(|M'|, 2|V|, rate |M|) with
    S = M' - 2V (rate |M|: the generic size of M', a floor for states where M'
    vanishes): exact skew-symmetry leaves only the FD error (~1e-11, see
    FD_TOL), so 1e-8.
    """
    qd = data.draw(velocities(q))
    mdot = _fd_rate(p, q, qd)
    V = oa.coriolis_matrix(q, qd, p)
    S = mdot - 2.0 * V
    M = oa.mass_matrix(q, p)
    scale = max(np.max(np.abs(mdot)), 2.0 * np.max(np.abs(V)), _rate(q, qd) * np.max(np.abs(M)))
    errlog.check("skew(M' - 2V), FD M' (rel)", np.max(np.abs(S + S.T)) / scale, FD_TOL)


@given(data=st.data(), q=configurations(), p=arm_params())
def test_coriolis_matrix_is_christoffel_form(data, q, p, errlog):
    """V equals the Christoffel form of MODEL.md built from FD partials of M, and dM/dq is right.

    V_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) q'_i with every dM/dq_l a
    4th-order central difference of `mass_matrix` (relative error ~1e-11, FD_TOL = 1e-8
    relative to the sum of the absolute terms). The same FD partials check
    `mass_matrix_derivatives` (complex step), each dM/dq_l in natural units.
    """
    qd = data.draw(velocities(q))
    dM = _fd_partials(p, q)
    V_fd = 0.5 * (
        np.einsum("ikj,i->kj", dM, qd)  # dM_kj/dq_i q'_i
        + np.einsum("jki,i->kj", dM, qd)  # dM_ki/dq_j q'_i
        - np.einsum("kij,i->kj", dM, qd)  # dM_ij/dq_k q'_i
    )
    adM, aqd = np.abs(dM), np.abs(qd)
    scale = 0.5 * (
        np.einsum("ikj,i->kj", adM, aqd) + np.einsum("jki,i->kj", adM, aqd) + np.einsum("kij,i->kj", adM, aqd)
    )
    V = oa.coriolis_matrix(q, qd, p)
    floor = _rate(q, qd) * np.max(np.abs(oa.mass_matrix(q, p)))
    errlog.check("V vs FD Christoffel (rel)", np.max(np.abs(V - V_fd)) / max(np.max(scale), floor), FD_TOL)

    sc = natural_scale(q)[:, None, None]
    dM_pkg = oa.mass_matrix_derivatives(q, p)
    errlog.check("dM/dq vs FD (rel)", rel_max((dM_pkg - dM) * sc, dM * sc), FD_TOL)


# --------------------------------------------------------------------------- 3. bias and dynamics


@given(data=st.data(), q=configurations(), p=arm_params())
def test_bias_forces_are_euler_lagrange(data, q, p, errlog):
    """h = V q' is the Euler-Lagrange bias of K = 1/2 q'^T M q' (MODEL.md, Energy).

    Independent reference: bias_k = sum_j (dM_kj/dt) q'_j - 1/2 q'^T (dM/dq_k) q',
    with dM/dt and dM/dq_k by 4th-order central differences of `mass_matrix`
    (relative error ~1e-11; FD_TOL = 1e-8 relative to the largest sum of absolute
    contributions, floored by `_generic_scale`). With "uniform" mass this
    includes the dm_i/dq terms.

    `bias_forces` (kinematic accelerations in the kernel) and
    `coriolis_matrix(q, q') @ q'` (complex-step dM/dq) are computed by different
    routes; they must agree to rounding: 1e-10 relative (measured ~1e-14).
    """
    qd = data.draw(velocities(q))
    mdot = _fd_rate(p, q, qd)
    dM = _fd_partials(p, q)
    bias = mdot @ qd - 0.5 * np.einsum("kab,a,b->k", dM, qd, qd)
    scale = np.abs(mdot) @ np.abs(qd) + 0.5 * np.einsum("kab,a,b->k", np.abs(dM), np.abs(qd), np.abs(qd))
    h = oa.bias_forces(q, qd, p)
    floor = _generic_scale(oa.mass_matrix(q, p), q, qd)
    errlog.check(
        "V q' vs FD Euler-Lagrange (rel)", np.max(np.abs(h - bias)) / max(np.max(scale), floor), FD_TOL
    )
    hv = oa.coriolis_matrix(q, qd, p) @ qd
    errlog.check(
        "bias_forces vs coriolis_matrix @ q' (rel)",
        np.max(np.abs(h - hv)) / max(np.max(np.abs(h)), floor),
        1e-10,
    )


@given(data=st.data(), q=configurations(), p=arm_params(forces=True))
def test_forward_dynamics_solves_equations_of_motion(data, q, p, errlog):
    """forward_dynamics returns q'' with M q'' + V q' + D q' + K (q - q0) + G = tau.

    Springs, damping and gravity all on; random tau. The residual of a Cholesky
    solve is ~ n eps ||M|| ||q''|| (backward stability), so 1e-12 relative to the
    largest term (||M|| ||q''||, ||h||, ||f||, ||tau||; max norms) is ~100x margin.
    """
    qd = data.draw(velocities(q))
    tau = np.array(
        [data.draw(st.floats(-5.0, 5.0)) for _ in range(3)]
        + [data.draw(st.floats(-0.5, 0.5)) for _ in range(3)]
    )
    qdd = oa.forward_dynamics(q, qd, tau, p)
    M = oa.mass_matrix(q, p)
    h = oa.bias_forces(q, qd, p)
    f = oa.generalized_forces(q, qd, p)
    res = M @ qdd + h + f - tau
    scale = max(
        np.max(np.abs(M)) * np.max(np.abs(qdd)), np.max(np.abs(h)), np.max(np.abs(f)), np.max(np.abs(tau))
    )
    errlog.check("M q'' + h + f - tau (rel)", np.max(np.abs(res)) / scale, 1e-12)


@given(data=st.data(), q=configurations(), p=arm_params(forces=True))
def test_generalized_forces_split(data, q, p, errlog):
    """generalized_forces = D q' + K (q - q0) + G, with G the reference gravity gradient.

    G from tests/reference.py (complex-step gradient of an independent potential,
    64-node quadrature): agreement to 1e-12 relative to the largest term.
    """
    qd = data.draw(velocities(q))
    f = oa.generalized_forces(q, qd, p)
    mass, _, dist, masses = ref_mass_args(p)
    G = ref.gravity_force_ref(q, mass, p.gravity, dist, masses)
    expected = np.asarray(p.damping) * qd + np.asarray(p.stiffness) * (q - np.asarray(p.rest_pose)) + G
    springs = np.asarray(p.stiffness) * (q - np.asarray(p.rest_pose))
    scale = np.concatenate([np.abs(expected), np.abs(G), np.abs(np.asarray(p.damping) * qd), np.abs(springs)])
    errlog.check("generalized_forces vs reference (rel)", rel_max(f - expected, scale), 1e-12)


# --------------------------------------------------------------------------- 5. continuity at k = 0

EPS_K = 1e-9
CONT_TOL = 1e-12
CONT_PARAMS = oa.ArmParams(
    mass=1.3,
    radius=0.05,
    stiffness=(3.0, 2.0, 1.0, 0.2, 0.1, 0.05),
    damping=(0.2, 0.2, 0.2, 0.01, 0.01, 0.01),
    rest_pose=(0.3, 0.4, 0.5, 0.5, -0.5, 1.0),
    gravity=(1.5, -9.81),
)
CONT_QD = np.array([0.1, -0.2, 0.3, 1.0, -2.0, 0.5])
CONT_TAU = np.array([0.1, 0.2, -0.1, 0.01, 0.02, 0.03])


def _quantities(q, p):
    return {
        "M": oa.mass_matrix(q, p),
        "V": oa.coriolis_matrix(q, CONT_QD, p),
        "qdd": oa.forward_dynamics(q, CONT_QD, CONT_TAU, p),
    }


@pytest.mark.parametrize("distribution", ["uniform", "per_section"])
@pytest.mark.parametrize("section", [0, 1, 2, "all"])
def test_continuity_at_zero_curvature(section, distribution, errlog):
    """M, V and q'' are continuous (and NaN-free) through k_i = 0 (MODEL.md invariant 4).

    The values at k = +1e-9, -1e-9 and 0 cannot agree to 1e-12 literally: the
    model is smooth, and M changes by 1e-9 * dM/dk ~ 1e-10 relative (V and q'' by
    up to ~3e-9) between them. What "continuous, an ordinary point" means and what
    is checked: f(+-eps) equals its first-order Taylor expansion about k = 0,
    f(0) +- eps f'(0), to 1e-12 relative. f'(0) is a central difference with step
    1e-4 [1/m] (not the package's complex-step derivative); its error (~1e-8
    truncation + 1e-12 rounding, relative) times eps is < 1e-17, and the
    second-order term eps^2 f'' / 2 is ~1e-18, so only a jump, kink or a branch
    with cancellation at k = 0 (the thing being tested) can reach 1e-12.
    The other sections are bent (or all straight for "all").
    """
    p = (
        CONT_PARAMS
        if distribution == "uniform"
        else CONT_PARAMS.replace(mass_distribution="per_section", section_masses=(0.3, 0.6, 0.4))
    )
    q0 = np.array([0.3, 0.5, 0.7, 1.2, -0.7, 2.0])
    direction = np.zeros(6)
    if section == "all":
        q0[3:] = 0.0
        direction[3:] = 1.0
    else:
        q0[3 + section] = 0.0
        direction[3 + section] = 1.0
    f0 = _quantities(q0, p)
    fp = _quantities(q0 + EPS_K * direction, p)
    fm = _quantities(q0 - EPS_K * direction, p)
    h = 1e-4
    fh = _quantities(q0 + h * direction, p)
    fmh = _quantities(q0 - h * direction, p)
    for name in f0:
        for f in (f0, fp, fm):
            assert np.all(np.isfinite(f[name])), name
        slope = (fh[name] - fmh[name]) / (2 * h)
        scale = np.max(np.abs(f0[name]))
        err = max(
            np.max(np.abs(fp[name] - f0[name] - EPS_K * slope)),
            np.max(np.abs(fm[name] - f0[name] + EPS_K * slope)),
        )
        errlog.check(f"continuity at k=0: {name} (rel, Taylor)", err / scale, CONT_TOL, f"section {section}")
        # Informative: the literal difference f(eps) - f(0), which is the smooth change.
        errlog.note(
            f"k=0: |{name}(1e-9) - {name}(0)| (smooth change)", np.max(np.abs(fp[name] - f0[name])) / scale
        )


def _switch_cases():
    """(section, theta*) at which a quadrature node u crosses |u theta| = SERIES_RADIUS, |theta*| <= 2 pi."""
    nodes = list(arm_kernels.GL_U) + [1.0]  # u = 1 is evaluated too (section end point)
    thetas = sorted(
        geometry_kernels.SERIES_RADIUS / u for u in nodes if geometry_kernels.SERIES_RADIUS / u <= 2 * math.pi
    )
    return [(i, sgn * t) for i in range(3) for t in thetas for sgn in (1.0, -1.0)]


@pytest.mark.parametrize("distribution", ["uniform", "per_section"])
def test_mass_matrix_continuous_across_series_switch(distribution, errlog):
    """M is continuous where the kernel switches from Taylor series to closed forms.

    The kernel evaluates the arc functions at a = u k d by a series for
    |a| < SERIES_RADIUS and by closed forms above, at each quadrature node u. For
    every node whose switch lies within |theta| <= 2 pi, and every section and
    sign, M is evaluated at four angles theta*(1 + j delta), j = -3/2, -1/2, 1/2,
    3/2 (delta = 1e-7, two on each side). The jump across the switch is
    J = (3 f2 - f3 - 3 f1 + f0) / 2 (extrapolate each side's pair to theta*): for
    a smooth f it is O(delta^3 theta^3 f''') ~ 1e-21, and rounding adds ~4 eps
    ||M||; the closed forms' own cancellation at |a| = 0.5 is ~1e-15. Tolerance:
    1e-13 relative (max norm).
    """
    p = oa.ArmParams(mass=1.0, radius=0.04)
    if distribution == "per_section":
        p = p.replace(mass_distribution="per_section", section_masses=(0.5, 0.3, 0.2))
    base = np.array([0.35, 0.6, 0.45, 0.8, -1.1, 1.7])
    delta = 1e-7
    worst = 0.0
    for section, theta in _switch_cases():
        Ms = []
        for j in (-1.5, -0.5, 0.5, 1.5):
            q = base.copy()
            q[3 + section] = theta * (1.0 + j * delta) / q[section]
            Ms.append(oa.mass_matrix(q, p))
        jump = 0.5 * (3 * Ms[2] - Ms[3] - 3 * Ms[1] + Ms[0])
        worst = max(worst, np.max(np.abs(jump)) / np.max(np.abs(Ms[1])))
    errlog.check("M jump at series/closed switch (rel)", worst, 1e-13)


# --------------------------------------------------------------------------- 6. continuum limit

CHAIN_CASES = [
    np.array([0.3, 0.5, 0.7, 2.0, -1.5, 3.0]),
    np.array([0.9, 0.1, 0.4, -2 * math.pi / 0.9, 40.0, 0.0]),
    np.array([0.05, 0.8, 0.2, 100.0, 0.0, -2 * math.pi / 0.2]),
]


@pytest.mark.parametrize("distribution", ["uniform", "per_section"])
@pytest.mark.parametrize("case", range(len(CHAIN_CASES)))
def test_continuum_limit_of_rigid_chain(case, distribution, errlog):
    """An N-link rigid chain inscribed in the arcs converges to M(q) like 1/N^2 (MODEL.md invariant 5).

    tests/reference.py:chain_mass_matrix (plain NumPy, complex-step Jacobians of
    its own kinematics; lumped chord-midpoint masses with rigid-cylinder
    rotational inertia, error C/N^2 + O(1/N^4), see its docstring). Checked:
    the log-log slope of the relative error over N = 8, 16, 32, 64 is in
    [-2.3, -1.7]; the N = 64 error is below 1e-3 (C ~ 0.1-1 here, so ~1e-4);
    and Richardson extrapolation (4 M_64 - M_32) / 3, which cancels the 1/N^2
    term, is at least 20x closer to M than M_64 (its remainder is O(1/N^4),
    ~1e-3 of the N = 64 error) -- i.e. the chain's limit is M, not something
    near it.
    """
    q = CHAIN_CASES[case]
    p = oa.ArmParams(mass=1.7, radius=0.06)
    if distribution == "per_section":
        p = p.replace(mass_distribution="per_section", section_masses=(0.2, 1.0, 0.5))
    mass, radius, dist, masses = ref_mass_args(p)
    M = oa.mass_matrix(q, p)
    Ns = [8, 16, 32, 64]
    chains = {N: ref.chain_mass_matrix(q, N, mass, radius, dist, masses) for N in Ns}
    errs = [np.linalg.norm(chains[N] - M) / np.linalg.norm(M) for N in Ns]
    slope = np.polyfit(np.log(Ns), np.log(errs), 1)[0]
    errlog.note("chain: log-log slope (most negative)", -slope)
    assert -2.3 <= slope <= -1.7, f"slope {slope}, errors {errs}"
    errlog.check("chain N=64 error (rel)", errs[-1], 1e-3)
    rich = np.linalg.norm((4 * chains[64] - chains[32]) / 3 - M) / np.linalg.norm(M)
    errlog.check("chain Richardson / N=64 error", rich / errs[-1], 0.05)


# --------------------------------------------------------------------------- 7. hand-checkable


def straight_arm_entries(d, m, r):
    """Entries of M for the straight arm (all k_i = 0), derived by hand (see the test docstring)."""
    _d1, d2, d3 = d
    m1, m2, m3 = m
    r2 = r * r
    return {
        (0, 0): m1 / 3 + m2 + m3,
        (1, 1): m2 / 3 + m3,
        (2, 2): m3 / 3,
        (0, 1): m2 / 2 + m3,
        (0, 2): m3 / 2,
        (1, 2): m3 / 2,
        (5, 5): m3 * (d3**4 / 20 + r2 * d3**2 / 12),
        (4, 5): m3 * (d2**2 * d3**2 / 12 + d2 * d3**3 / 8 + r2 * d2 * d3 / 8),
        (4, 4): m2 * (d2**4 / 20 + r2 * d2**2 / 12)
        + m3 * (d2**4 / 4 + d2**3 * d3 / 2 + d2**2 * d3**2 / 3 + r2 * d2**2 / 4),
    }


@given(
    d=st.tuples(lengths, lengths, lengths),
    r=st.one_of(st.just(0.0), st.floats(0.0, 0.1)),
    mass=st.floats(0.1, 5.0),
    w=st.tuples(*[st.floats(0.05, 1.0)] * 3),
    per_section=st.booleans(),
)
@settings(max_examples=40)
def test_straight_arm_hand_values(d, r, mass, w, per_section, errlog):
    """Straight-arm entries of M against hand derivations (MODEL.md invariant 6 and more).

    Straight arm (all k_i = 0), D_i = d_1 + ... + d_i. A point of section i at u
    sits at x = D_(i-1) + u d_i, z = 0. To first order in k its z-coordinate is
    z = sum_(l<i) [d_l^2 k_l / 2 + k_l d_l (x - D_l)] + (u d_i)^2 k_i / 2
    (section l's own sagitta C(theta) d = theta d / 2, then its bend
    theta_l = k_l d_l turning everything beyond P_(l+1)), and
    phi = sum_(l<i) k_l d_l + u k_i d_i. Hence at k = 0:
      dx/dd_l = 1 (l < i), u (l = i), 0 (l > i);  dx/dk = 0;  dz/dd = 0; dphi/dd = 0;
      dz/dk_i = (u d_i)^2 / 2;  dz/dk_l = d_l^2 / 2 + d_l (D_(i-1) - D_l + u d_i) (l < i);
      dphi/dk_i = u d_i;  dphi/dk_l = d_l (l < i).
    With int u = 1/2, int u^2 = 1/3, int u^3 = 1/4, int u^4 = 1/5:
      M_11 = m1/3 + m2 + m3, M_22 = m2/3 + m3, M_33 = m3/3,
      M_12 = m2/2 + m3 (section 2: u * 1; section 3: 1 * 1), M_13 = M_23 = m3/2;
      M_66 = m3 (d3^4/20 + r^2 d3^2/12);
      M_55 = m2 (d2^4/20 + r^2 d2^2/12)
             + m3 int (d2^2/2 + d2 u d3)^2 + r^2/4 d2^2 du
           = ... + m3 (d2^4/4 + d2^3 d3/2 + d2^2 d3^2/3 + r^2 d2^2/4);
      M_56 = m3 int (d2^2/2 + d2 u d3)(u d3)^2/2 + r^2/4 d2 u d3 du
           = m3 (d2^2 d3^2/12 + d2 d3^3/8 + r^2 d2 d3/8);
      the length/curvature block M_(1..3, 4..6) = 0 (x-motion vs z-motion, dphi/dd = 0).
    m_i = m d_i / d ("uniform") or the fixed section masses ("per_section").
    Tolerance 1e-13 relative to max|M|: only quadrature rounding separates them.
    """
    d = np.array(d)
    q = np.concatenate([d, np.zeros(3)])
    if per_section:
        m = mass * np.array(w) / np.sum(w)
        p = oa.ArmParams(mass=mass, radius=r, mass_distribution="per_section", section_masses=tuple(m))
    else:
        m = mass * d / d.sum()
        p = oa.ArmParams(mass=mass, radius=r)
    M = oa.mass_matrix(q, p)
    scale = np.max(np.abs(M))
    for (a, b), value in straight_arm_entries(d, m, r).items():
        errlog.check(
            "straight arm hand values (rel max|M|)", abs(M[a, b] - value) / scale, 1e-13, f"M[{a},{b}]"
        )
        # The small curvature entries also to 1e-12 of themselves (not drowned by max|M|).
        errlog.check(
            "straight arm hand values (rel entry)", abs(M[a, b] - value) / abs(value), 1e-12, f"M[{a},{b}]"
        )
    errlog.check("straight arm: d/k block zero", np.max(np.abs(M[:3, 3:])) / scale, 1e-15)


# --------------------------------------------------------------------------- 10. against the reference


@given(q=configurations(), p=arm_params())
def test_mass_matrix_matches_independent_reference(q, p, errlog):
    """mass_matrix equals an independent NumPy computation of MODEL.md's M to 1e-9 relative.

    Reference (tests/reference.py): positions from the S, C formulas (guarded
    series below |a| = 1), Jacobians by complex step of that code, 64-node
    Gauss-Legendre over u. Both are exact to ~1e-14 for |theta| <= 2 pi (the
    kernel's 10-node rule is "~1e-15 relative"); 1e-9 (Frobenius, relative) is
    the tolerance.
    """
    M = oa.mass_matrix(q, p)
    Mr = ref.mass_matrix_ref(q, *ref_mass_args(p))
    errlog.check("M vs reference (rel Frobenius)", np.linalg.norm(M - Mr) / np.linalg.norm(Mr), 1e-9)


@given(data=st.data(), q=configurations(), p=arm_params(forces=True))
def test_energy_matches_reference(data, q, p, errlog):
    """energy() = (1/2 q'^T M_ref q', springs + independent gravity potential) to 1e-10 relative.

    M_ref and U_g from tests/reference.py (64-node quadrature, both exact to ~1e-14).
    Kinetic relative to itself; potential relative to the largest of |U|, spring energy,
    |U_g| (U can cancel between springs and gravity).
    """
    qd = data.draw(velocities(q))
    kin, pot = oa.energy(q, qd, p)
    mass, radius, dist, masses = ref_mass_args(p)
    kin_r, pot_r = ref.energy_ref(q, qd, mass, radius, p.gravity, p.stiffness, p.rest_pose, dist, masses)
    errlog.check("kinetic energy vs reference (rel)", abs(kin - kin_r) / kin_r, 1e-10)
    ug = ref.gravity_potential(q, mass, p.gravity, dist, masses)
    scale = max(abs(pot_r), abs(ug), abs(pot_r - ug))
    if scale == 0.0:  # at the rest pose without gravity
        assert pot == 0.0
        return
    errlog.check("potential energy vs reference (rel)", abs(pot - pot_r) / scale, 1e-10)


@given(q=configurations(), p=arm_params(forces=True))
def test_gravity_force_is_gradient_of_potential(q, p, errlog):
    """G(q) is the gradient of the gravity potential (MODEL.md, Energy; dm_i/dq term for uniform).

    G = generalized_forces(q, 0) with the springs and damping switched off (so
    no cancellation against K (q - q0)); reference: complex-step gradient of the
    independent potential -sum_i m_i(q) int g . p du (tests/reference.py).
    1e-11 relative (max norm, in natural units of q so lengths and curvatures
    weigh alike); both sides are exact to ~1e-14.
    """
    G = oa.generalized_forces(q, np.zeros(6), p.replace(stiffness=(0.0,) * 6, damping=(0.0,) * 6))
    mass, _, dist, masses = ref_mass_args(p)
    Gr = ref.gravity_force_ref(q, mass, p.gravity, dist, masses)
    sc = natural_scale(q)
    if np.max(np.abs(Gr * sc)) == 0.0:
        assert np.max(np.abs(G)) == 0.0
        return
    errlog.check("G vs gradient of reference potential (rel)", rel_max((G - Gr) * sc, Gr * sc), 1e-11)


# --------------------------------------------------------------------------- geometry


@given(q=configurations())
@settings(max_examples=40)
def test_reference_geometry_self_consistent(q, errlog):
    """The reference's S/C positions equal a quadrature of the tangent (checks the reference itself).

    p(i, u) = P_i + d_i u int_0^1 e(phi_i + t u theta_i) dt by 40-node Gauss-Legendre
    (exact to rounding for |u theta| <= 2 pi) vs the S, C formula: 1e-13 m-relative.
    """
    u = np.linspace(0.0, 1.0, 9)
    for i in range(3):
        a = ref.positions(q, i, u)
        b = ref.positions_by_quadrature(q, i, u)
        errlog.check(
            "reference: S,C positions vs tangent quadrature (rel)", rel_max(a - b, q[:3].sum()), 1e-13
        )


@given(q=configurations())
@settings(max_examples=40)
def test_tip_pose_matches_reference(q, errlog):
    """tip_pose = (p(3, 1), phi_1 + theta_1 + theta_2 + theta_3) from the reference geometry.

    1e-13 relative to the total length (position) and 1e-13 rad-relative (heading).
    """
    x, z, ang = oa.tip_pose(q)
    tip = ref.positions(q, 2, np.array([1.0]))[0]
    length = q[:3].sum()
    errlog.check("tip_pose vs reference (rel length)", max(abs(x - tip[0]), abs(z - tip[1])) / length, 1e-13)
    heading = float(np.sum(q[:3] * q[3:]))
    errlog.check("tip heading vs sum of theta_i", abs(ang - heading) / max(1.0, abs(heading)), 1e-13)


@given(q=configurations(), n=st.integers(2, 80))
@settings(max_examples=40)
def test_backbone_endpoints(q, n, errlog):
    """backbone(q, n): first point the origin, last point the tip_pose, y column zero, n rows.

    Endpoints to 1e-13 relative to the arm length (rounding of the accumulated
    section transforms).
    """
    pts = oa.backbone(q, n)
    assert pts.shape == (n, 3)
    assert np.all(np.isfinite(pts))
    assert np.array_equal(pts[:, 1], np.zeros(n))
    length = q[:3].sum()
    assert np.max(np.abs(pts[0])) == 0.0
    x, z, _ = oa.tip_pose(q)
    errlog.check(
        "backbone last point vs tip (rel)", max(abs(pts[-1, 0] - x), abs(pts[-1, 2] - z)) / length, 1e-13
    )


@given(d=st.tuples(lengths, lengths, lengths), theta_total=angles, n=st.integers(2, 80))
@settings(max_examples=40)
def test_backbone_spacing_on_one_arc(d, theta_total, n, errlog):
    """On a single arc (k_1 = k_2 = k_3 = k) consecutive backbone points are equal chords.

    Points equally spaced in arc length s = L/(n-1) on a circle of curvature k are
    a chord c = 2 sin(k s / 2) / k apart (= s for k = 0), and all lie on that
    circle (centre (0, 1/k)). Chord lengths to 1e-12 relative to s.
    """
    d = np.array(d)
    length = d.sum()
    k = theta_total / length
    q = np.concatenate([d, [k, k, k]])
    pts = oa.backbone(q, n)
    s = length / (n - 1)
    chord = s * np.sinc(k * s / (2 * np.pi))  # 2 sin(k s/2)/k, also at k = 0
    spacing = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    errlog.check("backbone chord spacing (rel)", np.max(np.abs(spacing - chord)) / s, 1e-12)
    if abs(k) > 1e-3:
        radius = np.hypot(pts[:, 0], pts[:, 2] - 1.0 / k)
        errlog.check("backbone on circle (rel)", np.max(np.abs(radius - 1 / abs(k))) * abs(k), 1e-12)


@given(q=configurations())
@settings(max_examples=30)
def test_mirror_symmetry(q, errlog):
    """Mirror z -> -z maps k -> -k: M_dd, M_kk unchanged, M_dk flips sign; tip z flips.

    An exact symmetry of MODEL.md's geometry (independent of any implementation
    detail): checked to 1e-14 relative (rounding; S is even and C odd exactly
    in both series and closed forms, up to rounding).
    """
    p = oa.ArmParams(mass=1.0, radius=0.05)
    qm = q.copy()
    qm[3:] *= -1.0
    M, Mm = oa.mass_matrix(q, p), oa.mass_matrix(qm, p)
    sign = np.ones((6, 6))
    sign[:3, 3:] = sign[3:, :3] = -1.0
    errlog.check("mirror symmetry of M (rel)", rel_max(Mm - sign * M, M), 1e-14)
    x, z, a = oa.tip_pose(q)
    xm, zm, am = oa.tip_pose(qm)
    errlog.check(
        "mirror symmetry of tip (rel)", max(abs(x - xm), abs(z + zm), abs(a + am)) / q[:3].sum(), 1e-14
    )


# --------------------------------------------------------------------------- checks module


def test_checks_skew_residual_on_a_coiled_state(errlog):
    """octarm_app.core.checks.skew_residual is < 1e-7 at a state with a strongly bent short section.

    Regression (fails on commit 10c0f54 and earlier): its FD step was scaled by max|q| across lengths
    and curvatures, so with k_2 = -48 /m it reported 1.7e-5 here for an exactly
    skew M' - 2V (test_mdot_minus_2v_is_skew_symmetric). Its docstring states an
    FD error ~1e-10; tolerance 1e-7.
    """
    from octarm_app.core.checks import skew_residual

    p = oa.ArmParams(mass=1.0, radius=0.05)
    q = np.array([0.845, 0.0888, 0.573, 0.922, -48.06, -9.925])
    qd = np.array([0.2437, 0.5193, 0.2833, -1.048, -1.741, -0.9504])
    errlog.check("checks.skew_residual, coiled state (rel)", skew_residual(q, qd, p), 1e-7)


@given(data=st.data(), q=configurations(), p=arm_params())
def test_checks_skew_residual_small_everywhere(data, q, p, errlog):
    """checks.skew_residual (its own 2nd-order FD of M') is small over the whole domain.

    Its time step moves no length by more than 1e-5 of itself and no bending angle
    by more than 1e-5 rad, so its truncation error is ~(1e-5)^2 / 6 times the
    third derivative relative to the first (<= ~1e2, see FD_TOL): <= ~2e-9, and
    rounding ~eps / 1e-5 ~ 2e-11. Tolerance 1e-7.
    """
    from octarm_app.core.checks import skew_residual

    qd = data.draw(velocities(q))
    errlog.check("checks.skew_residual, random states (rel)", skew_residual(q, qd, p), 1e-7)


@pytest.mark.parametrize("garbage", [np.nan, np.inf, -1e308])
def test_kernels_ignore_old_contents_of_scratch_arrays(garbage):
    """Kernels get scratch arrays from np.empty: whatever was in them must not reach the results.

    Regression: arm_terms once derived its typed zero from M[0, 0] * 0.0, so NaN or inf
    left in M's memory turned every output into NaN (seen in CI as a NaN skew residual).
    """
    from octarm_app.kernels import arm

    p = oa.ArmParams(mass=1.2, radius=0.04, gravity=(0.0, -9.81), stiffness=(1.0,) * 6)
    pvec = p.to_vector()
    q = np.array([0.3, 0.25, 0.4, 1.5, -2.0, 0.7])
    qd = np.array([0.1, -0.2, 0.05, 0.3, 0.4, -0.6])
    tau = np.array([0.1, 0.0, -0.1, 0.01, 0.0, 0.02])
    outputs = []
    for fill in (0.0, garbage):
        M, h, G, rhs, qdd = (np.full(shape, fill) for shape in ((6, 6), 6, 6, 6, 6))
        u = arm.arm_terms(q, qd, pvec, M.copy(), h.copy(), G.copy())
        Mc, hc, Gc = M.copy(), h.copy(), G.copy()
        arm.arm_terms(q, qd, pvec, Mc, hc, Gc)
        ok = arm.forward_dynamics_into(q, qd, tau, pvec, qdd, M, h, G, rhs)
        outputs.append((u, Mc, hc, Gc, qdd.copy(), ok))
    (u0, M0, h0, G0, a0, ok0), (u1, M1, h1, G1, a1, ok1) = outputs
    assert ok0 and ok1 and u0 == u1
    for clean, dirty in ((M0, M1), (h0, h1), (G0, G1), (a0, a1)):
        np.testing.assert_array_equal(dirty, clean)
