"""Numba kernels of the tip's differential kinematics: J(q) and J'(q) q'.

The tip pose is p(q) = (x, z, heading) of `arm.tip_pose_kernel`:
    P_(i+1) = P_i + R(phi_i) w_i,   w_i = d_i [S(theta_i), C(theta_i)],   theta_i = k_i d_i,
    heading = phi_4 = theta_1 + theta_2 + theta_3   (MODEL.md, Geometry).
Differentiating term by term (docs/control.md, "Kinematics"):
    dp/dd_i = R(phi_i) [cos theta_i, sin theta_i] + k_i perp(p - P_(i+1)),
    dp/dk_i = R(phi_i) d_i^2 [S'(theta_i), C'(theta_i)] + d_i perp(p - P_(i+1)),
    d heading/dd_i = k_i,   d heading/dk_i = d_i,
with perp(x, z) = (-z, x): the lever of a rotation of everything beyond section i.
S', C' come from `geometry.arc_functions`, series near theta = 0, so the straight arm
is an ordinary point: no division by k anywhere.
"""

import math

import numpy as np

from ._jit import kernel
from .geometry import _local_point, arc_functions


@kernel
def tip_jacobian(q, J):
    """Fill J (3, 6) with d(x, z, heading)/dq at q; returns the tip (x [m], z [m], heading [rad])."""
    ends = np.empty((3, 2))
    px = 0.0
    pz = 0.0
    phi = 0.0
    for i in range(3):
        d = q[i]
        k = q[3 + i]
        c, s, S, C, Sp, Cp, _, _ = arc_functions(k * d)
        cf = math.cos(phi)
        sf = math.sin(phi)
        dkx = d * d * Sp
        dkz = d * d * Cp
        J[0, i] = cf * c - sf * s
        J[1, i] = sf * c + cf * s
        J[0, 3 + i] = cf * dkx - sf * dkz
        J[1, 3 + i] = sf * dkx + cf * dkz
        J[2, i] = k
        J[2, 3 + i] = d
        wx = d * S
        wz = d * C
        px += cf * wx - sf * wz
        pz += sf * wx + cf * wz
        ends[i, 0] = px
        ends[i, 1] = pz
        phi += k * d
    for i in range(3):
        rx = px - ends[i, 0]
        rz = pz - ends[i, 1]
        J[0, i] -= q[3 + i] * rz
        J[1, i] += q[3 + i] * rx
        J[0, 3 + i] -= q[i] * rz
        J[1, 3 + i] += q[i] * rx
    return px, pz, phi


@kernel
def tip_bias_acceleration(q, qd, out):
    """Fill out (3) with J'(q, q') q': the tip's acceleration (x'', z'', heading'') when q'' = 0.

    Each section's chord v_i = R(phi_i) w_i has, at q'' = 0,
        v_i'' = R(phi_i) [w_i'' + 2 phi_i' perp(w_i') + phi_i'' perp(w_i) - phi_i'^2 w_i],
    with w_i', w_i'' from `geometry._local_point` at u = 1, phi_i' = sum_(m<i) (k_m' d_m + k_m d_m')
    and phi_i'' = sum_(m<i) 2 k_m' d_m' (the q''-free part).
    """
    phi = 0.0
    phid = 0.0
    phidd = 0.0
    ax = 0.0
    az = 0.0
    for i in range(3):
        d = q[i]
        k = q[3 + i]
        dd = qd[i]
        kd = qd[3 + i]
        th = k * d
        wx, wz, _, _, _, _, vx, vz, accx, accz = _local_point(1.0, d, k, dd, kd, math.cos(th), math.sin(th))
        bx = accx + 2.0 * phid * (-vz) + phidd * (-wz) - phid * phid * wx
        bz = accz + 2.0 * phid * vx + phidd * wx - phid * phid * wz
        cf = math.cos(phi)
        sf = math.sin(phi)
        ax += cf * bx - sf * bz
        az += sf * bx + cf * bz
        phi += th
        phid += kd * d + k * dd
        phidd += 2.0 * kd * dd
    out[0] = ax
    out[1] = az
    out[2] = phidd
