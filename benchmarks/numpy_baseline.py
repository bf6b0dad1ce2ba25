"""A straightforward vectorised NumPy implementation of the arm's right-hand side.

This is the baseline of `bench_dynamics.py`: the same model as
`octarm_app.forward_dynamics` (MODEL.md), written the way one would write it
in plain NumPy without Numba, and independent of the kernels' code:

- positions p(i, u) and headings phi(i, u) at the Gauss-Legendre nodes of all
  three sections in one vectorised call, with S(a) = sinc(a / pi) and
  C(a) = (a / 2) sinc(a / (2 pi))^2 (entire, so k = 0 needs no branch);
- the Jacobians Jp, Jphi by complex-step differentiation of those positions
  (six perturbed copies of q in one batch: exact to rounding);
- the bias acceleration J' q' (the point's acceleration at q'' = 0) by a
  4th-order central difference of the complex-step velocity J q' along q';
- M = sum_i m_i sum_n w_n (Jp^T Jp + r^2/4 Jphi^T Jphi) by einsum, the bias
  h = sum_i m_i sum_n w_n (Jp^T a_p + r^2/4 Jphi^T a_phi) plus the mass-rate
  terms of the "uniform" distribution, gravity, springs and damping;
- q'' by np.linalg.solve.

All ten position evaluations (6 for J, 4 for J' q') are one batched call, so
the cost is a few dozen NumPy operations on arrays of ~600 entries: the time
is NumPy's per-operation overhead, which is what a vectorised NumPy version
of a small model pays.
"""

from __future__ import annotations

import numpy as np

N_NODES = 10  # the same quadrature as the kernels (MODEL.md: ~10 nodes per section)
COMPLEX_STEP = 1e-30
FD_STEP = 1e-3  # relative size of the finite-difference step along q'


class NumpyArm:
    """The right-hand side of M q'' + V q' + D q' + K (q - q0) + G = tau, in NumPy.

    Built from an `octarm_app.ArmParams` through its public fields only.
    """

    def __init__(self, params, n_nodes: int = N_NODES):
        x, w = np.polynomial.legendre.leggauss(n_nodes)
        self.u = 0.5 * (x + 1.0)
        self.w = 0.5 * w
        self.uniform = params.mass_distribution == "uniform"
        self.mass = float(params.mass)
        self.fixed_masses = None if self.uniform else np.array(params.masses, dtype=float)
        self.r2q = 0.25 * float(params.radius) ** 2
        self.g = np.array(params.gravity, dtype=float)
        self.K = np.array(params.stiffness, dtype=float)
        self.D = np.array(params.damping, dtype=float)
        self.q_rest = np.array(params.rest_pose, dtype=float)
        self._cs_dirs = 1j * COMPLEX_STEP * np.eye(6)
        self._fd_shifts = np.array([1.0, -1.0, 2.0, -2.0])

    def points(self, q):
        """Positions (..., 3, n, 2) and headings (..., 3, n) for q of shape (..., 6), real or complex."""
        d = q[..., :3]
        k = q[..., 3:]
        theta = k * d
        phi0 = np.cumsum(theta, axis=-1) - theta  # heading at each section's start
        a = self.u * theta[..., None]  # (..., 3, n)
        S = np.sinc(a / np.pi)
        C = 0.5 * a * np.sinc(a / (2.0 * np.pi)) ** 2
        St = np.sinc(theta / np.pi)  # u = 1: the section's tip
        Ct = 0.5 * theta * np.sinc(theta / (2.0 * np.pi)) ** 2
        c0 = np.cos(phi0)
        s0 = np.sin(phi0)
        tip_x = d * (c0 * St - s0 * Ct)
        tip_z = d * (s0 * St + c0 * Ct)
        start_x = np.cumsum(tip_x, axis=-1) - tip_x
        start_z = np.cumsum(tip_z, axis=-1) - tip_z
        du = d[..., None] * self.u
        px = start_x[..., None] + du * (c0[..., None] * S - s0[..., None] * C)
        pz = start_z[..., None] + du * (s0[..., None] * S + c0[..., None] * C)
        return np.stack([px, pz], axis=-1), phi0[..., None] + a

    def terms(self, q, qd):
        """(M, h, G): mass matrix, bias V q' and gravity force at (q, q')."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        # Step along q' small against each coordinate's own scale: d_i for lengths,
        # 1 / d_i for curvatures (the bending angle k_i d_i moves by at most FD_STEP).
        scale = np.concatenate([q[:3], 1.0 / q[:3]])
        rate = np.max(np.abs(qd) / scale)
        eps = FD_STEP / rate if rate > 0 else 0.0
        # Batch: 6 complex-step directions e_j, then 4 shifted states q + s eps q' with direction q'.
        base = np.concatenate([np.broadcast_to(q, (6, 6)), q + np.outer(self._fd_shifts * eps, qd)])
        dirs = np.concatenate([self._cs_dirs, np.broadcast_to(1j * COMPLEX_STEP * qd, (4, 6))])
        p, phi = self.points(base + dirs)
        dp = p.imag / COMPLEX_STEP
        dphi = phi.imag / COMPLEX_STEP
        Jp = np.moveaxis(dp[:6], 0, -1)  # (3, n, 2, 6)
        Jf = np.moveaxis(dphi[:6], 0, -1)  # (3, n, 6)
        if eps > 0:  # d/dt (J q') at q'' = 0, 4th-order central difference along q'
            acc_p = (8.0 * (dp[6] - dp[7]) - (dp[8] - dp[9])) / (12.0 * eps)
            acc_f = (8.0 * (dphi[6] - dphi[7]) - (dphi[8] - dphi[9])) / (12.0 * eps)
        else:
            acc_p = np.zeros_like(dp[6])
            acc_f = np.zeros_like(dphi[6])
        w = self.w
        r2q = self.r2q
        M_unit = np.einsum("n,inca,incb->iab", w, Jp, Jp) + r2q * np.einsum("n,ina,inb->iab", w, Jf, Jf)
        h_unit = np.einsum("n,inca,inc->ia", w, Jp, acc_p) + r2q * np.einsum("n,ina,in->ia", w, Jf, acc_f)
        pos = p[0].real  # (3, n, 2)
        grav_unit = np.einsum("n,inc,c->i", w, pos, self.g)  # int g . p du per section
        dgrav_unit = np.einsum("n,inca,c->ia", w, Jp, self.g)
        if self.uniform:
            d = q[:3]
            length = d.sum()
            m = self.mass * d / length
            dm = np.zeros((3, 6))  # dm_i / dq_j
            dm[:, :3] = self.mass * (np.eye(3) / length - d[:, None] / length**2)
            m_dot = dm @ qd
            kin_unit = np.einsum("a,iab,b->i", qd, M_unit, qd)
            h = m @ h_unit + np.einsum("i,iab,b->a", m_dot, M_unit, qd) - 0.5 * kin_unit @ dm
            G = -(m @ dgrav_unit + grav_unit @ dm)
        else:
            m = self.fixed_masses
            h = m @ h_unit
            G = -(m @ dgrav_unit)
        M = np.einsum("i,iab->ab", m, M_unit)
        return M, h, G

    def forward_dynamics(self, q, qd, tau):
        """q'' (6)."""
        M, h, G = self.terms(q, qd)
        rhs = np.asarray(tau, dtype=float) - h - self.D * qd - self.K * (np.asarray(q) - self.q_rest) - G
        return np.linalg.solve(M, rhs)
