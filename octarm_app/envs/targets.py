"""Each episode's target, drawn from the episode's random generator (docs/envs.md, "Targets").

A target is reachable by construction: a pose q is drawn in a box around the
preset's initial pose (each length times U(0.8, 1.2), each section's bend
k_i d_i in U(-1, 1) rad) and kept only if the arm can hold it at rest within
90 % of its torque limits, |K (q - q0) + G(q)| <= 0.9 limit (the springs and
gravity; `generalized_forces` at q' = 0). The target is that pose's tip.
Track's target starts there (t = 0) and runs round a circle through it, of
radius ``track_radius`` from a random starting angle, counter-clockwise in the
x-z plane, once every ``track_period``.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.model import generalized_forces, tip_pose
from ..kernels import rollout
from .config import EnvConfig

LENGTH_SCALE = (0.8, 1.2)  # a drawn length is the initial one times U(0.8, 1.2)
MAX_BEND = 1.0  # |k_i d_i| of a drawn pose [rad]
HOLD_FRACTION = 0.9  # the drawn pose is held at rest within this fraction of the torque limits
MAX_DRAWS = 1000


def draw_pose(rng: np.random.Generator, config: EnvConfig) -> np.ndarray:
    """A pose q [m x3, 1/m x3] the arm holds at rest within 90 % of its torque limits."""
    params = config.arm.params
    d0 = config.arm.q0[:3]
    limit = HOLD_FRACTION * config.torque_limits
    for _ in range(MAX_DRAWS):
        d = d0 * rng.uniform(*LENGTH_SCALE, size=3)
        k = rng.uniform(-MAX_BEND, MAX_BEND, size=3) / d
        q = np.concatenate([d, k])
        if np.all(d > params.min_length) and np.all(
            np.abs(generalized_forces(q, np.zeros(6), params)) <= limit
        ):
            return q
    raise ValueError(
        f"preset {config.arm.name}: no pose in the target range (lengths x{LENGTH_SCALE}, bends within"
        f" +-{MAX_BEND} rad) is held within {HOLD_FRACTION:.0%} of the torque limits"
        f" {config.arm.torque_limits} in {MAX_DRAWS} draws"
    )


def draw_target(rng: np.random.Generator, config: EnvConfig) -> np.ndarray:
    """The `kernels.rollout` target vector (N_TARGET): a fixed point (Reach) or a circle (Track)."""
    x, z, _ = tip_pose(draw_pose(rng, config))
    target = np.zeros(rollout.N_TARGET)
    target[rollout.TARGET_CX] = x
    target[rollout.TARGET_CZ] = z
    if config.task == "track":
        target[rollout.TARGET_RADIUS] = config.track_radius
        target[rollout.TARGET_RATE] = 2.0 * math.pi / config.track_period
        target[rollout.TARGET_PHASE] = rng.uniform(0.0, 2.0 * math.pi)
        # The circle's centre sits one radius from the drawn tip, so the circle passes through it.
        phase = target[rollout.TARGET_PHASE]
        target[rollout.TARGET_CX] = x - config.track_radius * math.cos(phase)
        target[rollout.TARGET_CZ] = z - config.track_radius * math.sin(phase)
    return target
