"""The options of an environment (the keyword arguments of `gymnasium.make`), checked once.

`EnvConfig` holds them and what follows from them: the arm (a `Preset`), the
RK4 substep grid of a control period, the torque limits, the reward weights
and the observation bounds (docs/envs.md, "Spaces").
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from ..core.limits import MAX_MAGNITUDE
from ..core.preset import Preset
from ..io.presets import DEFAULT_PRESET, load_preset
from ..kernels import rollout

Task = Literal["reach", "track"]
TASKS = ("reach", "track")
MAX_SUBSTEPS = 10_000  # RK4 substeps per control period: a period costs at most ~20 ms of one core
OBS_NAMES_BASE = (
    ("d1", "m"), ("d2", "m"), ("d3", "m"), ("k1", "1/m"), ("k2", "1/m"), ("k3", "1/m"),
    ("d1_dot", "m/s"), ("d2_dot", "m/s"), ("d3_dot", "m/s"),
    ("k1_dot", "1/(m s)"), ("k2_dot", "1/(m s)"), ("k3_dot", "1/(m s)"),
    ("tip_x", "m"), ("tip_z", "m"), ("tip_heading", "rad"), ("target_x", "m"), ("target_z", "m"),
)  # fmt: skip
OBS_NAMES_RATE = (("target_x_dot", "m/s"), ("target_z_dot", "m/s"))
N_NOISY = 15  # observation noise is added to q, q' and the tip pose; the target is exact


def _number(name: str, value, low: float, high: float, unit: str, low_open: bool = False) -> float:
    """value as a float in [low, high] (or (low, high] with low_open), else a ValueError naming it."""
    ok_type = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    x = float(value) if ok_type else math.nan
    inside = (x > low if low_open else x >= low) and x <= high
    if not inside:
        left = "(" if low_open else "["
        raise ValueError(f"{name}: expected a number in {left}{low:g}, {high:g}] {unit}, got {value!r}")
    return x


@dataclass(frozen=True)
class EnvConfig:
    """An environment's options, SI units (docs/envs.md lists each with its default).

    preset: a shipped preset's name, a ``.toml`` path or a `Preset`: the arm,
    its initial state (every episode starts there) and its torque limits
    (`Preset.torque_limits`, the app's slider ranges). control_period [s]: how
    long each action's torque is held. substep [s]: the RK4 step, which must
    divide the period. episode_steps: periods before ``truncated``. tip_weight
    [1/m], effort_weight, termination_penalty: the reward's terms. obs_noise:
    standard deviation of Gaussian noise added to q, q' and the tip pose, in
    each entry's unit. track_radius [m], track_period [s]: Track's circle.
    """

    task: Task = "reach"
    preset: str | os.PathLike | Preset = DEFAULT_PRESET
    control_period: float = 0.01
    substep: float = 1e-3
    episode_steps: int | None = None  # None: 500 for Reach, 1000 for Track
    tip_weight: float = 10.0
    effort_weight: float = 0.1
    termination_penalty: float = 100.0
    obs_noise: float = 0.0
    track_radius: float = 0.05
    track_period: float = 5.0
    arm: Preset = field(init=False, repr=False)

    def __post_init__(self):
        if self.task not in TASKS:
            raise ValueError(f"task: expected one of {TASKS}, got {self.task!r}")
        arm = self.preset if isinstance(self.preset, Preset) else load_preset(self.preset)
        object.__setattr__(self, "arm", arm)
        period = _number("control_period", self.control_period, 0.0, 1.0, "s", low_open=True)
        substep = _number("substep", self.substep, 0.0, period, "s", low_open=True)
        n = round(period / substep)
        if not (1 <= n <= MAX_SUBSTEPS and math.isclose(n * substep, period, rel_tol=1e-9)):
            raise ValueError(
                f"substep: expected control_period / substep to be a whole number in [1, {MAX_SUBSTEPS}],"
                f" got {period!r} / {substep!r} s"
            )
        steps = self.episode_steps
        if steps is not None and (
            not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or not 1 <= steps <= 10**9
        ):
            raise ValueError(f"episode_steps: expected a whole number in [1, 1e9], got {steps!r}")
        for name, unit in (
            ("tip_weight", "1/m"),
            ("effort_weight", "(reward units)"),
            ("termination_penalty", "(reward units)"),
            ("obs_noise", "(SI units of each entry)"),
        ):
            object.__setattr__(self, name, _number(name, getattr(self, name), 0.0, MAX_MAGNITUDE, unit))
        object.__setattr__(self, "control_period", period)
        object.__setattr__(self, "substep", substep)
        object.__setattr__(self, "track_radius", _number("track_radius", self.track_radius, 0.0, 1.0, "m"))
        object.__setattr__(
            self, "track_period", _number("track_period", self.track_period, 0.0, 1e4, "s", low_open=True)
        )

    @property
    def max_steps(self) -> int:
        """Control periods per episode (``truncated`` at this many)."""
        if self.episode_steps is not None:
            return int(self.episode_steps)
        return 500 if self.task == "reach" else 1000

    @property
    def n_obs(self) -> int:
        return rollout.N_OBS_BASE + (2 if self.task == "track" else 0)

    @property
    def obs_names(self) -> tuple[tuple[str, str], ...]:
        """(name, unit) of each observation entry."""
        return OBS_NAMES_BASE + (OBS_NAMES_RATE if self.task == "track" else ())

    @cached_property
    def grid(self) -> np.ndarray:
        """The RK4 substep times of one control period, from 0 [s]."""
        n = round(self.control_period / self.substep)
        return np.arange(n + 1) * self.substep

    @cached_property
    def torque_limits(self) -> np.ndarray:
        """Action 1.0 of entry i is this torque [N x3, N m^2 x3]."""
        return np.array(self.arm.torque_limits, dtype=float)

    @cached_property
    def weights(self) -> np.ndarray:
        return np.array([self.tip_weight, self.effort_weight, self.termination_penalty])

    @cached_property
    def pvec(self) -> np.ndarray:
        return self.arm.params.to_vector()

    @cached_property
    def y0(self) -> np.ndarray:
        """Every episode's initial state [q, q'] (the preset's)."""
        return np.concatenate([self.arm.q0, self.arm.qd0]).astype(float)

    @cached_property
    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the observation: +-1e6 (the package's largest admissible magnitude, `limits`)
        for every entry, lengths from min_length; the kernel clips to them."""
        high = np.full(self.n_obs, MAX_MAGNITUDE)
        low = -high
        low[:3] = self.arm.params.min_length
        return low, high
