"""Layout of the flat parameter vector that every kernel takes.

The Python side (`octarm_app.params.ArmParams.to_vector`) packs the physical
parameters into one float64 array so that the Numba kernels, and the
integrator loops that call them, need a single argument for "the arm".
"""

import numpy as np

N_SECTIONS = 3
N_DOF = 6  # q = [d1, d2, d3, k1, k2, k3]

P_UNIFORM = 0  # 1.0: mass m d_i / d (paper's Property 3); 0.0: fixed per-section masses
P_MASS = 1  # total mass m [kg]
P_SECTION_MASS = 2  # 3 entries: m_1..m_3 [kg] (used when P_UNIFORM == 0)
P_RADIUS = 5  # cross-section radius r [m]
P_GRAVITY = 6  # 2 entries: g_x, g_z [m/s^2]
P_STIFFNESS = 8  # 6 entries: diagonal of K [N/m for d_i, N m^3 for k_i]
P_REST = 14  # 6 entries: rest pose q0 of the springs [m, 1/m]
P_DAMPING = 20  # 6 entries: diagonal of D [N s/m for d_i, N m^3 s for k_i]
P_MIN_LENGTH = 26  # smallest admissible section length [m]
P_SIZE = 27

# Integrator status codes (returned by the integrator kernels).
STATUS_OK = 0
STATUS_NONFINITE = 1  # the state or its derivative stopped being finite
STATUS_MIN_LENGTH = 2  # a section length reached the minimum length
STATUS_STEP_COLLAPSE = 3  # the adaptive step size fell below its minimum
STATUS_NOT_SPD = 4  # the mass matrix lost positive definiteness
STATUS_STEP_BUDGET = 5  # the adaptive integrator used its step budget (max_steps) before the end


def empty_param_vector() -> np.ndarray:
    return np.zeros(P_SIZE)
