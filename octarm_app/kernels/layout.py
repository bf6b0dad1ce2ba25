"""Every layout the package shares, declared once: state, parameter vector, tables, columns, methods.

- The state q = [d1, d2, d3, k1, k2, k3] and y = [q, q'] (`STATE_NAMES`).
- The flat parameter vector every kernel takes: the Python side
  (`octarm_app.core.params.ArmParams.to_vector`) packs the physical parameters
  into one float64 array so that the Numba kernels, and the integrator loops
  that call them, need a single argument for "the arm".
- The input schedule table the integrators read (`octarm_app.core.schedule`).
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
# The arm's world (docs/world.md): a tip payload, point forces, obstacles and their contact model.
P_PAYLOAD = 27  # tip point mass m_p [kg]
P_N_LOADS = 28  # point forces in use (0 .. MAX_LOADS)
P_LOADS = 29  # MAX_LOADS rows of LOAD_SIZE: section (0-based, as a float), u in [0, 1], force, constant part
MAX_LOADS = 4
LOAD_FORCE = 2  # offset in a load row: (F_x, F_z) [N] in effect (what the kernels apply)
LOAD_CONSTANT = 4  # offset in a load row: (F_x, F_z) [N], its constant part (`kernels.inputs.inputs_at`)
LOAD_SIZE = 6
P_N_OBSTACLES = P_LOADS + MAX_LOADS * LOAD_SIZE  # obstacles in use (0 .. MAX_OBSTACLES)
P_OBSTACLES = P_N_OBSTACLES + 1  # MAX_OBSTACLES rows of OBSTACLE_SIZE (OBSTACLE_* below)
MAX_OBSTACLES = 8
OBSTACLE_SIZE = 5
P_CONTACT_STIFFNESS = P_OBSTACLES + MAX_OBSTACLES * OBSTACLE_SIZE  # penalty stiffness k_c [N/m]
P_CONTACT_DAMPING = P_CONTACT_STIFFNESS + 1  # Hunt-Crossley damping c [s/m]: f_n = k_c delta (1 + c delta')
P_FRICTION = P_CONTACT_STIFFNESS + 2  # Coulomb coefficient mu
P_SLIP_VELOCITY = P_CONTACT_STIFFNESS + 3  # friction regularization v_s [m/s]: mu f_n tanh(v_t / v_s)
P_CONTACT_POINTS = P_CONTACT_STIFFNESS + 4  # contact sample points per section (a whole number >= 2)
# A pull (the live app's grab): a spring from the material point (section, u) to an anchor.
P_PULL = P_CONTACT_STIFFNESS + 5  # 1.0 while a pull acts, else 0.0
P_PULL_SECTION = P_PULL + 1  # section, 0-based, as a float
P_PULL_U = P_PULL + 2  # u in [0, 1]
P_PULL_ANCHOR = P_PULL + 3  # 2 entries: the anchor (x, z) [m]
P_PULL_STIFFNESS = P_PULL + 5  # the spring [N/m]
P_PULL_MAX_FORCE = P_PULL + 6  # |F| is capped at this [N]
P_SIZE = P_PULL + 7
# An obstacle row: its kind, then 4 numbers.
OBSTACLE_PLANE = 1.0  # a half-plane: point (x, z) [m], unit normal (n_x, n_z) towards the free side
OBSTACLE_DISC = 2.0  # a disc: centre (x, z) [m], radius [m], 0
# Per obstacle, what `kernels.world.world_contacts` reports of its contact with the arm.
CONTACT_SUMMARY = ("force_x", "force_z", "points", "normal_sum", "normal_x", "normal_z")
CONTACT_SUMMARY_SIZE = len(CONTACT_SUMMARY)  # normal_sum: sum of f_n [N]; normal_x, _z: sum of f_n x, f_n z

# Integrator status codes (returned by the integrator kernels).
STATUS_OK = 0
STATUS_NONFINITE = 1  # the state or its derivative stopped being finite
STATUS_MIN_LENGTH = 2  # a section length reached the minimum length
STATUS_STEP_COLLAPSE = 3  # the adaptive step size fell below its minimum
STATUS_NOT_SPD = 4  # the mass matrix lost positive definiteness
STATUS_STEP_BUDGET = 5  # the adaptive integrator used its step budget (max_steps) before the end


# Integration methods of `octarm_app.sim.simulate` (and of preset files' run.method).
Method = Literal["rk4", "adaptive", "implicit", "scipy"]
METHODS: tuple[str, ...] = get_args(Method)

# Input schedule table (`octarm_app.core.schedule.Schedule.table`): one row per segment.
COL_CHANNEL, COL_KIND, COL_START, COL_END = 0, 1, 2, 3
COL_VALUE, COL_END_VALUE, COL_AMPLITUDE, COL_FREQUENCY, COL_PHASE, COL_RISE = 4, 5, 6, 7, 8, 9
N_COLS = 10
LOAD_CHANNEL = N_DOF  # channel LOAD_CHANNEL + 2 r + c of a row drives component c (x, z) of point force r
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


# Controllers (`octarm_app.core.control`, `kernels.control`): the law, and its flat parameter vector.
CTRL_NONE, CTRL_JOINT_PD, CTRL_COMPUTED_TORQUE, CTRL_TIP_IMPEDANCE = 0, 1, 2, 3
TARGET_JOINT, TARGET_POINT, TARGET_CIRCLE = 0, 1, 2  # what the reference follows
C_KIND = 0  # CTRL_*
C_TARGET_KIND = 1  # TARGET_*
C_TARGET = 2  # 2 entries: tip target x, z [m] (a point, or a circle's centre)
C_RADIUS = 4  # circle radius [m]
C_PERIOD = 5  # circle period [s] (counter-clockwise in x-z)
C_PHASE = 6  # circle's angle at t = 0 [rad]
C_Q_TARGET = 7  # 6 entries: joint-space set point [m, 1/m]
C_POSTURE = 13  # 6 entries: the posture the redundancy relaxes to [m, 1/m]
C_SCALE = 19  # 6 entries: q = scale * x, x dimensionless (the reference's metric) [m, 1/m]
C_M_POSTURE = 25  # 36 entries, row-major: M at the posture; joint PD: Kp = omega^2 M, Kd = 2 zeta omega M
C_OMEGA = 61  # closed-loop bandwidth [rad/s]
C_ZETA = 62  # damping ratio
C_TAU_LIMIT = 63  # 6 entries: |tau_i| <= limit_i [N, N m^2]
C_LENGTH_MIN = 69  # the reference keeps lengths in [min, max] [m]
C_LENGTH_MAX = 70
C_CURVATURE_MAX = 71  # and |k_i| <= max [1/m]
C_REF_OMEGA = 72  # bandwidth of the reference's tip following the target [rad/s]
C_NULL_OMEGA = 73  # bandwidth of the reference's redundancy relaxing to the posture [rad/s]
C_REF_ACCEL = 74  # largest acceleration the reference's tip is asked for [m/s^2]
C_DLS = 75  # damping of the least-squares inverse [m]
C_REACH_TOL = 76  # target farther than this from the tip, and no progress: out of reach [m]
C_ANTIWINDUP = 77  # time constant with which a saturated loop pulls the reference onto the arm [s]
C_SIZE = 78
# Controller state, carried from one control step to the next (zero-order hold at each sample).
S_READY = 0  # 0 until the first step initialises the reference
S_T = 1  # time of the last step [s]
S_QR = 2  # 6 entries: reference q_r
S_QRD = 8  # 6 entries: q_r'
S_QRDD = 14  # 6 entries: q_r''
S_T_SAT = 20  # time of the last anti-windup update [s]
S_SIZE = 21
# Per control step: what a controlled run records beside the sample (`CONTROL_COLUMNS`).
CONTROL_COLUMNS = (
    ("target_x", "target_z")
    + tuple(f"ref_{s}" for s in STATE_NAMES)
    + ("tip_error", "saturated", "out_of_reach")
)
CONTROL_UNITS = ("m", "m") + STATE_UNITS + ("m", "1", "1")
N_CONTROL_COLUMNS = len(CONTROL_COLUMNS)
K_TARGET = slice(0, 2)
K_REF = slice(2, 8)
K_TIP_ERROR = 8
K_SATURATED = 9
K_OUT_OF_REACH = 10
