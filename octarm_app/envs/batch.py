"""`ArmBatch`: the state of N arms and one Numba call that moves them all (`kernels.rollout.step_arms`).

The single environment is the batch of one and the vector environment the
batch of N, so both run the same per-arm kernel (`kernels.rollout.arm_step`).
"""

from __future__ import annotations

import numpy as np

from ..kernels import layout, rollout
from .config import N_NOISY, EnvConfig
from .targets import draw_target


def check_actions(actions, n: int) -> np.ndarray:
    """actions as a (n, 6) float64 array of finite numbers, else a ValueError naming the shape or value."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape not in ((n, 6),) + (((6,),) if n == 1 else ()):
        raise ValueError(f"action: expected shape ({n}, 6) or (6,) for one arm, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action: expected finite numbers (clipped to [-1, 1]), got {a.tolist()}")
    return a.reshape(n, 6)


class ArmBatch:
    """N arms of one configuration: states, episode step counts, targets and the last step's results."""

    def __init__(self, config: EnvConfig, n: int):
        self.config = config
        self.n = n
        self.y = np.tile(config.y0, (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.targets = np.zeros((n, rollout.N_TARGET))
        self.obs = np.zeros((n, config.n_obs))
        self.out = np.zeros((n, 3))  # reward, tip error [m], saturated
        self.status = np.zeros(n, dtype=np.int64)
        self._idle = np.zeros((n, 6))

    def restart(self, i: int, rng: np.random.Generator) -> None:
        """Arm i back at the preset's initial state with a new target drawn from rng."""
        self.y[i] = self.config.y0
        self.steps[i] = 0
        self.targets[i] = draw_target(rng, self.config)

    def advance(self, actions: np.ndarray | None, modes: np.ndarray) -> None:
        """Per arm, by ``modes`` (n) (`kernels.rollout.ARM_*`): move it one control period under its row of
        ``actions`` (n, 6), observe it at the start of its episode (its ``restart`` done), or skip it."""
        c = self.config
        low, high = c.obs_bounds
        # One arm runs on the calling thread: a parallel launch costs more than the arm.
        kernel = rollout.step_arms if self.n == 1 else rollout.step_arms_parallel
        kernel(
            modes, self.y, self.steps, self.targets, self._idle if actions is None else actions,
            c.torque_limits, c.grid, c.control_period, c.pvec, c.weights, low, high, self.obs, self.out,
            self.status,
        )  # fmt: skip

    def modes(self, mode: int) -> np.ndarray:
        """Every arm in one mode (`kernels.rollout.ARM_*`)."""
        return np.full(self.n, mode, dtype=np.int64)

    def observation(self, i: int, rng: np.random.Generator) -> np.ndarray:
        """A copy of arm i's observation, with the configured noise drawn from rng (none at 0)."""
        obs = self.obs[i].copy()
        noise = self.config.obs_noise
        if noise > 0.0:
            obs[:N_NOISY] += noise * rng.standard_normal(N_NOISY)
            low, high = self.config.obs_bounds
            np.clip(obs, low, high, out=obs)
        return obs

    @property
    def ended(self) -> tuple[np.ndarray, np.ndarray]:
        """(terminated, truncated) of each arm after the last step."""
        terminated = self.status != layout.STATUS_OK
        truncated = (self.steps >= self.config.max_steps) & ~terminated
        return terminated, truncated

    def infos(self, idx=slice(None)) -> dict[str, np.ndarray]:
        """The info entries: tip error [mm] and the saturation flag."""
        return {"tip_error_mm": 1e3 * self.out[idx, 1], "saturated": self.out[idx, 2] > 0.5}
