"""`ReachVectorEnv` and `TrackVectorEnv`: N arms stepped in one Numba call over all cores (docs/envs.md).

Autoreset is Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step
after a sub-environment's episode ends (terminated or truncated) ignores its
action and returns the first observation of its next episode, with reward 0
and both flags False. Sub-environment i is the single environment seeded
``seed + i`` (a list of seeds gives each its own), bit for bit: each has the
random generator the single environment would have, drawn from in the same
order, and its arm runs the same kernel.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .batch import ArmBatch, check_actions
from .config import EnvConfig, Task
from .picture import ArmPicture
from .single import RENDER_MODES, check_render_mode, make_spaces

MAX_ENVS = 1_000_000


class ArmVectorEnv(VectorEnv):
    """``num_envs`` arms of one configuration; ``**options`` are `EnvConfig`'s fields (without ``task``).

    ``render_mode="rgb_array"``: `render` returns one image per sub-environment.
    """

    task: Task = "reach"

    def __init__(self, num_envs: int, render_mode: str | None = None, **options):
        if (
            not isinstance(num_envs, (int, np.integer))
            or isinstance(num_envs, bool)
            or not (1 <= num_envs <= MAX_ENVS)
        ):
            raise ValueError(f"num_envs: expected a whole number in [1, {MAX_ENVS}], got {num_envs!r}")
        if render_mode == "human":
            raise ValueError("render_mode: a vector environment renders 'rgb_array' only (or None)")
        self.render_mode = check_render_mode(render_mode)
        self.config = EnvConfig(task=self.task, **options)
        self.num_envs = int(num_envs)
        self.metadata = {
            "autoreset_mode": AutoresetMode.NEXT_STEP,
            "render_modes": [m for m in RENDER_MODES if m != "human"],
            "render_fps": 1.0 / self.config.control_period,
        }
        self.single_observation_space, self.single_action_space = make_spaces(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._batch = ArmBatch(self.config, self.num_envs)
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._picture: ArmPicture | None = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Every sub-environment's first observation; seed s gives sub-environment i the seed s + i."""
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected an int or {self.num_envs} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        for i, rng in enumerate(self._rngs):
            self._batch.restart(i, rng)
        self._batch.advance(None, np.zeros(self.num_envs, dtype=np.bool_))
        self._autoreset[:] = False
        return self._observations(), self._infos()

    def step(self, actions):
        actions = check_actions(actions, self.num_envs)
        restarting = np.flatnonzero(self._autoreset)
        for i in restarting:
            self._batch.restart(int(i), self._rngs[i])
        active = ~self._autoreset
        self._batch.advance(actions, active)
        terminated, truncated = self._batch.ended
        self._autoreset = terminated | truncated
        rewards = self._batch.out[:, 0].copy()
        return self._observations(), rewards, terminated, truncated, self._infos()

    def _observations(self) -> np.ndarray:
        if self.config.obs_noise == 0.0:
            return self._batch.obs.copy()
        return np.stack([self._batch.observation(i, rng) for i, rng in enumerate(self._rngs)])

    def _infos(self) -> dict[str, np.ndarray]:
        """Gymnasium's vector info: each entry an array over sub-environments, with its ``_key`` mask."""
        infos: dict[str, np.ndarray] = {}
        for key, value in self._batch.infos().items():
            infos[key] = value
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=np.bool_)
        return infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode != "rgb_array":
            return None
        if self._picture is None:
            self._picture = ArmPicture(reach=1.2 * float(np.sum(self.config.y0[:3])))
        return tuple(
            self._picture.draw(self._batch.y[i, :6], self._batch.obs[i, 15:17]) for i in range(self.num_envs)
        )


class ReachVectorEnv(ArmVectorEnv):
    """The vector form of ``octarm/Reach-v0``."""

    task: Task = "reach"


class TrackVectorEnv(ArmVectorEnv):
    """The vector form of ``octarm/Track-v0``."""

    task: Task = "track"
