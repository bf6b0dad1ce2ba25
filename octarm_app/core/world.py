"""The arm's world: a tip payload, point forces on the arm, obstacles and their contact model (docs/world.md).

`ArmParams` holds them in its fields ``payload`` [kg], ``loads`` (`PointForce`),
``obstacles`` (`Plane`, `Disc`) and ``contact`` (`ContactModel`). Each is a
frozen dataclass: its field annotations (msgspec ``Meta``) state the allowed
values, as a preset file is decoded against them (`octarm_app.io.world_tables`),
and ``__post_init__`` checks the same rules for a direct construction, raising a
`FieldError` that names the field. `check_world` normalizes what `ArmParams`
is given (a dict for a dataclass, ``"tip"`` for a point) and `pack_world`
writes it into the parameter vector at the offsets of `kernels.layout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal, get_args

import numpy as np
from msgspec import Meta

from ..kernels import layout
from .limits import FieldError, finite_float, finite_tuple
from .loads import MAX_FORCE as MAX_FORCE  # the point forces' names, where the world's others are
from .loads import TIP as TIP
from .loads import ForceComponent as ForceComponent
from .loads import Fraction as Fraction
from .loads import PointForce as PointForce
from .loads import Section as Section
from .loads import check_at as check_at

MAX_PAYLOAD = 100.0
"""Largest tip payload [kg]: a hundred times the default arm's mass, far beyond what a continuum arm
lifts, and small enough that the payload's terms of M, h and G stay within the products the kernels
form with `limits.MAX_MAGNITUDE` numbers."""

MIN_DISC_RADIUS = 0.01
"""Smallest disc radius [m]. Contact is tested at ``ContactModel.points_per_section`` sample points per
section, each the centre of a circle of radius ``params.radius`` (the tube); between two points the tube is
not tested. A disc much smaller than the points' spacing, d_i / (points_per_section - 1) (1.9 cm for a
0.3 m section and the default 16 points), can pass between two of them unseen when the tube is thin, so a
disc must not be a mere point: 1 cm is the size of the default spacing. Keep the spacing below
radius + params.radius with more points for long sections."""

MAX_CONTACT_STIFFNESS = 1e6
"""Largest contact stiffness k_c [N/m]: a 0.1 kg section on a 1e6 N/m contact oscillates at about
3.2e3 rad/s, where RK4 at dt = 1 ms (omega dt = 2.8) reaches its stability limit."""

MAX_FRICTION = 2.0
"""Largest Coulomb coefficient mu: rubber on rough surfaces stays below it."""

MIN_CONTACT_POINTS, MAX_CONTACT_POINTS = 2, 64
"""Contact sample points per section: both ends at least; at most 64 (3 x 64 points per right-hand side)."""

Vec2 = tuple[float, float]
ObstacleKind = Literal["plane", "disc"]
OBSTACLE_KINDS: tuple[str, ...] = get_args(ObstacleKind)
_OBSTACLE_KEYS = {"plane": ("point", "normal"), "disc": ("center", "radius")}
_OBSTACLE_CODES = {"plane": layout.OBSTACLE_PLANE, "disc": layout.OBSTACLE_DISC}
_UNIT_TOLERANCE = 4 * np.finfo(float).eps  # a normal this close to length 1 is kept as given


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    """An obstacle the arm's tube cannot enter: a `Plane` or a `Disc` (use those; a preset's
    ``[[obstacles]]`` table decodes into this class, and `ArmParams` keeps the kind's class)."""

    kind: Annotated[ObstacleKind, Meta(description="the obstacle's shape")]
    point: Annotated[Vec2, Meta(description="a plane's point, 2 numbers (x, z) [m]")] | None = None
    normal: (
        Annotated[Vec2, Meta(description="a plane's normal towards the free side, 2 numbers, not both 0")]
        | None
    ) = None
    center: Annotated[Vec2, Meta(description="a disc's centre, 2 numbers (x, z) [m]")] | None = None
    radius: (
        Annotated[
            float,
            Meta(ge=MIN_DISC_RADIUS, description=f"a disc's radius, a number >= {MIN_DISC_RADIUS:g} [m]"),
        ]
        | None
    ) = None

    def __post_init__(self) -> None:
        if self.kind not in OBSTACLE_KINDS:
            raise FieldError("kind", f"kind must be one of {OBSTACLE_KINDS}, got {self.kind!r}")
        needs = _OBSTACLE_KEYS[self.kind]
        for name in ("point", "normal", "center", "radius"):
            given = getattr(self, name) is not None
            if name in needs and not given:
                raise FieldError(name, f"a {self.kind} needs {' and '.join(needs)}; {name} is missing")
            if name not in needs and given:
                raise FieldError(name, f"a {self.kind} has no {name} (it has {' and '.join(needs)})")
        if self.kind == "plane":
            object.__setattr__(self, "point", finite_tuple("point", self.point, 2))
            nx, nz = finite_tuple("normal", self.normal, 2)
            norm = math.hypot(nx, nz)
            if norm == 0.0:
                raise FieldError("normal", "normal must not be (0, 0): it points towards the free side")
            if abs(norm - 1.0) > _UNIT_TOLERANCE:  # stored normalized; a unit normal is kept as it is
                nx, nz = nx / norm, nz / norm
            object.__setattr__(self, "normal", (nx, nz))
        else:
            object.__setattr__(self, "center", finite_tuple("center", self.center, 2))
            radius = finite_float("radius", self.radius)
            if radius < MIN_DISC_RADIUS:
                raise FieldError("radius", f"radius must be >= {MIN_DISC_RADIUS:g} m, got {radius}")
            object.__setattr__(self, "radius", radius)

    def row(self) -> tuple[float, float, float, float, float]:
        """Its row of the parameter vector: kind code, then point and normal, or centre, radius and 0."""
        code = _OBSTACLE_CODES[self.kind]
        if self.point is not None and self.normal is not None:
            return (code, *self.point, *self.normal)
        assert self.center is not None and self.radius is not None
        return (code, *self.center, self.radius, 0.0)

    def to_dict(self) -> dict:
        """Plain data: kind and the kind's keys (as a preset's ``[[obstacles]]`` table holds them)."""
        out: dict = {"kind": self.kind}
        for name in _OBSTACLE_KEYS[self.kind]:
            value = getattr(self, name)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    @staticmethod
    def of(value: Obstacle | dict) -> Obstacle:
        """An obstacle (or its dict) as its kind's class, `Plane` or `Disc`."""
        if not isinstance(value, (Obstacle, dict)):
            raise FieldError("kind", f"must be a Plane or a Disc (or its dict), got {value!r}")
        fields = dict(value) if isinstance(value, dict) else value.to_dict()
        kind = fields.pop("kind", None)
        if kind not in OBSTACLE_CLASSES:
            raise FieldError("kind", f"kind must be one of {OBSTACLE_KINDS}, got {kind!r}")
        return OBSTACLE_CLASSES[kind](**fields)


@dataclass(frozen=True, kw_only=True)
class Plane(Obstacle):
    """A half-plane through ``point`` (x, z) [m]; the arm stays on the side ``normal`` points to.

    The normal is stored normalized (any non-zero length is accepted).
    """

    kind: ObstacleKind = field(default="plane", init=False)


@dataclass(frozen=True, kw_only=True)
class Disc(Obstacle):
    """A disc of ``radius`` [m] (at least `MIN_DISC_RADIUS`) around ``center`` (x, z) [m]."""

    kind: ObstacleKind = field(default="disc", init=False)


OBSTACLE_CLASSES: dict[str, type[Obstacle]] = {"plane": Plane, "disc": Disc}


@dataclass(frozen=True)
class ContactModel:
    """How the tube (backbone + params.radius) meets the obstacles (docs/world.md).

    Normal force of a penetration delta [m]: f_n = stiffness delta (1 + damping delta')
    (Hunt-Crossley); friction mu f_n tanh(v_t / slip_velocity); contact is tested at
    ``points_per_section`` points per section (both ends included).
    """

    stiffness: Annotated[
        float,
        Meta(
            gt=0,
            le=MAX_CONTACT_STIFFNESS,
            description=f"k_c, a number > 0 and <= {MAX_CONTACT_STIFFNESS:g} [N/m]",
        ),
    ] = 2.0e4
    damping: Annotated[float, Meta(ge=0, description="Hunt-Crossley c, a number >= 0 [s/m]")] = 0.3
    friction: Annotated[
        float, Meta(ge=0, le=MAX_FRICTION, description=f"Coulomb mu, a number in [0, {MAX_FRICTION:g}]")
    ] = 0.4
    slip_velocity: Annotated[
        float, Meta(gt=0, description="the friction's regularization v_s, a number > 0 [m/s]")
    ] = 0.01
    points_per_section: Annotated[
        int,
        Meta(
            ge=MIN_CONTACT_POINTS,
            le=MAX_CONTACT_POINTS,
            description=f"a whole number in [{MIN_CONTACT_POINTS}, {MAX_CONTACT_POINTS}]",
        ),
    ] = 16

    def __post_init__(self) -> None:
        checks = (
            (
                "stiffness",
                lambda x: 0 < x <= MAX_CONTACT_STIFFNESS,
                f"> 0 and <= {MAX_CONTACT_STIFFNESS:g} N/m",
            ),
            ("damping", lambda x: x >= 0, ">= 0 s/m"),
            ("friction", lambda x: 0 <= x <= MAX_FRICTION, f"in [0, {MAX_FRICTION:g}]"),
            ("slip_velocity", lambda x: x > 0, "> 0 m/s"),
        )
        for name, ok, allowed in checks:
            value = finite_float(name, getattr(self, name))
            if not ok(value):
                raise FieldError(name, f"{name} must be {allowed}, got {value}")
            object.__setattr__(self, name, value)
        points = self.points_per_section
        if (
            isinstance(points, bool)
            or not isinstance(points, (int, float, np.integer, np.floating))
            or points != int(points)
            or not MIN_CONTACT_POINTS <= points <= MAX_CONTACT_POINTS
        ):
            raise FieldError(
                "points_per_section",
                f"points_per_section must be a whole number in [{MIN_CONTACT_POINTS}, {MAX_CONTACT_POINTS}], "
                f"got {points!r}",
            )
        object.__setattr__(self, "points_per_section", int(points))

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


World = tuple[float, tuple[PointForce, ...], tuple[Obstacle, ...], ContactModel]


def _entries(name: str, items: Any, limit: int, make) -> tuple:
    if isinstance(items, (str, bytes, dict)) or not hasattr(items, "__len__"):
        raise FieldError(name, f"{name} must be a sequence, got {items!r}")
    if len(items) > limit:
        raise FieldError(name, f"{name} holds at most {limit} entries, got {len(items)}")
    out = []
    for i, item in enumerate(items):
        try:
            out.append(make(item))
        except (FieldError, TypeError) as exc:
            raise FieldError(name, f"{name}[{i}]: {exc}") from None
    return tuple(out)


def check_world(payload: Any, loads: Any, obstacles: Any, contact: Any) -> World:
    """`ArmParams`' world fields checked and normalized: dicts become dataclasses, obstacles their kind's
    class. Raises a `FieldError` naming the field (``loads``, ``obstacles``, ...)."""
    payload = finite_float("payload", payload)
    if not 0.0 <= payload <= MAX_PAYLOAD:
        raise FieldError("payload", f"payload must be in [0, {MAX_PAYLOAD:g}] kg, got {payload}")
    out_loads = _entries("loads", loads, layout.MAX_LOADS, PointForce.of)
    out_obstacles = _entries("obstacles", obstacles, layout.MAX_OBSTACLES, Obstacle.of)
    if isinstance(contact, dict):
        try:
            contact = ContactModel(**contact)
        except TypeError as exc:
            raise FieldError("contact", f"contact: {exc}") from None
    if not isinstance(contact, ContactModel):
        raise FieldError("contact", f"contact must be a ContactModel (or its dict), got {contact!r}")
    return payload, out_loads, out_obstacles, contact


def pack_world(v: np.ndarray, world: World) -> None:
    """Write a checked world into the parameter vector ``v`` (layout.P_PAYLOAD .. layout.P_SIZE - 1).

    The contact model is written only with obstacles (the kernels read it only then): an empty world
    packs as zeros, so an arm without one has the vector it had before the world existed.
    """
    payload, loads, obstacles, contact = world
    v[layout.P_PAYLOAD] = payload
    v[layout.P_N_LOADS] = len(loads)
    for r, load in enumerate(loads):
        start = layout.P_LOADS + r * layout.LOAD_SIZE
        v[start : start + layout.LOAD_SIZE] = load.row()
    v[layout.P_N_OBSTACLES] = len(obstacles)
    for r, obstacle in enumerate(obstacles):
        start = layout.P_OBSTACLES + r * layout.OBSTACLE_SIZE
        v[start : start + layout.OBSTACLE_SIZE] = obstacle.row()
    if not obstacles:
        return
    v[layout.P_CONTACT_STIFFNESS] = contact.stiffness
    v[layout.P_CONTACT_DAMPING] = contact.damping
    v[layout.P_FRICTION] = contact.friction
    v[layout.P_SLIP_VELOCITY] = contact.slip_velocity
    v[layout.P_CONTACT_POINTS] = contact.points_per_section
