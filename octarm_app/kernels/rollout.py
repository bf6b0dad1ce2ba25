"""Control periods of many arms at once: the kernels behind the learning environments (`octarm_app.envs`).

Each arm holds a torque over one control period (zero-order hold), integrated
by `integrators.rk4_integrate` over a fixed grid of RK4 substeps, the same
steps `octarm_app.sim.simulate` makes with ``method="rk4"`` and a constant
input. `step_arms_parallel` moves every arm of a batch by one period in one
call, its arms spread over Numba's threads; `step_arms` does the same on the
calling thread (one arm: a parallel launch would cost more than the arm). Both
run `arm_step` on each arm, so an environment alone and the same environment
inside a batch compute the same bits (the same code, strict IEEE, `_jit`).

Per arm (row i of each array):

- y (12): the state [q, q'], updated in place;
- steps: control periods done in the episode; the time is steps * period [s];
- target (`TARGET_*` entries): a circle c + r (cos(w t + phi), sin(w t + phi))
  in the x-z plane; r = 0 and w = 0 give a fixed target (Reach);
- obs (`N_OBS_BASE` entries, + 2 with the target's velocity):
  q, q', tip x, z [m], heading [rad], target x, z [m] (, target x', z' [m/s]),
  clipped to [low, high].
The reward is -w_tip |tip - target| - w_effort mean(a^2) (a the clipped
action), minus the penalty when the period ends outside the model's domain
(a section at min_length, a non-finite state, M not positive definite): the
arm then stays at its last valid substep and ``status`` says why.
"""

import math

import numpy as np
from numba import prange

from ._jit import kernel, parallel_kernel
from .arm import tip_pose_kernel
from .integrators import rk4_integrate
from .layout import (
    COL_CHANNEL,
    COL_END,
    COL_KIND,
    COL_START,
    COL_VALUE,
    KIND_CONSTANT,
    N_COLS,
    N_DOF,
    STATUS_OK,
)

TARGET_CX, TARGET_CZ, TARGET_RADIUS, TARGET_RATE, TARGET_PHASE = 0, 1, 2, 3, 4
N_TARGET = 5  # [m, m, m, rad/s, rad]

OBS_Q, OBS_QD, OBS_TIP, OBS_TARGET, OBS_TARGET_RATE = 0, 6, 12, 15, 17
N_OBS_BASE = 17  # q, q', tip (3), target (2); Track adds the target's velocity (2)

W_TIP, W_EFFORT, W_PENALTY = 0, 1, 2  # the weights vector: [1/m], [1], reward units

# What `step_arms` does with each arm (its ``modes`` entry):
ARM_START = 0  # observe it at the start of an episode (steps set to 0; its state and target already set)
ARM_STEP = 1  # move it one control period
ARM_KEEP = 2  # leave it and its outputs alone


@kernel
def target_at(target, t, out):
    """out (4) = target x, z [m] and x', z' [m/s] at time t [s] (module docstring: the circle)."""
    r = target[TARGET_RADIUS]
    w = target[TARGET_RATE]
    angle = w * t + target[TARGET_PHASE]
    c = math.cos(angle)
    s = math.sin(angle)
    out[0] = target[TARGET_CX] + r * c
    out[1] = target[TARGET_CZ] + r * s
    out[2] = -r * w * s
    out[3] = r * w * c


@kernel
def observe_arm(y, t, target, low, high, obs):
    """obs (17 or 19) of the state y at time t [s], clipped to [low, high]; returns the tip error [m]."""
    goal = np.empty(4)
    target_at(target, t, goal)
    x, z, heading = tip_pose_kernel(y[:N_DOF])
    for j in range(12):
        obs[j] = y[j]
    obs[OBS_TIP] = x
    obs[OBS_TIP + 1] = z
    obs[OBS_TIP + 2] = heading
    obs[OBS_TARGET] = goal[0]
    obs[OBS_TARGET + 1] = goal[1]
    if obs.shape[0] > N_OBS_BASE:
        obs[OBS_TARGET_RATE] = goal[2]
        obs[OBS_TARGET_RATE + 1] = goal[3]
    for j in range(obs.shape[0]):
        # y is always a valid (finite) state: a period that fails keeps the last valid substep.
        if obs[j] < low[j]:
            obs[j] = low[j]
        elif obs[j] > high[j]:
            obs[j] = high[j]
    return math.hypot(x - goal[0], z - goal[1])


@kernel
def arm_period(y, action, limits, grid, pvec, table, out_y, out_tau):
    """Hold the torque clip(action, -1, 1) * limits over grid (RK4 substeps); y updated in place.

    table (6, N_COLS), out_y (len(grid), 12) and out_tau (len(grid), 6):
    scratch. Returns (status, mean square of the clipped action, saturated:
    some |action_i| >= 1).
    """
    effort = 0.0
    saturated = False
    for j in range(N_DOF):
        a = min(1.0, max(-1.0, action[j]))
        saturated |= abs(action[j]) >= 1.0
        effort += a * a
        table[j, COL_CHANNEL] = j
        table[j, COL_KIND] = KIND_CONSTANT
        table[j, COL_START] = -math.inf
        table[j, COL_END] = math.inf
        table[j, COL_VALUE] = a * limits[j]
    got, status = rk4_integrate(y, grid, pvec, table, out_y, out_tau)
    for j in range(y.shape[0]):
        y[j] = out_y[got - 1, j]
    return status, effort / N_DOF, saturated


@kernel
def arm_step(
    mode, y, steps, target, action, limits, grid, period, pvec, weights, low, high, obs, out, status_out
):
    """One arm's period (`step_arms`); out (3) receives [reward, tip error [m], saturated]."""
    if mode == ARM_KEEP:
        return
    if mode == ARM_START:
        steps[0] = 0
        out[1] = observe_arm(y, 0.0, target, low, high, obs)
        out[0] = 0.0
        out[2] = 0.0
        status_out[0] = STATUS_OK
        return
    table = np.zeros((N_DOF, N_COLS))
    out_y = np.empty((grid.shape[0], y.shape[0]))
    out_tau = np.empty((grid.shape[0], N_DOF))
    status, effort, saturated = arm_period(y, action, limits, grid, pvec, table, out_y, out_tau)
    steps[0] += 1
    error = observe_arm(y, steps[0] * period, target, low, high, obs)
    reward = -weights[W_TIP] * error - weights[W_EFFORT] * effort
    if status != STATUS_OK:
        reward -= weights[W_PENALTY]
    out[0] = reward
    out[1] = error
    out[2] = 1.0 if saturated else 0.0
    status_out[0] = status


@kernel
def step_arms(
    modes, ys, steps, targets, actions, limits, grid, period, pvec, weights, low, high, obs, out, status
):
    """Every arm of a batch by one control period [s], one after the other.

    modes (n) int64: `ARM_STEP` moves the arm; `ARM_START` only writes its
    observation, the first of an episode (steps set to 0); `ARM_KEEP` skips it.
    ys (n, 12), steps (n) int64, targets (n, N_TARGET), actions (n, 6), obs (n,
    n_obs), out (n, 3): [reward, tip error [m], saturated], status (n) int64
    (`layout.STATUS_*`). limits (6): torque limits [N x3, N m^2 x3]; grid: the
    RK4 substep times of one period, from 0 [s]; weights (3): `W_*`.
    """
    for i in range(ys.shape[0]):
        arm_step(
            modes[i], ys[i], steps[i : i + 1], targets[i], actions[i], limits, grid, period, pvec, weights,
            low, high, obs[i], out[i], status[i : i + 1],
        )  # fmt: skip


@parallel_kernel
def step_arms_parallel(
    modes, ys, steps, targets, actions, limits, grid, period, pvec, weights, low, high, obs, out, status
):
    """`step_arms` with the arms spread over Numba's threads (``numba.set_num_threads``)."""
    for i in prange(ys.shape[0]):
        arm_step(
            modes[i], ys[i], steps[i : i + 1], targets[i], actions[i], limits, grid, period, pvec, weights,
            low, high, obs[i], out[i], status[i : i + 1],
        )  # fmt: skip
