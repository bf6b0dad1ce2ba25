"""Independent plain-NumPy reference implementations of the arm model (MODEL.md).

Nothing here imports `octarm_app`: the functions are written from MODEL.md's
formulas alone, with different numerical methods from the package's Numba
kernels wherever that is possible, so that agreement between the two is
evidence that both are right.

* Geometry: p(i, u) = P_i + d_i u R(phi_i) [S(u theta_i), C(u theta_i)], with
  S and C evaluated by a guarded Taylor series for |a| < 1 and closed forms
  elsewhere (the package uses arc integrals E_n with a switch at 0.5).
  `positions_by_quadrature` evaluates the same points without S and C at all
  (p = P_i + d_i u int_0^1 e(phi_i + t u theta_i) dt by Gauss-Legendre).
* Jacobians: complex-step differentiation of that NumPy geometry (every
  function accepts complex q), not hand-derived columns.
* Mass matrix: Gauss-Legendre quadrature with 64 nodes per section of the
  MODEL.md integrand m_i (Jp^T Jp + r^2/4 Jphi^T Jphi).
* Gravity: the potential U_g = -sum_i m_i(q) int g . p du, differentiated by
  complex step (which carries the dm_i/dq term of "uniform" mass for free).
* `chain_mass_matrix`: an N-link rigid planar chain that follows the same
  arcs (MODEL.md invariant 5).
"""

from __future__ import annotations

import numpy as np

CS_STEP = 1e-30  # complex step: derivative error ~ step^2, no subtractive cancellation

# Taylor coefficients (in a^2) of S(a) = sin(a)/a and C(a)/a = (1 - cos a)/a^2.
_N_SERIES = 14  # |a| < 1: first omitted term ~ 1/28! ~ 3e-30
_S_COEF = np.array([(-1.0) ** j / np.prod(np.arange(1.0, 2 * j + 2)) for j in range(_N_SERIES)])
_C_COEF = np.array([(-1.0) ** j / np.prod(np.arange(1.0, 2 * j + 3)) for j in range(_N_SERIES)])
_SERIES_BELOW = 1.0


def _poly_a2(coef, a2):
    acc = np.zeros_like(a2)
    for c in coef[::-1]:
        acc = acc * a2 + c
    return acc


def arc_s_c(a):
    """S(a) = sin(a)/a and C(a) = (1 - cos a)/a (entire), for real or complex arrays a."""
    a = np.asarray(a)
    dtype = np.result_type(a.dtype, np.float64)
    a = a.astype(dtype)
    small = np.abs(a) < _SERIES_BELOW
    safe = np.where(small, 1.0, a)  # avoid 0/0 in the branch we do not use
    s_closed = np.sin(safe) / safe
    c_closed = (1.0 - np.cos(safe)) / safe
    a2 = a * a
    s_series = _poly_a2(_S_COEF, a2)
    c_series = a * _poly_a2(_C_COEF, a2)
    return np.where(small, s_series, s_closed), np.where(small, c_series, c_closed)


def section_frames(q):
    """Start point P_i (3, 2) and start heading phi_i (3,) of each section."""
    q = np.asarray(q)
    dtype = np.result_type(q.dtype, np.float64)
    starts = np.zeros((3, 2), dtype=dtype)
    headings = np.zeros(3, dtype=dtype)
    p = np.zeros(2, dtype=dtype)
    phi = dtype.type(0.0)
    for i in range(3):
        starts[i] = p
        headings[i] = phi
        d, k = q[i], q[3 + i]
        s, c = arc_s_c(k * d)
        p = p + d * np.array([np.cos(phi) * s - np.sin(phi) * c, np.sin(phi) * s + np.cos(phi) * c])
        phi = phi + k * d
    return starts, headings


def positions(q, i, u):
    """Points p(i, u) (len(u), 2) [x, z] of section i (0-based) at material coordinates u."""
    q = np.asarray(q)
    u = np.asarray(u, dtype=float)
    starts, headings = section_frames(q)
    d, k, phi = q[i], q[3 + i], headings[i]
    s, c = arc_s_c(u * k * d)
    wx, wz = d * u * s, d * u * c
    x = starts[i, 0] + np.cos(phi) * wx - np.sin(phi) * wz
    z = starts[i, 1] + np.sin(phi) * wx + np.cos(phi) * wz
    return np.stack([x, z], axis=-1)


def headings_at(q, i, u):
    """phi(i, u) = phi_i + u theta_i."""
    q = np.asarray(q)
    u = np.asarray(u, dtype=float)
    phi_i = sum(q[3 + l] * q[l] for l in range(i))
    return phi_i + u * q[3 + i] * q[i]


def positions_by_quadrature(q, i, u, n=40):
    """p(i, u) without S and C: P_i + d_i u int_0^1 [cos, sin](phi_i + t u theta_i) dt (Gauss-Legendre)."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    x, w = np.polynomial.legendre.leggauss(n)
    t, w = 0.5 * (x + 1.0), 0.5 * w
    p = np.zeros(2)
    out = np.empty((u.size, 2))
    phi = 0.0
    for sec in range(i + 1):
        d, k = q[sec], q[3 + sec]
        uu = u if sec == i else np.ones(1)
        ang = phi + np.outer(uu, t) * k * d
        seg = d * uu[:, None] * np.stack([np.cos(ang) @ w, np.sin(ang) @ w], axis=-1)
        if sec == i:
            out[:] = p + seg
        else:
            p = p + seg[0]
        phi += k * d
    return out


def complex_step_jacobian(fun, q):
    """d fun(q) / dq (..., 6) by complex step: fun must accept complex q."""
    q = np.asarray(q, dtype=float)
    cols = []
    for l in range(q.size):
        qc = q.astype(complex)
        qc[l] += 1j * CS_STEP
        cols.append(np.imag(fun(qc)) / CS_STEP)
    return np.stack(cols, axis=-1)


def section_masses(q, mass, distribution, masses=None):
    """m_1..m_3 at q: m d_i / d (uniform, works for complex q) or the fixed masses."""
    q = np.asarray(q)
    if distribution == "uniform":
        return mass * q[:3] / (q[0] + q[1] + q[2])
    if masses is None:
        masses = (mass / 3.0,) * 3
    return np.asarray(masses, dtype=float)


def gauss_legendre_01(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def mass_matrix_ref(q, mass, radius, distribution="uniform", masses=None, n_nodes=64):
    """M(q) from MODEL.md: sum_i m_i int_0^1 (Jp^T Jp + r^2/4 Jphi^T Jphi) du."""
    q = np.asarray(q, dtype=float)
    u, w = gauss_legendre_01(n_nodes)
    m = section_masses(q, mass, distribution, masses)
    M = np.zeros((6, 6))
    for i in range(3):
        Jp = complex_step_jacobian(lambda qq, i=i: positions(qq, i, u), q)  # (n, 2, 6)
        Jf = complex_step_jacobian(lambda qq, i=i: headings_at(qq, i, u), q)  # (n, 6)
        M += m[i] * (
            np.einsum("n,nca,ncb->ab", w, Jp, Jp) + 0.25 * radius**2 * np.einsum("n,na,nb->ab", w, Jf, Jf)
        )
    return M


def gravity_potential(q, mass, gravity, distribution="uniform", masses=None, n_nodes=64):
    """U_g(q) = -sum_i m_i int_0^1 g . p(i, u) du (accepts complex q)."""
    u, w = gauss_legendre_01(n_nodes)
    g = np.asarray(gravity, dtype=float)
    m = section_masses(q, mass, distribution, masses)
    total = 0.0
    for i in range(3):
        total = total - m[i] * (w @ (positions(q, i, u) @ g))
    return total


def gravity_force_ref(q, mass, gravity, distribution="uniform", masses=None):
    """G(q) = dU_g/dq by complex step of `gravity_potential`."""
    return complex_step_jacobian(lambda qq: gravity_potential(qq, mass, gravity, distribution, masses), q)


def energy_ref(q, qd, mass, radius, gravity, stiffness, rest_pose, distribution="uniform", masses=None):
    """(kinetic, potential): 1/2 q'^T M q', 1/2 sum K_j (q_j - q0_j)^2 + U_g."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    M = mass_matrix_ref(q, mass, radius, distribution, masses)
    dq = q - np.asarray(rest_pose, dtype=float)
    springs = 0.5 * float(np.sum(np.asarray(stiffness) * dq * dq))
    return 0.5 * qd @ M @ qd, springs + float(gravity_potential(q, mass, gravity, distribution, masses))


def chain_mass_matrix(q, n_links, mass, radius, distribution="uniform", masses=None):
    """Mass matrix in q-coordinates of an N-link rigid chain inscribed in the arcs.

    Section i is split into ``n_links`` chords between the backbone points at
    u = j/N, j = 0..N. Each chord is a rigid solid cylinder of mass m_i / N
    (its mass lumped at the chord midpoint) with rotational inertia
    (m_i / N) (r^2/4 + L^2/12) about the bending axis through that midpoint,
    L the chord length: r^2/4 per unit mass is the disk term of MODEL.md, and
    L^2/12 is the rod's own term. The chord's angle is the arc heading at the
    middle of its u-interval (exact for a circular arc: the chord is parallel
    to the tangent there).

    Why O(1/N^2): the continuum integral int_0^1 f(u) du over a section is
    replaced by the midpoint rule h sum f(u_mid), h = 1/N, whose error is
    O(h^2); the chord midpoint lies off the arc by the sagitta ~ L^2 k / 8 =
    O(h^2), which changes its velocity by O(h^2); the rigid chord does not
    stretch, which misses the slice's own stretching energy ~ h^2/12 |d_i'|^2
    per unit mass, again O(h^2) in total. All error terms are smooth in u,
    so the error is C(q) / N^2 + O(1/N^4).
    """
    q = np.asarray(q, dtype=float)
    m = section_masses(q, mass, distribution, masses)
    nodes = np.linspace(0.0, 1.0, n_links + 1)
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    M = np.zeros((6, 6))
    for i in range(3):

        def centers(qq, i=i):
            p = positions(qq, i, nodes)
            return 0.5 * (p[1:] + p[:-1])

        def angles(qq, i=i):
            return headings_at(qq, i, mids)

        p = positions(q, i, nodes)
        length2 = np.sum((p[1:] - p[:-1]) ** 2, axis=-1)  # chord lengths^2 (n,)
        Jc = complex_step_jacobian(centers, q)  # (n, 2, 6)
        Ja = complex_step_jacobian(angles, q)  # (n, 6)
        mu = m[i] / n_links
        inertia = mu * (0.25 * radius**2 + length2 / 12.0)
        M += mu * np.einsum("nca,ncb->ab", Jc, Jc) + np.einsum("n,na,nb->ab", inertia, Ja, Ja)
    return M
