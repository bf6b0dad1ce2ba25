"""Numba kernels of the arm's world: point forces and penalty contact with obstacles (docs/world.md).

The world lives in the parameter vector (`layout.P_PAYLOAD` ... `P_SIZE`). The
tip payload changes the mass matrix and is handled by `arm.arm_terms`; this
module adds the generalized forces of

- point forces: F [N] (world x, z) at the material point (section i, u), as
  J(i, u)^T F, with J the point's position Jacobian (`point_jacobian`);
- a pull (the live app's grab): a spring k (anchor - p) from a material point to an
  anchor, its force capped (`pull_force`);
- contact: the tube (backbone plus the radius r) against half-planes and discs,
  tested at `P_CONTACT_POINTS` material points per section (u = j / (n - 1)).
  A point whose tube surface is a depth delta inside an obstacle feels the
  Hunt-Crossley normal force f_n = k_c delta (1 + c delta') (never pulling)
  and the regularized Coulomb friction f_t = -mu f_n tanh(v_t / v_s) along
  the surface, applied as J^T (f_n n + f_t t).

A point force is its constant part plus, optionally, schedule segments
(`inputs.inputs_at` writes the sum into the load's row at each right-hand
side). Every constant force has the potential -F . p(q), and the elastic part of the
contact force the potential k_c delta^2 / 2 (`world_potential`): with no
contact damping and no friction the total energy is conserved.
"""

import math

import numpy as np

from ._jit import kernel
from .geometry import _local_point, arc_functions_cs
from .inputs import inputs_at
from .layout import (
    CONTACT_SUMMARY_SIZE,
    LOAD_CONSTANT,
    LOAD_FORCE,
    LOAD_SIZE,
    N_DOF,
    OBSTACLE_DISC,
    OBSTACLE_PLANE,
    OBSTACLE_SIZE,
    P_CONTACT_DAMPING,
    P_CONTACT_POINTS,
    P_CONTACT_STIFFNESS,
    P_FRICTION,
    P_LOADS,
    P_N_LOADS,
    P_N_OBSTACLES,
    P_OBSTACLES,
    P_PULL,
    P_PULL_ANCHOR,
    P_PULL_MAX_FORCE,
    P_PULL_SECTION,
    P_PULL_STIFFNESS,
    P_PULL_U,
    P_RADIUS,
    P_SLIP_VELOCITY,
)

_COMPLEX_STEP = 1e-30  # as arm.COMPLEX_STEP
_MIN_DISTANCE = 1e-12  # [m] a point this close to a disc's centre has no normal: it is left alone


@kernel
def point_jacobian(q, section, u, J):
    """Fill J (2, 6) with d(x, z)/dq of the material point (section, u); returns its (x, z) [m].

    Accepts complex ``q`` and ``J`` (complex-step derivatives of the point forces).

    ``section`` is 0-based. Columns of later sections are zero. For an earlier
    section l, dp/dd_l = R(phi_l) [cos theta_l, sin theta_l] + k_l perp(p - P_(l+1))
    and dp/dk_l = R(phi_l) d_l^2 [S'(theta_l), C'(theta_l)] + d_l perp(p - P_(l+1))
    (as `kinematics.tip_jacobian`); for the section itself, R(phi_i) dw_i(u)/d(d_i, k_i).
    """
    J[0, 0] = 0.0
    zero = J[0, 0]  # of J's type: complex for the complex-step derivatives of `load_stiffness`
    for r in range(2):
        for c in range(N_DOF):
            J[r, c] = zero
    px = zero
    pz = zero
    phi = zero
    pivots = np.empty((3, 2), dtype=J.dtype)
    for i in range(section + 1):
        d = q[i]
        k = q[3 + i]
        ui = u if i == section else 1.0
        a = ui * k * d
        c = np.cos(a)
        s = np.sin(a)
        wx, wz, wdx, wdz, wkx, wkz, _, _, _, _ = _local_point(ui, d, k, zero, zero, c, s)
        cf = np.cos(phi)
        sf = np.sin(phi)
        J[0, i] = cf * wdx - sf * wdz
        J[1, i] = sf * wdx + cf * wdz
        J[0, 3 + i] = cf * wkx - sf * wkz
        J[1, 3 + i] = sf * wkx + cf * wkz
        px += cf * wx - sf * wz
        pz += sf * wx + cf * wz
        pivots[i, 0] = px
        pivots[i, 1] = pz
        phi += k * d
    for l in range(section):
        ox = px - pivots[l, 0]
        oz = pz - pivots[l, 1]
        J[0, l] -= q[3 + l] * oz
        J[1, l] += q[3 + l] * ox
        J[0, 3 + l] -= q[l] * oz
        J[1, 3 + l] += q[l] * ox
    return px, pz


@kernel
def _add_force(J, fx, fz, out):
    for c in range(N_DOF):
        out[c] += J[0, c] * fx + J[1, c] * fz


@kernel
def _gap(pvec, o, x, z):
    """(gap [m], n_x, n_z) of the tube at backbone point (x, z) to obstacle o: < 0 inside."""
    row = P_OBSTACLES + o * OBSTACLE_SIZE
    kind = pvec[row]
    r = pvec[P_RADIUS]
    if kind == OBSTACLE_PLANE:
        nx = pvec[row + 3]
        nz = pvec[row + 4]
        return nx * (x - pvec[row + 1]) + nz * (z - pvec[row + 2]) - r, nx, nz
    if kind == OBSTACLE_DISC:
        rx = x - pvec[row + 1]
        rz = z - pvec[row + 2]
        dist = math.sqrt(rx * rx + rz * rz)
        if dist < _MIN_DISTANCE:
            return 0.0, 0.0, 0.0
        return dist - pvec[row + 3] - r, rx / dist, rz / dist
    return 0.0, 0.0, 0.0


@kernel
def contact_points(pvec):
    """Contact sample points per section (u = j / (n - 1), j = 1 .. n - 1: the base point never moves)."""
    return max(2, int(pvec[P_CONTACT_POINTS]))


@kernel
def _contact_force(pvec, gap, nx, nz, vx, vz):
    """(f_x, f_z, f_n) [N] on a point a depth -gap inside, moving at (vx, vz), normal (nx, nz)."""
    delta = -gap
    delta_rate = -(nx * vx + nz * vz)
    fn = pvec[P_CONTACT_STIFFNESS] * delta * (1.0 + pvec[P_CONTACT_DAMPING] * delta_rate)
    if fn <= 0.0:  # Hunt-Crossley: a separating contact never pulls
        return 0.0, 0.0, 0.0
    tx = -nz
    tz = nx
    ft = 0.0
    mu = pvec[P_FRICTION]
    if mu > 0.0:
        ft = -mu * fn * math.tanh((tx * vx + tz * vz) / pvec[P_SLIP_VELOCITY])
    return fn * nx + ft * tx, fn * nz + ft * tz, fn


@kernel
def _section_may_touch(pvec, n_obstacles, px, pz, cf, sf, d, k):
    """Whether any obstacle comes near the section starting at (px, pz) with heading (cf, sf): every
    point of an arc of length d lies within d / 2 of its midpoint."""
    a = 0.5 * k * d
    _, _, S, C, _, _, _, _ = arc_functions_cs(a, math.cos(a), math.sin(a))
    x = px + 0.5 * d * (cf * S - sf * C)
    z = pz + 0.5 * d * (sf * S + cf * C)
    for o in range(n_obstacles):
        gap, _, _ = _gap(pvec, o, x, z)
        if gap < 0.5 * d:
            return True
    return False


@kernel
def _contact_samples(q, pvec, n_obstacles, out):
    """Fill rows (section, u, x, z) of ``out`` with the contact sample points of the sections that
    may touch an obstacle (`_section_may_touch`); returns how many."""
    n = contact_points(pvec)
    m = 0
    px = 0.0
    pz = 0.0
    phi = 0.0
    for i in range(3):
        d = q[i]
        k = q[3 + i]
        cf = math.cos(phi)
        sf = math.sin(phi)
        if _section_may_touch(pvec, n_obstacles, px, pz, cf, sf, d, k):
            for j in range(1, n):
                u = j / (n - 1)
                a = u * k * d
                _, _, S, C, _, _, _, _ = arc_functions_cs(a, math.cos(a), math.sin(a))
                out[m, 0] = i
                out[m, 1] = u
                out[m, 2] = px + d * u * (cf * S - sf * C)
                out[m, 3] = pz + d * u * (sf * S + cf * C)
                m += 1
        _, _, S, C, _, _, _, _ = arc_functions_cs(k * d, math.cos(k * d), math.sin(k * d))
        px += d * (cf * S - sf * C)
        pz += d * (sf * S + cf * C)
        phi += k * d
    return m


@kernel
def world_contacts(q, qd, pvec, out, summary):
    """Add the contact forces J^T F to ``out`` (6); fill ``summary`` (rows for the first obstacles,
    `layout.CONTACT_SUMMARY` columns) with each obstacle's total force on the arm (F_x, F_z [N]),
    its number of points in contact and sum f_n, sum f_n x, sum f_n z (the force-weighted centre of
    its contact is their ratio). Returns the number of points in contact."""
    n_obstacles = int(pvec[P_N_OBSTACLES])
    for o in range(summary.shape[0]):
        for c in range(summary.shape[1]):
            summary[o, c] = 0.0
    if n_obstacles == 0:
        return 0
    samples = np.empty((3 * (contact_points(pvec) - 1), 4))
    J = np.empty((2, N_DOF))
    touching = 0
    for m in range(_contact_samples(q, pvec, n_obstacles, samples)):
        i, u, x, z = int(samples[m, 0]), samples[m, 1], samples[m, 2], samples[m, 3]
        for o in range(n_obstacles):
            gap, nx, nz = _gap(pvec, o, x, z)
            if gap >= 0.0:
                continue
            point_jacobian(q, i, u, J)
            vx = 0.0
            vz = 0.0
            for col in range(N_DOF):
                vx += J[0, col] * qd[col]
                vz += J[1, col] * qd[col]
            fx, fz, fn = _contact_force(pvec, gap, nx, nz, vx, vz)
            if fn > 0.0:
                _add_force(J, fx, fz, out)
                touching += 1
                if o < summary.shape[0]:
                    summary[o, 0] += fx
                    summary[o, 1] += fz
                    summary[o, 2] += 1.0
                    summary[o, 3] += fn
                    summary[o, 4] += fn * x
                    summary[o, 5] += fn * z
    return touching


@kernel
def world_force(q, qd, pvec, out):
    """Add the world's generalized forces to ``out`` (6): point forces and contact (module doc)."""
    n_loads = int(pvec[P_N_LOADS])
    if n_loads > 0:
        J = np.empty((2, N_DOF))
        for r in range(n_loads):
            row = P_LOADS + r * LOAD_SIZE
            point_jacobian(q, int(pvec[row]), pvec[row + 1], J)
            _add_force(J, pvec[row + LOAD_FORCE], pvec[row + LOAD_FORCE + 1], out)
    if pvec[P_N_OBSTACLES] > 0.0:
        summary = np.empty((0, CONTACT_SUMMARY_SIZE))
        world_contacts(q, qd, pvec, out, summary)
    if pvec[P_PULL] != 0.0:
        J = np.empty((2, N_DOF))
        fx, fz, _, _ = pull_force(q, pvec, J)
        _add_force(J, fx, fz, out)


@kernel
def pull_force(q, pvec, J):
    """The pull's force (F_x, F_z) [N] on its point, k (anchor - p) capped at the largest force, and the
    point p (x, z) [m]; fills J (2, 6) with the point's Jacobian. The pull is an input, like the
    torques: its work is not in `world_potential`."""
    x, z = point_jacobian(q, int(pvec[P_PULL_SECTION]), pvec[P_PULL_U], J)
    k = pvec[P_PULL_STIFFNESS]
    fx = k * (pvec[P_PULL_ANCHOR] - x)
    fz = k * (pvec[P_PULL_ANCHOR + 1] - z)
    size = math.sqrt(fx * fx + fz * fz)
    cap = pvec[P_PULL_MAX_FORCE]
    if size > cap:
        fx *= cap / size
        fz *= cap / size
    return fx, fz, x, z


@kernel
def load_forces(q, pvec, out):
    """Fill ``out`` (6) with the point forces' generalized force sum J(i, u)^T F (complex q allowed)."""
    J = np.empty((2, N_DOF), dtype=out.dtype)
    for c in range(N_DOF):
        out[c] = 0.0
    for r in range(int(pvec[P_N_LOADS])):
        row = P_LOADS + r * LOAD_SIZE
        point_jacobian(q, int(pvec[row]), pvec[row + 1], J)
        _add_force(J, pvec[row + LOAD_FORCE], pvec[row + LOAD_FORCE + 1], out)


@kernel
def load_stiffness(q, pvec, out, dQ):
    """``out`` (6): the point forces' generalized force at q; ``dQ[a, l]`` = d out_a / dq_l (6x6), by
    complex steps (exact to rounding: nothing is subtracted)."""
    load_forces(q, pvec, out)
    qc = np.empty(N_DOF, dtype=np.complex128)
    Qc = np.empty(N_DOF, dtype=np.complex128)
    for l in range(N_DOF):
        for j in range(N_DOF):
            qc[j] = q[j]
        qc[l] += 1j * _COMPLEX_STEP
        load_forces(qc, pvec, Qc)
        for a in range(N_DOF):
            dQ[a, l] = Qc[a].imag / _COMPLEX_STEP


@kernel
def world_potential(q, pvec):
    """Potential energy [J] of the point forces' constant parts (-F . p) and of the contact springs
    (k_c delta^2 / 2 at each point in contact). A scheduled force's work is an input's, like a torque's
    (`scheduled_load_power`), not a potential."""
    potential = 0.0
    J = np.empty((2, N_DOF))
    for r in range(int(pvec[P_N_LOADS])):
        row = P_LOADS + r * LOAD_SIZE
        x, z = point_jacobian(q, int(pvec[row]), pvec[row + 1], J)
        potential -= pvec[row + LOAD_CONSTANT] * x + pvec[row + LOAD_CONSTANT + 1] * z
    n_obstacles = int(pvec[P_N_OBSTACLES])
    if n_obstacles == 0:
        return potential
    samples = np.empty((3 * (contact_points(pvec) - 1), 4))
    for m in range(_contact_samples(q, pvec, n_obstacles, samples)):
        for o in range(n_obstacles):
            gap, _, _ = _gap(pvec, o, samples[m, 2], samples[m, 3])
            if gap < 0.0:
                potential += 0.5 * pvec[P_CONTACT_STIFFNESS] * gap * gap
    return potential


@kernel
def contact_dissipation(qs, qds, pvec, out):
    """out[n] = q'^T (Q_contact - Q_elastic) [W] at each sample (qs, qds: (n, 6)): the power of the
    contact damping and friction, <= 0 (the elastic part is in `world_potential`)."""
    elastic = pvec.copy()
    elastic[P_CONTACT_DAMPING] = 0.0
    elastic[P_FRICTION] = 0.0
    full = np.empty(N_DOF)
    spring = np.empty(N_DOF)
    summary = np.empty((0, CONTACT_SUMMARY_SIZE))
    for n in range(qs.shape[0]):
        for c in range(N_DOF):
            full[c] = 0.0
            spring[c] = 0.0
        world_contacts(qs[n], qds[n], pvec, full, summary)
        world_contacts(qs[n], qds[n], elastic, spring, summary)
        power = 0.0
        for c in range(N_DOF):
            power += qds[n, c] * (full[c] - spring[c])
        out[n] = power


@kernel
def world_outputs(qs, qds, pvec, out):
    """Per sample (qs, qds: (n, 6)): each point force (F_x, F_z [N]), then each obstacle's contact
    force on the arm (F_x, F_z [N]) and its points in contact; out (n, 2 n_loads + 3 n_obstacles)."""
    n_loads = int(pvec[P_N_LOADS])
    n_obstacles = int(pvec[P_N_OBSTACLES])
    summary = np.empty((n_obstacles, CONTACT_SUMMARY_SIZE))
    scratch = np.empty(N_DOF)
    for n in range(qs.shape[0]):
        for r in range(n_loads):
            out[n, 2 * r] = pvec[P_LOADS + r * LOAD_SIZE + LOAD_FORCE]
            out[n, 2 * r + 1] = pvec[P_LOADS + r * LOAD_SIZE + LOAD_FORCE + 1]
        if n_obstacles == 0:
            continue
        world_contacts(qs[n], qds[n], pvec, scratch, summary)
        for o in range(n_obstacles):
            col = 2 * n_loads + 3 * o
            out[n, col] = summary[o, 0]
            out[n, col + 1] = summary[o, 1]
            out[n, col + 2] = summary[o, 2]


@kernel
def load_forces_at(ts, pvec, table, out):
    """out (n, 2 n_loads): each point force (F_x, F_z) [N] in effect at the times ts [s], its constant
    part plus the schedule table's segments (`inputs.inputs_at`); pvec is not written."""
    p = pvec.copy()
    tau = np.empty(N_DOF)
    for n in range(ts.shape[0]):
        inputs_at(ts[n], table, tau, bool(False), p)
        for r in range(int(p[P_N_LOADS])):
            out[n, 2 * r] = p[P_LOADS + r * LOAD_SIZE + LOAD_FORCE]
            out[n, 2 * r + 1] = p[P_LOADS + r * LOAD_SIZE + LOAD_FORCE + 1]


@kernel
def scheduled_load_power(ts, qs, qds, pvec, table, out):
    """out[n] = sum over the point forces of (F(t_n) - F_const) . v_n [W]: the power of their scheduled
    parts at each sample (ts, qs, qds), which `world_potential` leaves out; pvec is not written."""
    p = pvec.copy()
    tau = np.empty(N_DOF)
    J = np.empty((2, N_DOF))
    for n in range(ts.shape[0]):
        inputs_at(ts[n], table, tau, bool(False), p)
        power = 0.0
        for r in range(int(p[P_N_LOADS])):
            row = P_LOADS + r * LOAD_SIZE
            point_jacobian(qs[n], int(p[row]), p[row + 1], J)
            for c in range(2):
                speed = 0.0
                for j in range(N_DOF):
                    speed += J[c, j] * qds[n, j]
                power += (p[row + LOAD_FORCE + c] - p[row + LOAD_CONSTANT + c]) * speed
        out[n] = power


@kernel
def pull_outputs(qs, pvec, out):
    """Per sample (qs: (n, 6)): the pull's force on the arm (F_x, F_z) [N] (`pull_force`), 0 where no
    pull acts (``pvec[P_PULL] == 0``); out (n, 2)."""
    J = np.empty((2, N_DOF))
    for n in range(qs.shape[0]):
        if pvec[P_PULL] == 0.0:
            out[n, 0] = 0.0
            out[n, 1] = 0.0
        else:
            fx, fz, _, _ = pull_force(qs[n], pvec, J)
            out[n, 0] = fx
            out[n, 1] = fz
