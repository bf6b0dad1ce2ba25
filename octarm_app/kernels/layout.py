"""Every layout the package shares, declared once: state, parameter vector, tables, columns, methods.

- The state q = [d1, d2, d3, k1, k2, k3] and y = [q, q'] (`STATE_NAMES`).
- The flat parameter vector every kernel takes: the Python side
  (`octarm_app.params.ArmParams.to_vector`) packs the physical parameters
  into one float64 array so that the Numba kernels, and the integrator loops
  that call them, need a single argument for "the arm".
- The input schedule table the integrators read (`octarm_app.schedule`).
- The columns of a recorded sample: the live recorder's rows, the trajectory
  CSV and its sidecar use the same names, units and order.
- The integrator status codes and the names of the integration methods.
"""

from typing import Literal, get_args

import numpy as np

N_SECTIONS = 3
N_DOF = 6  # q = [d1, d2, d3, k1, k2, k3]
N_STATE = 2 * N_DOF  # y = [q, q']
STATE_NAMES = ("d1", "d2", "d3", "k1", "k2", "k3")
STATE_UNITS = ("m", "m", "m", "1/m", "1/m", "1/m")
CHANNEL_NAMES = ("tau1", "tau2", "tau3", "tau4", "tau5", "tau6")
CHANNEL_UNITS = ("N", "N", "N", "N m^2", "N m^2", "N m^2")  # forces on lengths, moments on curvatures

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


# Integration methods of `octarm_app.simulate` (and of preset files' run.method).
Method = Literal["rk4", "adaptive", "scipy"]
METHODS: tuple[str, ...] = get_args(Method)

# Input schedule table (`octarm_app.schedule.Schedule.table`): one row per segment.
COL_CHANNEL, COL_KIND, COL_START, COL_END = 0, 1, 2, 3
COL_VALUE, COL_END_VALUE, COL_AMPLITUDE, COL_FREQUENCY, COL_PHASE, COL_RISE = 4, 5, 6, 7, 8, 9
N_COLS = 10
KIND_CONSTANT, KIND_RAMP, KIND_SINE, KIND_SMOOTH_PULSE = 0, 1, 2, 3

# A recorded sample: t, q (6), q' (6), tau (6), tip x, tip z, tip heading, kinetic, potential energy.
SAMPLE_COLUMNS = (
    ("t",)
    + STATE_NAMES
    + tuple(f"{s}_dot" for s in STATE_NAMES)
    + CHANNEL_NAMES
    + ("tip_x", "tip_z", "tip_angle", "kinetic_energy", "potential_energy")
)
SAMPLE_UNITS = (
    ("s",)
    + STATE_UNITS
    + ("m/s", "m/s", "m/s", "1/(m s)", "1/(m s)", "1/(m s)")
    + CHANNEL_UNITS
    + ("m", "m", "rad", "J", "J")
)
SAMPLE_T = 0
SAMPLE_Q = slice(1, 7)
SAMPLE_QD = slice(7, 13)
SAMPLE_TAU = slice(13, 19)
SAMPLE_OUTPUTS = slice(19, 24)  # what `kernels.arm.trajectory_outputs_kernel` computes
N_SAMPLE_COLUMNS = len(SAMPLE_COLUMNS)


def empty_param_vector() -> np.ndarray:
    return np.zeros(P_SIZE)
