"""`ReachEnv` and `TrackEnv`: one arm as a Gymnasium 1.x environment (docs/envs.md).

An environment is an `ArmBatch` of one arm: the same kernel call as each arm
of the vector environment (`vector.py`), so the two agree to the bit.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from ..kernels import layout
from ..kernels.rollout import ARM_START, ARM_STEP, OBS_TARGET
from .batch import ArmBatch, check_actions
from .config import EnvConfig, Task
from .picture import ArmPicture

RENDER_MODES = ("rgb_array", "human")


def make_spaces(config: EnvConfig) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one arm: float64 observations within `obs_bounds`, six
    float32 actions in [-1, 1]."""
    low, high = config.obs_bounds
    observation = spaces.Box(low=low, high=high, dtype=np.float64)
    action = spaces.Box(low=-1.0, high=1.0, shape=(6,), dtype=np.float32)
    return observation, action


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: expected None or one of {RENDER_MODES}, got {render_mode!r}")
    return render_mode


class ArmEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One arm, one episode at a time; ``**options`` are `EnvConfig`'s fields (without ``task``)."""

    task: ClassVar[Task] = "reach"
    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 100}  # noqa: RUF012

    def __init__(self, render_mode: str | None = None, **options):
        self.config = EnvConfig(task=self.task, **options)
        self.render_mode = check_render_mode(render_mode)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.control_period}
        self.observation_space, self.action_space = make_spaces(self.config)
        self._batch = ArmBatch(self.config, 1)
        self._start, self._step = self._batch.modes(ARM_START), self._batch.modes(ARM_STEP)
        self._picture: ArmPicture | None = None
        self._view = None
        self._wall_start = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._batch.restart(0, self.np_random)
        self._batch.advance(None, self._start)
        self._wall_start = time.perf_counter()
        if self.render_mode == "human":
            self._show()
        return self._batch.observation(0, self.np_random), self._info()

    def step(self, action):
        self._batch.advance(check_actions(action, 1), self._step)
        obs = self._batch.observation(0, self.np_random)
        if self.render_mode == "human":
            self._show()
        # The scalar form of `ArmBatch.ended` (this runs once per step: no temporary arrays).
        terminated = int(self._batch.status[0]) != layout.STATUS_OK
        truncated = not terminated and int(self._batch.steps[0]) >= self.config.max_steps
        return obs, float(self._batch.out[0, 0]), terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        """`ArmBatch.infos` of the arm, as Python numbers; ``status`` when the episode terminated."""
        out = self._batch.out[0]
        info: dict[str, Any] = {"tip_error_mm": float(1e3 * out[1]), "saturated": bool(out[2] > 0.5)}
        status = int(self._batch.status[0])
        if status != layout.STATUS_OK:
            info["status"] = status  # `octarm_app.kernels.layout.STATUS_*`: why the episode ended
        return info

    @property
    def state(self) -> np.ndarray:
        """A copy of the arm's exact state [q, q'] (no noise)."""
        return self._batch.y[0].copy()

    @property
    def target(self) -> np.ndarray:
        """The target's (x, z) [m] now."""
        return self._batch.obs[0, OBS_TARGET : OBS_TARGET + 2].copy()

    def render(self):
        if self.render_mode == "rgb_array":
            if self._picture is None:
                self._picture = ArmPicture(reach=1.2 * float(np.sum(self.config.y0[:3])))
            return self._picture.draw(self._batch.y[0, :6], self.target)
        if self.render_mode == "human":
            self._show()
        return None

    def _show(self) -> None:
        """Draw the arm in the browser, keeping the episode at real time (one control period a step)."""
        if self._view is None:
            # deferred: viser (the app layer) loads only when an episode is shown in a browser
            from ..app.episode_view import EpisodeView

            self._view = EpisodeView(self._batch.y[0, :6], self.config.arm.params.radius)
            print(f"octarm episode viewer: {self._view.url}")
        self._view.draw(self._batch.y[0, :6], self.target)
        ahead = self._batch.steps[0] * self.config.control_period - (time.perf_counter() - self._wall_start)
        if ahead > 0:
            time.sleep(ahead)

    def close(self):
        if self._view is not None:
            self._view.close()
            self._view = None
        super().close()


class ReachEnv(ArmEnv):
    """``octarm/Reach-v0``: bring the tip to a fixed target drawn each episode."""

    task: ClassVar[Task] = "reach"


class TrackEnv(ArmEnv):
    """``octarm/Track-v0``: keep the tip on a target running round a circle; the observation adds its
    velocity."""

    task: ClassVar[Task] = "track"
