"""Numba kernels of one section's geometry: the arc functions and a material point of a section.

MODEL.md, Geometry: a material point at u in [0, 1] of section i sits at
    p(i, u) = P_i + R(phi_i) w_i(u),   w_i(u) = d_i u [S(u theta_i), C(u theta_i)],
with S(a) = sin(a)/a and C(a) = (1 - cos a)/a written through the entire functions
E_n(a) = int_0^1 t^n exp(i t a) dt, so that a straight section (k = 0) is an ordinary point.
Everything here accepts complex arguments too (the complex-step derivatives of `arm`).
"""

import math

import numpy as np

from ._jit import kernel

# Below this |a| the arc integrals E_n(a) use their Taylor series; above, the
# closed forms, whose cancellation error at |a| = 0.5 is ~1e-15 relative.
SERIES_RADIUS = 0.5
_N_TERMS = 8  # series error below 1e-19 for |a| < 0.5


def _series_coefficients():
    """Taylor coefficients of E_n(a) = int_0^1 t^n exp(i t a) dt, n = 0, 1, 2.

    E_n(a) = sum_m (i a)^m / (m! (m + n + 1)); even m give the real part (in a^2),
    odd m the imaginary part (a times a series in a^2).
    """
    re = np.zeros((3, _N_TERMS))
    im = np.zeros((3, _N_TERMS))
    for n in range(3):
        for j in range(_N_TERMS):
            sign = -1.0 if j % 2 else 1.0
            re[n, j] = sign / (math.factorial(2 * j) * (2 * j + n + 1))
            im[n, j] = sign / (math.factorial(2 * j + 1) * (2 * j + n + 2))
    return re, im


SERIES_RE, SERIES_IM = _series_coefficients()


@kernel
def _horner(coeffs, x2):
    # coeffs: one row of SERIES_RE / SERIES_IM (a row, not a row index: an index Numba sees as a
    # literal would compile a copy of this function per row)
    acc = coeffs[_N_TERMS - 1] * x2
    for j in range(_N_TERMS - 2, 0, -1):
        acc = (acc + coeffs[j]) * x2
    return acc + coeffs[0]


@kernel
def arc_functions(a):
    """cos a, sin a and the arc integrals S, C, S', C', S'', C'' at angle ``a``.

    S + iC = E_0, C' - iS' = E_1 and -(S'' + iC'') = E_2, with
    E_n(a) = int_0^1 t^n exp(i t a) dt. Entire functions: series near a = 0,
    closed forms (E_n = (exp(ia) - n E_(n-1)) / (ia)) elsewhere, so a = 0 is
    an ordinary point (MODEL.md, Geometry).
    """
    return arc_functions_cs(a, np.cos(a), np.sin(a))


@kernel
def arc_functions_cs(a, c, s):
    """`arc_functions` with c = cos(a) and s = sin(a) already known."""
    if abs(a) < SERIES_RADIUS:
        a2 = a * a
        e0r = _horner(SERIES_RE[0], a2)
        e0i = a * _horner(SERIES_IM[0], a2)
        e1r = _horner(SERIES_RE[1], a2)
        e1i = a * _horner(SERIES_IM[1], a2)
        e2r = _horner(SERIES_RE[2], a2)
        e2i = a * _horner(SERIES_IM[2], a2)
    else:
        e0r = s / a
        e0i = (1.0 - c) / a
        e1r = (s - e0i) / a
        e1i = (e0r - c) / a
        e2r = (s - 2.0 * e1i) / a
        e2i = (2.0 * e1r - c) / a
    return c, s, e0r, e0i, -e1i, e1r, -e2r, -e2i


@kernel
def _local_point(u, d, k, dd, kd, c, s):
    """Position and time derivatives of w_i(u) in the section's start frame.

    c, s: cos and sin of u k d. Returns (w, dw/dd, dw/dk, w', w'' at q'' = 0),
    each 2-vector as two scalars (x, z).
    """
    _, _, S, C, Sp, Cp, Spp, Cpp = arc_functions_cs(u * k * d, c, s)
    u2d2 = u * u * d * d
    wx = d * u * S
    wz = d * u * C
    wdx = u * c  # dw/dd: tangent scaled by u
    wdz = u * s
    wkx = u2d2 * Sp  # dw/dk
    wkz = u2d2 * Cp
    wdotx = wdx * dd + wkx * kd
    wdotz = wdz * dd + wkz * kd
    # w'' = w_dd dd^2 + 2 w_dk dd kd + w_kk kd^2, with w_dd = u^2 k perp(e),
    # w_dk = u^2 d perp(e), w_kk = u^3 d^3 [S'', C''].
    tang = u * u * (k * dd * dd + 2.0 * d * dd * kd)
    curv = u2d2 * u * d * kd * kd
    waccx = -tang * s + curv * Spp
    waccz = tang * c + curv * Cpp
    return wx, wz, wdx, wdz, wkx, wkz, wdotx, wdotz, waccx, waccz


@kernel
def _section_point(px, pz, phi, d, k, u):
    """(x, z) of the point at fraction u of a section that starts at (px, pz) with heading phi."""
    _, _, S, C, _, _, _, _ = arc_functions(u * k * d)
    c = math.cos(phi)
    s = math.sin(phi)
    return px + d * u * (c * S - s * C), pz + d * u * (s * S + c * C)
