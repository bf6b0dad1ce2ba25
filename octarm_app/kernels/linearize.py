"""Exact partial derivatives of the model's terms M(q), h(q, q') = V(q, q') q' and G(q).

The derivatives are complex steps through `arm.arm_terms` (which accepts
complex128 ``q`` and ``q'``): perturbing one coordinate by i * COMPLEX_STEP
gives the derivative of every term as the imaginary part over the step,
exact to rounding because nothing is subtracted (docs/analysis.md,
Linearization). `core.linearization` builds the state-space matrices from them.
"""

import numpy as np

from ._jit import kernel
from .arm import COMPLEX_STEP, arm_terms
from .layout import N_DOF


@kernel
def terms_jacobians(q, qd, pvec, M, h, G, dM, dh_dq, dh_dqd, dG_dq):
    """M, h, G at (q, q') and their partial derivatives.

    Fills ``M`` (6x6), ``h`` (6), ``G`` (6) as `arm.arm_terms` does, and
    ``dM[l] = dM/dq_l`` (6x6x6), ``dh_dq[a, l] = dh_a/dq_l``,
    ``dh_dqd[a, l] = dh_a/dq'_l`` and ``dG_dq[a, l] = dG_a/dq_l`` (each 6x6).
    Twelve complex evaluations of `arm.arm_terms`: six along q, six along q'.
    """
    arm_terms(q, qd, pvec, M, h, G)
    qc = np.empty(N_DOF, dtype=np.complex128)
    qdc = np.empty(N_DOF, dtype=np.complex128)
    Mc = np.empty((N_DOF, N_DOF), dtype=np.complex128)
    hc = np.empty(N_DOF, dtype=np.complex128)
    Gc = np.empty(N_DOF, dtype=np.complex128)
    for along_rate in range(2):
        for l in range(N_DOF):
            for j in range(N_DOF):
                qc[j] = q[j]
                qdc[j] = qd[j]
            if along_rate:
                qdc[l] += 1j * COMPLEX_STEP
            else:
                qc[l] += 1j * COMPLEX_STEP
            arm_terms(qc, qdc, pvec, Mc, hc, Gc)
            for a in range(N_DOF):
                if along_rate:
                    dh_dqd[a, l] = hc[a].imag / COMPLEX_STEP
                else:
                    dh_dq[a, l] = hc[a].imag / COMPLEX_STEP
                    dG_dq[a, l] = Gc[a].imag / COMPLEX_STEP
                    for b in range(N_DOF):
                        dM[l, a, b] = Mc[a, b].imag / COMPLEX_STEP
