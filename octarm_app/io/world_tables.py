"""A preset file's world: the top-level tables ``[[loads]]``, ``[[obstacles]]`` and ``[contact]``.

As users write them (docs/world.md, "Presets")::

    [[loads]]
    kind = "payload"            # a tip point mass
    mass = 0.3                  # [kg]

    [[loads]]
    kind = "force"              # a force at a point of the arm
    at = "tip"                  # "tip" (default), or [section, u]: [2, 0.5] is the middle of section 2
    force = [0.0, -2.0]         # [N] world x, z; or a schedule, as the torques have:
                                # force = {z = [{kind = "ramp", end_value = -2.0, end = 1.0}]}

    [[obstacles]]
    kind = "plane"              # half-plane: the arm stays on the side the normal points to
    point = [0.0, -0.15]
    normal = [0.0, 1.0]

    [[obstacles]]
    kind = "disc"
    center = [0.55, 0.12]
    radius = 0.04

    [contact]                   # optional: `core.world.ContactModel`'s fields and defaults
    stiffness = 2.0e4           # [N/m]

The tip carries ``params.payload`` plus the mass of every payload entry (they
sum); the force entries, in order, are `ArmParams.loads` (at most
`layout.MAX_LOADS`), the obstacles `ArmParams.obstacles` (at most
`layout.MAX_OBSTACLES`). ``[params]`` takes ``payload`` but not ``loads``,
``obstacles`` or ``contact``: each of those has one place, its top-level
table. `world_document` writes an `ArmParams` back in this form.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, Literal

from msgspec import Meta

from ..core.limits import FieldError
from ..core.loads import check_force_schedule
from ..core.params import ArmParams
from ..core.schedule import Segment
from ..core.world import (
    MAX_FORCE,
    MAX_PAYLOAD,
    ContactModel,
    ForceComponent,
    Fraction,
    Obstacle,
    PointForce,
    Section,
)
from ..kernels import layout
from .schema import ErrorContext, Table

WORLD_TABLES = ("loads", "obstacles", "contact")
"""The top-level tables of the world (and the ArmParams fields a [params] table refuses)."""

_AT = (
    '"tip" (the default) or [section, u]: section a whole number 1..3, u in [0, 1]; [2, 0.5] is mid-section 2'
)


_Segments = Annotated[
    tuple[Segment, ...],
    Meta(description='an array of segment tables [N], e.g. [{kind = "ramp", end_value = -2.0, end = 1.0}]'),
]


class ForceScheduleTable(Table, frozen=True):
    """A scheduled force, ``force = {x = [...], z = [...]}``: segments of F_x and F_z, like the torques'."""

    x: _Segments = ()
    z: _Segments = ()


class LoadEntry(Table, frozen=True):
    """A ``[[loads]]`` table: a tip payload (kind "payload": mass) or a point force ("force": at, force)."""

    kind: Annotated[Literal["payload", "force"], Meta(description="a tip point mass, or a force on the arm")]
    mass: (
        Annotated[
            float, Meta(ge=0, le=MAX_PAYLOAD, description=f"a payload's mass in [0, {MAX_PAYLOAD:g}] [kg]")
        ]
        | None
    ) = None
    at: Annotated[Literal["tip"] | tuple[Section, Fraction], Meta(description=_AT)] | None = None
    force: (
        Annotated[
            tuple[ForceComponent, ForceComponent] | ForceScheduleTable,
            Meta(
                description=f"a force's [F_x, F_z], each in [-{MAX_FORCE:g}, {MAX_FORCE:g}] [N], or its "
                "schedule {x = [segments], z = [segments]}"
            ),
        ]
        | None
    ) = None

    def __post_init__(self) -> None:
        if isinstance(self.force, ForceScheduleTable):  # peaks and overlaps, named in the file's terms
            check_force_schedule((self.force.x, self.force.z))
        needs = ("mass",) if self.kind == "payload" else ("force",)
        takes = needs if self.kind == "payload" else ("at", "force")
        for name in ("mass", "at", "force"):
            given = getattr(self, name) is not None
            if name in needs and not given:
                raise FieldError(name, f"a {self.kind} entry needs {name}")
            if name not in takes and given:
                raise FieldError(name, f"a {self.kind} entry has no {name} (it has {' and '.join(takes)})")


def refuse_world_in_params(ctx: ErrorContext, raw: dict) -> None:
    """A [params] table with loads, obstacles or contact: they are top-level tables."""
    params = raw.get("params")
    if not isinstance(params, dict):
        return
    for key in WORLD_TABLES:
        if key in params:
            table = f"[[{key}]]" if key != "contact" else f"[{key}]"
            raise ctx.error(
                ("params", key),
                f"{key} is a top-level {table} table of the file, not a key of [params]",
                "",
            )


def world_params(
    ctx: ErrorContext, params: ArmParams, loads: tuple[LoadEntry, ...], obstacles: tuple[Obstacle, ...],
    contact: ContactModel,
) -> ArmParams:  # fmt: skip
    """The [params] table's `ArmParams` with the document's world tables (decoded and checked)."""
    payload = params.payload
    forces: list[PointForce] = []
    for i, entry in enumerate(loads):
        if entry.kind == "payload":
            assert entry.mass is not None
            payload += entry.mass
            continue
        if len(forces) == layout.MAX_LOADS:
            raise ctx.error(("loads", i), f"more than {layout.MAX_LOADS} force entries",
                            f"at most {layout.MAX_LOADS} entries with kind = 'force'")  # fmt: skip
        assert entry.force is not None
        at = entry.at or "tip"
        if isinstance(entry.force, ForceScheduleTable):
            forces.append(PointForce(at=at, schedule=(entry.force.x, entry.force.z)))  # type: ignore[arg-type]
        else:
            forces.append(PointForce(at=at, force=entry.force))  # type: ignore[arg-type]
    if payload > MAX_PAYLOAD:
        raise ctx.error(("loads",), f"params.payload and the payload entries sum to {payload} kg",
                        f"a total tip payload in [0, {MAX_PAYLOAD:g}] kg")  # fmt: skip
    if len(obstacles) > layout.MAX_OBSTACLES:
        raise ctx.error(("obstacles", layout.MAX_OBSTACLES), f"more than {layout.MAX_OBSTACLES} obstacles",
                        f"at most {layout.MAX_OBSTACLES} obstacles")  # fmt: skip
    return dataclasses.replace(
        params, payload=payload, loads=tuple(forces), obstacles=obstacles, contact=contact
    )


def world_document(params: ArmParams) -> dict:
    """The [params] table and the world's tables of a preset document that reads back as ``params``
    (TOML-ready: the payload in params.payload, a table only where the world has something)."""
    table = {k: v for k, v in params.to_dict().items() if v is not None and k not in WORLD_TABLES}
    if table["payload"] == 0.0:
        del table["payload"]
    doc: dict = {"params": table}
    if params.loads:
        doc["loads"] = [{"kind": "force", **load.to_dict()} for load in params.loads]
    if params.obstacles:
        doc["obstacles"] = [obstacle.to_dict() for obstacle in params.obstacles]
    if params.contact != ContactModel():
        doc["contact"] = params.contact.to_dict()
    return doc
