"""Numba kernels of the arm model: geometry, mass matrix, bias and generalized forces.

Everything here is a pure function on float arrays (no Python objects, no I/O),
compiled with the options of `_jit` (``nogil=True``, so that the browser app
can run it in a thread beside its web server; strict IEEE arithmetic, which
`_jit` explains). The equations are those
of MODEL.md; `docs/model.md` maps each one to the function below that
implements it.

Conventions (MODEL.md, Geometry):
    q = [d1, d2, d3, k1, k2, k3]; section i has bending angle theta_i = k_i d_i,
    start heading phi_i = theta_1 + ... + theta_(i-1), start point P_i, and a
    material point at u in [0, 1] sits at
        p(i, u) = P_i + R(phi_i) w_i(u),   w_i(u) = d_i u [S(u theta_i), C(u theta_i)]
    in the (x, z) plane, with S(a) = sin(a)/a and C(a) = (1 - cos a)/a.

The kinetic energy integrals over u use Gauss-Legendre quadrature
(`N_NODES` nodes per section). All kernels accept complex128 ``q`` too: the
complex-step derivative of `arm_terms` gives dM/dq to machine precision, which
`mass_matrix_derivatives` and `coriolis_matrix` use.
"""

import math

import numpy as np

from ._jit import kernel
from .geometry import _local_point, _section_point, arc_functions, arc_functions_cs  # noqa: F401 (re-exported)
from .layout import (
    N_DOF,
    P_DAMPING,
    P_GRAVITY,
    P_MASS,
    P_PAYLOAD,
    P_RADIUS,
    P_REST,
    P_SECTION_MASS,
    P_STIFFNESS,
    P_UNIFORM,
)
from .world import world_force, world_potential

N_NODES = 10  # Gauss-Legendre nodes per section: ~1e-15 relative in M for |theta_i| <= 2 pi
_x, _w = np.polynomial.legendre.leggauss(N_NODES)
GL_U = 0.5 * (_x + 1.0)
GL_W = 0.5 * _w

_HALF = (N_NODES + 1) // 2  # nodes whose cos/sin are computed; the others mirror them
assert _HALF <= 6 and np.allclose(GL_U + GL_U[::-1], 1.0, rtol=0, atol=1e-15)

# Columns of the Jacobian that section i (0-based) depends on: d_0, k_0, ..., d_i, k_i.
ACTIVE = np.array([0, 3, 1, 4, 2, 5])


@kernel
def _add_payload(q, payload, tip, gx, gz, cdx, cdz, ckx, ckz, pvx, pvz, M, h, G):
    """The tip payload m_p, ``tip`` = (x, z, bias acceleration x, z) (docs/world.md, Payload):
    M += m_p J^T J, h += m_p J^T (J' q'), G -= m_p J^T g, J the tip's position Jacobian, built from
    the sections' end columns ``cd``, ``ck`` and pivots ``pv`` that `arm_terms` keeps."""
    px, pz, ax, az = tip
    jx = np.empty(N_DOF, dtype=M.dtype)
    jz = np.empty(N_DOF, dtype=M.dtype)
    for l in range(3):
        ox = px - pvx[l]
        oz = pz - pvz[l]
        jx[l] = cdx[l] - q[3 + l] * oz
        jz[l] = cdz[l] + q[3 + l] * ox
        jx[3 + l] = ckx[l] - q[l] * oz
        jz[3 + l] = ckz[l] + q[l] * ox
    for ia in range(N_DOF):
        a = ACTIVE[ia]
        h[a] += payload * (jx[a] * ax + jz[a] * az)
        G[a] -= payload * (jx[a] * gx + jz[a] * gz)
        for ib in range(ia + 1):
            b = ACTIVE[ib]
            M[a, b] += payload * (jx[a] * jx[b] + jz[a] * jz[b])


@kernel
def arm_terms(q, qd, pvec, M, h, G):
    """Mass matrix, bias force and gravity force at (q, q'); returns the gravity potential.

    Fills ``M`` (6x6) with M(q), ``h`` (6) with V(q, q') q' (the Euler-Lagrange
    bias, equal to the Christoffel form of MODEL.md) and ``G`` (6) with the
    gravity term G(q) = dU_g/dq. Returns U_g = -sum_i m_i int g . p du [J].

    Per quadrature node the kernel builds the point's Jacobians Jp (2x6) and
    Jphi (1x6), its velocity and its acceleration at q'' = 0, and accumulates
    M += m_i w (Jp^T Jp + r^2/4 Jphi^T Jphi) and h += m_i w J^T (bias accel.).
    With uniform mass the weights m_i = m d_i / d depend on q, which adds
    sum_i [m_i' (M_i q') - 1/2 (dm_i/dq) q'^T M_i q'] to h (MODEL.md, Energy).
    """
    # A zero of M's type (float, or complex for the complex-step derivative). M may come
    # from np.empty, so its old contents must never be read (garbage * 0 can be NaN).
    M[0, 0] = 0.0
    dtype_zero = M[0, 0]
    for a in range(N_DOF):
        h[a] = dtype_zero
        G[a] = dtype_zero
        for b in range(N_DOF):
            M[a, b] = dtype_zero
    uniform = pvec[P_UNIFORM] != 0.0
    mass = pvec[P_MASS]
    r2q = 0.25 * pvec[P_RADIUS] * pvec[P_RADIUS]
    gx = pvec[P_GRAVITY]
    gz = pvec[P_GRAVITY + 1]
    gravity = gx != 0.0 or gz != 0.0
    payload = pvec[P_PAYLOAD]
    length = q[0] + q[1] + q[2]
    length_dot = qd[0] + qd[1] + qd[2]

    # Rows: Jp_x, Jp_z, Jphi; then per earlier section l: the u = 1 columns
    # R dw/dd, R dw/dk and the pivot P_(l+1) about which its bending turns
    # everything beyond it.
    # Last rows: cos and sin of u theta at the first half of the nodes, from which
    # the mirrored nodes (u' = 1 - u) follow by angle addition.
    work = np.empty((11, N_DOF), dtype=M.dtype)  # every entry is written before it is read
    jx, jz, jf = work[0], work[1], work[2]
    cdx, cdz, ckx, ckz, pvx, pvz = work[3], work[4], work[5], work[6], work[7], work[8]
    cos_half, sin_half = work[9], work[10]

    px = pz = vx = vz = ax = az = dtype_zero  # P_i, its velocity and bias acceleration
    phid = phidd = dtype_zero  # rate of the heading at P_i, and its q'' = 0 acceleration
    cphi = dtype_zero + 1.0  # cos and sin of the heading at P_i
    sphi = dtype_zero
    potential = dtype_zero
    for i in range(3):
        d = q[i]
        k = q[3 + i]
        dd = qd[i]
        kd = qd[3 + i]
        if uniform:
            mi = mass * d / length
            mi_dot = mass * (dd / length - d * length_dot / (length * length))
        else:
            mi = pvec[P_SECTION_MASS + i] + dtype_zero
            mi_dot = dtype_zero
        theta_dot = kd * d + k * dd
        n_act = 2 * (i + 1)
        kinetic_i = dtype_zero  # int |v|^2 + r^2/4 omega^2 du (unit mass)
        gravity_i = dtype_zero  # int g . p du
        cos_t = np.cos(k * d)
        sin_t = np.sin(k * d)
        for node in range(N_NODES + 1):
            last = node == N_NODES
            if last:
                u, c, s = 1.0, cos_t, sin_t
            elif node < _HALF:
                u = GL_U[node]
                c = np.cos(u * k * d)
                s = np.sin(u * k * d)
                cos_half[node] = c
                sin_half[node] = s
            else:  # GL nodes are symmetric: u = 1 - u_m
                u = GL_U[node]
                m = N_NODES - 1 - node
                c = cos_t * cos_half[m] + sin_t * sin_half[m]
                s = sin_t * cos_half[m] - cos_t * sin_half[m]
            wx, wz, wdx, wdz, wkx, wkz, wdotx, wdotz, waccx, waccz = _local_point(u, d, k, dd, kd, c, s)
            rx = cphi * wx - sphi * wz  # R(phi) w
            rz = sphi * wx + cphi * wz
            rdotx = cphi * wdotx - sphi * wdotz
            rdotz = sphi * wdotx + cphi * wdotz
            pxn = px + rx
            pzn = pz + rz
            vxn = vx - phid * rz + rdotx
            vzn = vz + phid * rx + rdotz
            axn = ax - phidd * rz - phid * phid * rx - 2.0 * phid * rdotz + cphi * waccx - sphi * waccz
            azn = az + phidd * rx - phid * phid * rz + 2.0 * phid * rdotx + sphi * waccx + cphi * waccz
            if last:
                cdx[i] = cphi * wdx - sphi * wdz
                cdz[i] = sphi * wdx + cphi * wdz
                ckx[i] = cphi * wkx - sphi * wkz
                ckz[i] = sphi * wkx + cphi * wkz
                pvx[i] = pxn
                pvz[i] = pzn
                px, pz, vx, vz, ax, az = pxn, pzn, vxn, vzn, axn, azn
                if i == 2 and payload != 0.0:
                    potential -= payload * (gx * pxn + gz * pzn)
                    tip = (pxn, pzn, axn, azn)
                    _add_payload(q, payload, tip, gx, gz, cdx, cdz, ckx, ckz, pvx, pvz, M, h, G)
                break
            for l in range(i):
                ox = pxn - pvx[l]
                oz = pzn - pvz[l]
                jx[l] = cdx[l] - q[3 + l] * oz
                jz[l] = cdz[l] + q[3 + l] * ox
                jx[3 + l] = ckx[l] - q[l] * oz
                jz[3 + l] = ckz[l] + q[l] * ox
                jf[l] = q[3 + l]
                jf[3 + l] = q[l]
            jx[i] = cphi * wdx - sphi * wdz
            jz[i] = sphi * wdx + cphi * wdz
            jx[3 + i] = cphi * wkx - sphi * wkz
            jz[3 + i] = sphi * wkx + cphi * wkz
            jf[i] = u * k
            jf[3 + i] = u * d
            omega = phid + u * theta_dot
            alpha = phidd + 2.0 * u * kd * dd
            wm = GL_W[node] * mi
            wmd = GL_W[node] * mi_dot
            # Per-node force densities, so that each column needs 3 multiply-adds.
            hx = wm * axn + wmd * vxn
            hz = wm * azn + wmd * vzn
            hf = r2q * (wm * alpha + wmd * omega)
            for ia in range(n_act):
                a = ACTIVE[ia]
                h[a] += jx[a] * hx + jz[a] * hz + jf[a] * hf
                if gravity:
                    G[a] -= wm * (jx[a] * gx + jz[a] * gz)
                sx = wm * jx[a]
                sz = wm * jz[a]
                sf = wm * r2q * jf[a]
                for ib in range(ia + 1):
                    b = ACTIVE[ib]
                    M[a, b] += sx * jx[b] + sz * jz[b] + sf * jf[b]
            kinetic_i += GL_W[node] * (vxn * vxn + vzn * vzn + r2q * omega * omega)
            if gravity:
                gravity_i += GL_W[node] * (gx * pxn + gz * pzn)
        potential -= mi * gravity_i
        if uniform:
            # dm_i/dd_j = m (delta_ij / d - d_i / d^2); curvatures carry no mass.
            for j in range(3):
                dmi = mass * ((1.0 if j == i else 0.0) / length - d / (length * length))
                h[j] -= 0.5 * dmi * kinetic_i
                G[j] -= dmi * gravity_i
        cphi, sphi = cphi * cos_t - sphi * sin_t, sphi * cos_t + cphi * sin_t
        phid += theta_dot
        phidd += 2.0 * kd * dd
    # ACTIVE ordering fills either triangle; make M symmetric.
    for a in range(N_DOF):
        for b in range(a + 1, N_DOF):
            s = M[a, b] + M[b, a]
            M[a, b] = s
            M[b, a] = s
    return potential


@kernel
def cholesky_solve(A, b, x):
    """Solve A x = b for symmetric positive definite A (overwritten by its factor).

    Returns False, leaving x untouched, if A is not positive definite.
    """
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if not s > 0.0:
            return False
        ljj = math.sqrt(s)
        A[j, j] = ljj
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / ljj
    for i in range(n):  # L y = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * x[k]
        x[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = x[i]
        for k in range(i + 1, n):
            s -= A[k, i] * x[k]
        x[i] = s / A[i, i]
    return True


@kernel
def generalized_force(q, qd, tau, pvec, h, G, out):
    """out = tau - h - D q' - K (q - q0) - G + Q_world: the right-hand side of M q'' = out.

    Q_world: the point forces and contact forces of the arm's world (`world.world_force`).
    """
    for j in range(N_DOF):
        out[j] = (
            tau[j]
            - h[j]
            - pvec[P_DAMPING + j] * qd[j]
            - pvec[P_STIFFNESS + j] * (q[j] - pvec[P_REST + j])
            - G[j]
        )
    world_force(q, qd, pvec, out)


@kernel
def forward_dynamics_into(q, qd, tau, pvec, qdd, M, h, G, rhs):
    """q'' from M q'' + V q' + D q' + K (q - q0) + G = tau (MODEL.md, Energy).

    ``M``, ``h``, ``G``, ``rhs`` are scratch arrays (6x6, 6, 6, 6) so that
    integrator loops allocate nothing per step. Returns False if M is not
    positive definite.
    """
    arm_terms(q, qd, pvec, M, h, G)
    generalized_force(q, qd, tau, pvec, h, G, rhs)
    return cholesky_solve(M, rhs, qdd)


@kernel
def forward_dynamics_kernel(q, qd, tau, pvec, qdd):
    M = np.empty((N_DOF, N_DOF))
    h = np.empty(N_DOF)
    G = np.empty(N_DOF)
    rhs = np.empty(N_DOF)
    return forward_dynamics_into(q, qd, tau, pvec, qdd, M, h, G, rhs)


@kernel
def energy_kernel(q, qd, pvec):
    """(kinetic, potential) energy [J]; potential = springs + gravity (with the payload's) + the
    world's constant forces and contact springs (`world.world_potential`)."""
    M = np.empty((N_DOF, N_DOF))
    h = np.empty(N_DOF)
    G = np.empty(N_DOF)
    potential = arm_terms(q, qd, pvec, M, h, G)
    kinetic = 0.0
    for a in range(N_DOF):
        for b in range(N_DOF):
            kinetic += 0.5 * qd[a] * M[a, b] * qd[b]
        dq = q[a] - pvec[P_REST + a]
        potential += 0.5 * pvec[P_STIFFNESS + a] * dq * dq
    return kinetic, potential + world_potential(q, pvec)


COMPLEX_STEP = 1e-30


@kernel
def mass_matrix_derivatives(q, pvec, dM):
    """dM[l] = dM/dq_l (6x6x6), by complex-step differentiation of `arm_terms`."""
    qc = np.empty(N_DOF, dtype=np.complex128)
    qd0 = np.zeros(N_DOF)
    Mc = np.empty((N_DOF, N_DOF), dtype=np.complex128)
    hc = np.empty(N_DOF, dtype=np.complex128)
    Gc = np.empty(N_DOF, dtype=np.complex128)
    for l in range(N_DOF):
        for j in range(N_DOF):
            qc[j] = q[j]
        qc[l] += 1j * COMPLEX_STEP
        arm_terms(qc, qd0, pvec, Mc, hc, Gc)
        for a in range(N_DOF):
            for b in range(N_DOF):
                dM[l, a, b] = Mc[a, b].imag / COMPLEX_STEP


@kernel
def coriolis_kernel(q, qd, pvec, V):
    """Christoffel-form V(q, q') (MODEL.md, Energy): V = (M' + A - A^T) / 2, A = d(M q')/dq."""
    dM = np.empty((N_DOF, N_DOF, N_DOF))
    mass_matrix_derivatives(q, pvec, dM)
    for a in range(N_DOF):
        for b in range(N_DOF):
            mdot = 0.0
            a_ab = 0.0  # d(M q')_a / dq_b
            a_ba = 0.0  # d(M q')_b / dq_a
            for l in range(N_DOF):
                mdot += dM[l, a, b] * qd[l]
                a_ab += dM[b, a, l] * qd[l]
                a_ba += dM[a, b, l] * qd[l]
            V[a, b] = 0.5 * (mdot + a_ab - a_ba)


@kernel
def tip_pose_kernel(q):
    """(x, z, heading) of the tip [m, m, rad]."""
    px = 0.0
    pz = 0.0
    phi = 0.0
    for i in range(3):
        px, pz = _section_point(px, pz, phi, q[i], q[3 + i], 1.0)
        phi += q[3 + i] * q[i]
    return px, pz, phi


@kernel
def backbone_kernel(q, out):
    """Fill out (n, 3) with n backbone points, equally spaced in arc length, base to tip.

    Points are (x, 0, z) in the base frame [m]; section boundaries fall between
    samples unless the spacing hits them exactly.
    """
    n = out.shape[0]
    total = q[0] + q[1] + q[2]
    section = 0
    start = 0.0  # arc length at the start of `section`
    px = 0.0
    pz = 0.0
    phi = 0.0
    for j in range(n):
        s_arc = total * j / (n - 1) if n > 1 else 0.0
        while section < 2 and s_arc > start + q[section]:
            px, pz = _section_point(px, pz, phi, q[section], q[3 + section], 1.0)
            phi += q[3 + section] * q[section]
            start += q[section]
            section += 1
        d = q[section]
        u = min(max((s_arc - start) / d, 0.0), 1.0)
        out[j, 0], out[j, 2] = _section_point(px, pz, phi, d, q[3 + section], u)
        out[j, 1] = 0.0


@kernel
def trajectory_outputs_kernel(q, qd, pvec, out):
    """Per sample: tip x, tip z [m], tip heading [rad], kinetic, potential energy [J].

    q, qd: (n, 6); out: (n, 5).
    """
    for j in range(q.shape[0]):
        out[j, 0], out[j, 1], out[j, 2] = tip_pose_kernel(q[j])
        out[j, 3], out[j, 4] = energy_kernel(q[j], qd[j], pvec)


@kernel
def section_samples_kernel(q, out_xyz, out_heading):
    """Points and headings at u = j / (n - 1) along each section, for drawing.

    out_xyz: (3, n, 3) points (x, 0, z) [m]; out_heading: (3, n) tangent angles
    phi(i, u) [rad] measured from +x toward +z.
    """
    n = out_xyz.shape[1]
    px = 0.0
    pz = 0.0
    phi = 0.0
    for i in range(3):
        d = q[i]
        k = q[3 + i]
        for j in range(n):
            u = j / (n - 1)
            out_xyz[i, j, 0], out_xyz[i, j, 2] = _section_point(px, pz, phi, d, k, u)
            out_xyz[i, j, 1] = 0.0
            out_heading[i, j] = phi + u * k * d
        px = out_xyz[i, n - 1, 0]
        pz = out_xyz[i, n - 1, 2]
        phi += k * d
