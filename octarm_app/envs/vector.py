"""`ReachVectorEnv` and `TrackVectorEnv`: N arms stepped in one Numba call over all cores (docs/envs.md).

Autoreset is Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: the step
after a sub-environment's episode ends (terminated or truncated) ignores its
action and returns the first observation of its next episode, with reward 0
and both flags False. ``autoreset_mode="SameStep"`` (``AutoresetMode.SAME_STEP``,
what stable-baselines3 expects) instead restarts it within the step that ends
it: that step returns the new episode's first observation, and the last one in
``info["final_obs"]`` (with ``info["final_info"]``), as `SyncVectorEnv` does.
Sub-environment i is the single environment seeded ``seed + i`` (a list of
seeds gives each its own), bit for bit: each has the random generator the
single environment would have, drawn from in the same order, and its arm runs
the same kernel.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..kernels import rollout
from .batch import ArmBatch, check_actions
from .config import EnvConfig, Task
from .picture import ArmPicture
from .single import RENDER_MODES, check_render_mode, make_spaces

MAX_ENVS = 1_000_000


def _autoreset_mode(value) -> AutoresetMode:
    allowed = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    try:
        mode = AutoresetMode(value)
    except ValueError:
        mode = None
    if mode not in allowed:
        names = [m.value for m in allowed]
        raise ValueError(f"autoreset_mode: expected one of {names} (or AutoresetMode), got {value!r}")
    return mode


class ArmVectorEnv(VectorEnv):
    """``num_envs`` arms of one configuration; ``**options`` are `EnvConfig`'s fields (without ``task``).

    ``render_mode="rgb_array"``: `render` returns one image per sub-environment.
    """

    task: Task = "reach"

    def __init__(
        self,
        num_envs: int,
        render_mode: str | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **options,
    ):
        if (
            not isinstance(num_envs, (int, np.integer))
            or isinstance(num_envs, bool)
            or not (1 <= num_envs <= MAX_ENVS)
        ):
            raise ValueError(f"num_envs: expected a whole number in [1, {MAX_ENVS}], got {num_envs!r}")
        if render_mode == "human":
            raise ValueError("render_mode: a vector environment renders 'rgb_array' only (or None)")
        self.render_mode = check_render_mode(render_mode)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.config = EnvConfig(task=self.task, **options)
        self.num_envs = int(num_envs)
        self.metadata = {
            "autoreset_mode": self.autoreset_mode,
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
        self._batch.advance(None, self._batch.modes(rollout.ARM_START))
        self._autoreset[:] = False
        return self._observations(), self._infos()

    def step(self, actions):
        actions = check_actions(actions, self.num_envs)
        for i in np.flatnonzero(self._autoreset):
            self._batch.restart(int(i), self._rngs[i])
        self._batch.advance(actions, np.where(self._autoreset, rollout.ARM_START, rollout.ARM_STEP))
        terminated, truncated = self._batch.ended
        ended = terminated | truncated
        rewards = self._batch.out[:, 0].copy()
        obs, infos = self._observations(), self._infos()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = ended
        elif ended.any():
            obs, infos = self._restart_now(ended, obs, infos)
        return obs, rewards, terminated, truncated, infos

    def _restart_now(self, ended: np.ndarray, obs: np.ndarray, infos: dict) -> tuple[np.ndarray, dict]:
        """SAME_STEP: the ended sub-environments restarted; their last observation and info moved to
        ``final_obs`` and ``final_info``."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = obs[i]
            self._batch.restart(int(i), self._rngs[i])
        final_info = {k: v for k, v in infos.items() if not k.startswith("_")}
        final_info.update({f"_{k}": ended.copy() for k in list(final_info)})
        self._batch.advance(None, np.where(ended, rollout.ARM_START, rollout.ARM_KEEP))
        fresh, fresh_infos = self._observations(np.flatnonzero(ended)), self._infos()
        obs = np.where(ended[:, None], fresh, obs)
        for key in ("tip_error_mm", "saturated"):
            infos[key] = np.where(ended, fresh_infos[key], infos[key])
        infos.update(
            final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info, _final_info=ended.copy()
        )
        return obs, infos

    def _observations(self, rows: np.ndarray | None = None) -> np.ndarray:
        """A copy of the observations, noise drawn for ``rows`` (default: all) from each one's generator."""
        obs = self._batch.obs.copy()
        if self.config.obs_noise > 0.0:
            for i in range(self.num_envs) if rows is None else rows:
                obs[i] = self._batch.observation(int(i), self._rngs[i])
        return obs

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
        y, target = self._batch.y, self._batch.obs[:, rollout.OBS_TARGET : rollout.OBS_TARGET + 2]
        return tuple(self._picture.draw(y[i, :6], target[i]) for i in range(self.num_envs))


class ReachVectorEnv(ArmVectorEnv):
    """The vector form of ``octarm/Reach-v0``."""

    task: Task = "reach"


class TrackVectorEnv(ArmVectorEnv):
    """The vector form of ``octarm/Track-v0``."""

    task: Task = "track"
