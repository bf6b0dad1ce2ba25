"""The live arm's world, as the engine computes it for the viewers: contact summaries, the pull, placements.

Everything here is geometry or physics the app only draws (the UI never runs
a kernel of its own): `world_readout` is what the contact and the pull do at
the current state (each obstacle's total contact force, its points in contact
and the force-weighted centre of its contact; the pull's point, anchor and
force), `nearest_point` finds the material point (section, u) nearest to a
point of the motion plane (where a click on the arm's tube hit it), and
`clear_obstacle` places a new floor, wall or disc just clear of the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.model import section_samples
from ..core.params import ArmParams
from ..core.world import Disc, Obstacle, Plane
from ..kernels import layout
from ..kernels import world as kw
from .inputs import TARGET_X, TARGET_Z
from .world_inputs import DISC_RADIUS, OBSTACLE_X, OBSTACLE_Z, PULL_MAX_FORCE

NEAREST_SAMPLES = 201  # samples per section searched by `nearest_point` (u to 0.005)
CLEARANCE = 0.05  # [m] gap between the arm's tube and a new obstacle
NEW_DISC_RADIUS = DISC_RADIUS.default  # [m]
OBSTACLE_KINDS = ("floor", "wall", "disc")  # what the World folder adds


@dataclass(frozen=True)
class Pull:
    """A pull acting: the material point (section 0-based, u) and the anchor (x, z) [m] it is pulled to."""

    section: int
    u: float
    anchor: tuple[float, float]


@dataclass(frozen=True)
class PullReadout:
    """What the pull does now: its point, the point's position and anchor [m], and its force [N]."""

    section: int  # 0-based
    u: float
    point: tuple[float, float]
    anchor: tuple[float, float]
    force: tuple[float, float]

    @property
    def magnitude(self) -> float:
        return math.hypot(*self.force)


def _no_contact() -> np.ndarray:
    return np.zeros((0, layout.CONTACT_SUMMARY_SIZE))


@dataclass(frozen=True)
class WorldReadout:
    """Per obstacle (rows in the order of ``params.obstacles``) `layout.CONTACT_SUMMARY`: force x, z
    [N], points in contact, sum f_n, sum f_n x, sum f_n z; and the pull, if one acts."""

    contact: np.ndarray = field(default_factory=_no_contact)
    pull: PullReadout | None = None

    def centre(self, o: int) -> tuple[float, float] | None:
        """The force-weighted centre (x, z) [m] of obstacle o's contact; None without contact."""
        row = self.contact[o]
        if row[3] <= 0.0:
            return None
        return float(row[4] / row[3]), float(row[5] / row[3])


PullSlots = tuple[float, ...]  # the pull's slots of the parameter vector, `layout.P_PULL` .. `P_SIZE`
NO_PULL: PullSlots = (0.0,) * (layout.P_SIZE - layout.P_PULL)


def pull_slots(pvec: np.ndarray) -> PullSlots:
    """The pull's slots of ``pvec`` (what `write_pull` wrote), as an immutable value for `ParamLog`."""
    return tuple(float(x) for x in pvec[layout.P_PULL : layout.P_SIZE])


def write_pull(pvec: np.ndarray, pull: Pull | None, stiffness: float) -> None:
    """Write the pull's slots of the parameter vector (all zero without a pull)."""
    pvec[layout.P_PULL : layout.P_PULL_MAX_FORCE + 1] = 0.0
    if pull is None:
        return
    pvec[layout.P_PULL] = 1.0
    pvec[layout.P_PULL_SECTION] = float(pull.section)
    pvec[layout.P_PULL_U] = pull.u
    pvec[layout.P_PULL_ANCHOR : layout.P_PULL_ANCHOR + 2] = pull.anchor
    pvec[layout.P_PULL_STIFFNESS] = stiffness
    pvec[layout.P_PULL_MAX_FORCE] = PULL_MAX_FORCE


def world_readout(y: np.ndarray, pvec: np.ndarray, pull: Pull | None) -> WorldReadout:
    """The contact summaries and the pull at state ``y`` (q, q') with the parameter vector ``pvec``."""
    n = int(pvec[layout.P_N_OBSTACLES])
    q = np.ascontiguousarray(y[:6], dtype=float)
    contact = _no_contact()
    if n > 0:
        contact = np.zeros((n, layout.CONTACT_SUMMARY_SIZE))
        kw.world_contacts(q, np.ascontiguousarray(y[6:12], dtype=float), pvec, np.zeros(6), contact)
    readout = None
    if pull is not None:
        J = np.empty((2, layout.N_DOF))
        fx, fz, x, z = kw.pull_force(q, pvec, J)
        readout = PullReadout(pull.section, pull.u, (float(x), float(z)), pull.anchor, (float(fx), float(fz)))
    return WorldReadout(contact, readout)


def nearest_point(q: np.ndarray, x: float, z: float) -> tuple[int, float, float, tuple[float, float]]:
    """The material point nearest to (x, z) [m]: (section 0-based, u, distance [m], its (x, z))."""
    xyz, _ = section_samples(q, NEAREST_SAMPLES)
    d2 = (xyz[:, :, 0] - x) ** 2 + (xyz[:, :, 2] - z) ** 2
    section, j = np.unravel_index(int(np.argmin(d2)), d2.shape)
    u = j / (NEAREST_SAMPLES - 1)
    point = (float(xyz[section, j, 0]), float(xyz[section, j, 2]))
    return int(section), float(u), float(math.sqrt(d2[section, j])), point


def clamp_to_target_range(x: float, z: float) -> tuple[float, float]:
    """(x, z) [m] within the declared target range (where a pull's anchor may be)."""
    return min(max(x, TARGET_X.min), TARGET_X.max), min(max(z, TARGET_Z.min), TARGET_Z.max)


def _clamp(x: float, z: float) -> tuple[float, float]:
    return min(max(x, OBSTACLE_X.min), OBSTACLE_X.max), min(max(z, OBSTACLE_Z.min), OBSTACLE_Z.max)


def clear_obstacle(kind: str, q: np.ndarray, params: ArmParams) -> Obstacle:
    """A new obstacle of ``kind`` (`OBSTACLE_KINDS`) just clear of the arm at pose q: a floor below its
    lowest point, a wall beyond its farthest one, a disc below its tip (each `CLEARANCE` from the tube)."""
    xyz, _ = section_samples(q, 16)
    xs, zs = xyz[:, :, 0].ravel(), xyz[:, :, 2].ravel()
    gap = params.radius + CLEARANCE
    if kind == "floor":
        return Plane(point=_clamp(0.0, float(zs.min()) - gap), normal=(0.0, 1.0))
    if kind == "wall":
        return Plane(point=_clamp(float(xs.max()) + gap, 0.0), normal=(-1.0, 0.0))
    if kind == "disc":
        tip_x, tip_z = float(xyz[2, -1, 0]), float(xyz[2, -1, 2])
        centre = _clamp(tip_x, float(zs.min()) - gap - NEW_DISC_RADIUS)
        return Disc(center=(centre[0], min(centre[1], tip_z - gap - NEW_DISC_RADIUS)), radius=NEW_DISC_RADIUS)
    raise ValueError(f"kind must be one of {OBSTACLE_KINDS}, got {kind!r}")


def moved_obstacle(obstacle: Obstacle, x: float, z: float) -> Obstacle:
    """The obstacle with its point (a plane) or centre (a disc) at (x, z) [m]; its normal or radius kept."""
    if obstacle.kind == "plane":
        assert obstacle.normal is not None
        return Plane(point=(x, z), normal=obstacle.normal)
    assert obstacle.radius is not None
    return Disc(center=(x, z), radius=obstacle.radius)


def obstacle_position(obstacle: Obstacle) -> tuple[float, float]:
    """Where an obstacle's gizmo sits: a plane's point, a disc's centre [m]."""
    where = obstacle.point if obstacle.point is not None else obstacle.center
    assert where is not None
    return float(where[0]), float(where[1])
