"""Physical parameters of the arm (MODEL.md, Mass and inertia; Energy and equations of motion)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Annotated, Literal, get_args

import numpy as np
from msgspec import Meta

from ..kernels import layout
from .limits import MIN_SECTION_LENGTH, FieldError, first_short_sections
from .limits import finite_float as _finite_float
from .limits import finite_tuple as _finite_tuple
from .world import MAX_PAYLOAD, ContactModel, Obstacle, PointForce, check_world, pack_world

MassDistribution = Literal["uniform", "per_section"]
MASS_DISTRIBUTIONS = get_args(MassDistribution)
DEFAULT_REST_POSE = (0.3, 0.3, 0.3, 0.0, 0.0, 0.0)

# Field types with their constraints, as msgspec reads them (`octarm_app.io.presets`).
Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Vec2 = tuple[float, float]
Vec6 = tuple[float, float, float, float, float, float]
Vec6NonNegative = tuple[NonNegative, NonNegative, NonNegative, NonNegative, NonNegative, NonNegative]
Vec6Positive = tuple[Positive, Positive, Positive, Positive, Positive, Positive]


# --------------------------------------------------------------------------- rules across fields
# Written for a batch of parameter vectors (a sweep checks a chunk of runs at once), and used by
# `ArmParams.__post_init__` on one: the two can never disagree.

MASS_SUM_RTOL = 1e-9
"""How closely explicit section masses must sum to the total mass (relative, as `math.isclose`)."""


def rest_pose_too_short(rest_pose: np.ndarray, min_length: float | np.ndarray) -> np.ndarray:
    """Whether each rest pose (shape (..., 6) [m, 1/m]) has a length not above its min_length [m]."""
    return first_short_sections(rest_pose, min_length) >= 0


def rest_pose_message(rest_pose: Sequence[float] | np.ndarray, min_length: float) -> str:
    """What is wrong with a rest pose that `rest_pose_too_short` refuses."""
    lengths = [float(x) for x in rest_pose[:3]]
    return f"rest_pose lengths (first 3 entries) must be > min_length = {min_length} m, got {lengths}"


def section_mass_sums(section_masses: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sums [kg], whether each differs from its mass [kg] by more than MASS_SUM_RTOL) of section masses
    of shape (..., 3) [kg]; a sum is (m_1 + m_2) + m_3, the rounding of Python's ``sum``."""
    masses = np.asarray(section_masses, dtype=float)
    sums = masses[..., 0] + masses[..., 1] + masses[..., 2]
    off = [
        not math.isclose(s, m, rel_tol=MASS_SUM_RTOL)
        for s, m in zip(sums.flat, np.broadcast_to(mass, sums.shape).flat)
    ]
    return sums, np.array(off, dtype=bool).reshape(sums.shape)


def section_mass_message(total: float, mass: float) -> str:
    """What is wrong with section masses summing to ``total`` [kg] when the mass is ``mass`` [kg]."""
    return (
        f"section_masses sum to {float(total)} kg but mass is {float(mass)} kg; "
        "they must agree (to 1e-9 relative)"
    )


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the planar 3-section arm, SI units.

    The defaults are the paper's model: uniform line density, no springs, no
    damping, no gravity (a horizontal plane, the paper's Property 4). Each
    field's annotation states its allowed values and unit; a preset file's
    ``[params]`` table is decoded against them (`octarm_app.io.presets`) and
    `__post_init__` checks the same rules, plus those across fields, for a
    direct construction.

    Notes on the fields:
        radius: slices are thin disks with in-plane rotational inertia
            rho r^2 / 4 per unit length.
        mass_distribution: "uniform" (density m / d along the current length,
            so section i carries m d_i / d) or "per_section" (fixed masses,
            ``section_masses``, default mass / 3 each).
        stiffness, damping: diagonals of the spring matrix K and the viscous
            damping D.
        rest_pose: q at which the springs are relaxed.
        gravity: in the plane of motion; (0, -9.81) is a vertical plane with
            the arm leaving the base horizontally.
        min_length: states with a shorter section are refused and stop a
            simulation.
        payload, loads, obstacles, contact: the arm's world (`core.world`,
            docs/world.md): a tip point mass, point forces on the backbone
            (`PointForce`), obstacles (`Plane`, `Disc`) and how the tube meets
            them (`ContactModel`). Dicts are accepted for the dataclasses (what
            `to_dict` gives). A preset file writes loads, obstacles and
            contact as top-level tables (`octarm_app.io.world_tables`).
    """

    mass: Annotated[float, Meta(gt=0, description="total mass, a number > 0 [kg]")] = 1.0
    radius: Annotated[float, Meta(ge=0, description="cross-section radius, a number >= 0 [m]")] = 0.03
    mass_distribution: Annotated[MassDistribution, Meta(description="how the mass is spread")] = "uniform"
    section_masses: (
        Annotated[
            tuple[Positive, Positive, Positive],
            Meta(
                description="3 numbers > 0 [kg] that sum to params.mass, "
                "only with mass_distribution = 'per_section'"
            ),
        ]
        | None
    ) = None
    stiffness: Annotated[
        Vec6NonNegative, Meta(description="6 numbers >= 0 [N/m, N/m, N/m, N m^3, N m^3, N m^3]")
    ] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    rest_pose: Annotated[
        Vec6, Meta(description="6 numbers [m, m, m (each > params.min_length), 1/m, 1/m, 1/m]")
    ] = DEFAULT_REST_POSE
    damping: Annotated[
        Vec6NonNegative, Meta(description="6 numbers >= 0 [N s/m, N s/m, N s/m, N m^3 s, N m^3 s, N m^3 s]")
    ] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    gravity: Annotated[Vec2, Meta(description="2 numbers (g_x, g_z) [m/s^2]")] = (0.0, 0.0)
    min_length: Annotated[float, Meta(gt=0, description="smallest section length, a number > 0 [m]")] = (
        MIN_SECTION_LENGTH
    )
    payload: Annotated[
        float,
        Meta(ge=0, le=MAX_PAYLOAD, description=f"tip point mass, a number in [0, {MAX_PAYLOAD:g}] [kg]"),
    ] = 0.0
    loads: Annotated[
        tuple[PointForce, ...],
        Meta(max_length=layout.MAX_LOADS, description=f"at most {layout.MAX_LOADS} point forces"),
    ] = ()
    obstacles: Annotated[
        tuple[Obstacle, ...],
        Meta(max_length=layout.MAX_OBSTACLES, description=f"at most {layout.MAX_OBSTACLES} obstacles"),
    ] = ()
    contact: Annotated[ContactModel, Meta(description="the contact model")] = field(
        default_factory=ContactModel
    )

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        mass = _finite_float("mass", self.mass)
        if mass <= 0:
            raise FieldError("mass", f"mass must be > 0 kg, got {mass}")
        radius = _finite_float("radius", self.radius)
        if radius < 0:
            raise FieldError("radius", f"radius must be >= 0 m, got {radius}")
        if self.mass_distribution not in MASS_DISTRIBUTIONS:
            raise FieldError(
                "mass_distribution",
                f"mass_distribution must be one of {MASS_DISTRIBUTIONS}, got {self.mass_distribution!r}",
            )
        min_length = _finite_float("min_length", self.min_length)
        if min_length <= 0:
            raise FieldError("min_length", f"min_length must be > 0 m, got {min_length}")
        section_masses = self.section_masses
        if section_masses is not None:
            if self.mass_distribution != "per_section":
                raise FieldError(
                    "section_masses",
                    "section_masses is only used with mass_distribution='per_section', "
                    f"got mass_distribution={self.mass_distribution!r}",
                )
            section_masses = _finite_tuple("section_masses", section_masses, 3)
            if min(section_masses) <= 0:
                raise FieldError(
                    "section_masses", f"section_masses must each be > 0 kg, got {list(section_masses)}"
                )
            total, off = section_mass_sums(np.array(section_masses), np.array(mass))
            if off:
                raise FieldError("section_masses", section_mass_message(float(total), mass))
        stiffness = _finite_tuple("stiffness", self.stiffness, 6)
        damping = _finite_tuple("damping", self.damping, 6)
        for name, values in (("stiffness", stiffness), ("damping", damping)):
            if min(values) < 0:
                raise FieldError(name, f"{name} entries must each be >= 0, got {list(values)}")
        rest_pose = _finite_tuple("rest_pose", self.rest_pose, 6)
        if rest_pose_too_short(np.array(rest_pose), min_length):
            raise FieldError("rest_pose", rest_pose_message(rest_pose, min_length))
        gravity = _finite_tuple("gravity", self.gravity, 2)
        payload, loads, obstacles, contact = check_world(
            self.payload, self.loads, self.obstacles, self.contact
        )
        set_(self, "mass", mass)
        set_(self, "radius", radius)
        set_(self, "min_length", min_length)
        set_(self, "section_masses", section_masses)
        set_(self, "stiffness", stiffness)
        set_(self, "damping", damping)
        set_(self, "rest_pose", rest_pose)
        set_(self, "gravity", gravity)
        set_(self, "payload", payload)
        set_(self, "loads", loads)
        set_(self, "obstacles", obstacles)
        set_(self, "contact", contact)

    @property
    def masses(self) -> tuple[float, float, float] | None:
        """Fixed section masses [kg] for "per_section", None for "uniform" (they follow q)."""
        if self.mass_distribution == "uniform":
            return None
        third = self.mass / 3.0
        return self.section_masses or (third, third, third)

    def section_mass_values(self, q: Sequence[float]) -> np.ndarray:
        """Masses m_1..m_3 [kg] of the sections at configuration q."""
        if self.mass_distribution == "uniform":
            d = np.asarray(q[:3], dtype=float)
            return self.mass * d / d.sum()
        return np.array(self.masses)

    def _pack(self) -> np.ndarray:
        v = layout.empty_param_vector()
        v[layout.P_UNIFORM] = 1.0 if self.mass_distribution == "uniform" else 0.0
        v[layout.P_MASS] = self.mass
        masses = self.masses or (self.mass / 3.0,) * 3
        v[layout.P_SECTION_MASS : layout.P_SECTION_MASS + 3] = masses
        v[layout.P_RADIUS] = self.radius
        v[layout.P_GRAVITY : layout.P_GRAVITY + 2] = self.gravity
        v[layout.P_STIFFNESS : layout.P_STIFFNESS + 6] = self.stiffness
        v[layout.P_REST : layout.P_REST + 6] = self.rest_pose
        v[layout.P_DAMPING : layout.P_DAMPING + 6] = self.damping
        v[layout.P_MIN_LENGTH] = self.min_length
        pack_world(v, (self.payload, self.loads, self.obstacles, self.contact))
        v.setflags(write=False)
        return v

    @cached_property
    def _vector(self) -> np.ndarray:
        # An attribute, not a field: a decoder fills fields only. Frozen dataclasses
        # allow cached_property, which writes the instance's __dict__ directly.
        return self._pack()

    def to_vector(self) -> np.ndarray:
        """The flat float64 vector the kernels take (layout in `kernels.layout`)."""
        return self._vector.copy()

    def to_dict(self) -> dict:
        """Plain-Python fields (JSON-ready: lists and dicts); `ArmParams(**d)` rebuilds it."""
        d = asdict(self)
        for key, value in d.items():
            if isinstance(value, tuple):
                d[key] = list(value)
        d["loads"] = [load.to_dict() for load in self.loads]
        d["obstacles"] = [obstacle.to_dict() for obstacle in self.obstacles]
        d["contact"] = self.contact.to_dict()
        return d

    def replace(self, **changes) -> ArmParams:
        """A copy with some fields changed (validated like a new instance). A world field takes its
        dataclasses or their dicts (``contact={"stiffness": 1e5}``: a ContactModel, the rest default)."""
        d = self.to_dict()
        d.update(changes)
        if d.get("mass_distribution") == "uniform":
            d["section_masses"] = None
        return ArmParams(**d)
