"""Key paths of a preset's TOML document (``params.mass``, ``inputs.tau3[0].value``) and where they land.

A swept key must name a numeric leaf of the base preset: one its file holds,
or one the preset schema (`octarm_app.io.presets`) allows with a default (a
``[params]`` field absent from the file). The schema is read (`io.schema`), not copied: a
table a later version adds to presets (e.g. ``[controller]``) is sweepable
as soon as the schema has it.

Each key also gets a `Target`: where its value lands in what the kernels
take. The fast path (`octarm_app.sweeps.fast_inputs`) writes a run's values straight
into its parameter vector, initial state or schedule table (the world too:
``params.payload``, ``loads[0].force[1]``, ``loads[0].at[1]``,
``obstacles[1].center[0]``, ``obstacles[1].radius``, ``contact.stiffness``,
`_world_target`); every other key
(``run.*``, ``sliders.*``, a segment's ``start``/``end``/``rise``, a plane's
normal, tables the fast path does not know) is "generic": the run's document is edited and read
through `io.presets.preset_from_raw`.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass
from typing import Any, Literal

import msgspec
import msgspec.inspect as mi

from ..io.presets import PRESET_SCHEMA
from ..io.schema import ErrorContext, KeyPath, child_type, format_path, table_fields, unwrap
from ..io.world_tables import WORLD_TABLES
from ..kernels import layout

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*)*")

# ArmParams fields -> first slot in the parameter vector (`kernels.layout`).
PARAM_SLOTS = {
    "mass": layout.P_MASS,
    "radius": layout.P_RADIUS,
    "section_masses": layout.P_SECTION_MASS,
    "stiffness": layout.P_STIFFNESS,
    "rest_pose": layout.P_REST,
    "damping": layout.P_DAMPING,
    "gravity": layout.P_GRAVITY,
    "min_length": layout.P_MIN_LENGTH,
    "payload": layout.P_PAYLOAD,  # fast only as the tip's one payload (`_world_target`)
}
# [contact] fields -> their slot (fast only with obstacles: without, the vector holds zeros there).
CONTACT_SLOTS = {
    "stiffness": layout.P_CONTACT_STIFFNESS,
    "damping": layout.P_CONTACT_DAMPING,
    "friction": layout.P_FRICTION,
    "slip_velocity": layout.P_SLIP_VELOCITY,
    "points_per_section": layout.P_CONTACT_POINTS,
}
# Segment fields the fast path writes into the schedule table; start, end and rise move
# breakpoints or are checked against each other, so they take the generic path.
SEGMENT_COLUMNS = {
    "value": layout.COL_VALUE,
    "end_value": layout.COL_END_VALUE,
    "amplitude": layout.COL_AMPLITUDE,
    "frequency": layout.COL_FREQUENCY,
    "phase": layout.COL_PHASE,
}

TargetKind = Literal["param", "state", "table", "generic"]


@dataclass(frozen=True)
class Target:
    """Where a key's value lands.

    kind: "param" (``slot`` in the parameter vector), "state" (``slot`` in
    y0 = [q0, qd0]), "table" (``row``, ``slot`` = column of the schedule
    table), or "generic" (the run's document is edited and parsed).
    """

    kind: TargetKind
    slot: int = -1
    row: int = -1


@dataclass(frozen=True)
class Key:
    """A resolved key: its text, path, leaf type (for the bounds) and target."""

    text: str
    path: KeyPath
    leaf: Any  # msgspec.inspect.Type of the value
    target: Target


def parse_path(text: str) -> KeyPath | None:
    """'inputs.tau3[0].value' -> ('inputs', 'tau3', 0, 'value'); None if it is not a key path."""
    if not _KEY.fullmatch(text):
        return None
    path: list[str | int] = []
    for part in text.split("."):
        name, *indices = part.split("[")
        path.append(name)
        path.extend(int(i.rstrip("]")) for i in indices)
    return tuple(path)


def plain(value: Any) -> Any:
    """A value as a TOML document (or JSON) holds it: tables as dicts, arrays as lists."""
    value = msgspec.to_builtins(value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def _schema_default(field: mi.Field) -> Any:
    if field.default is not msgspec.NODEFAULT:
        return plain(field.default)
    if field.default_factory is not msgspec.NODEFAULT:
        return plain(field.default_factory())
    return None


def materialize(raw: dict, path: KeyPath) -> Any:
    """The value at ``path`` of a preset document, with schema defaults where the document has none.

    Raises LookupError with the reason when there is no such value.
    """
    node: Any = raw
    info: mi.Type | None = PRESET_SCHEMA
    for depth, key in enumerate(path):
        here = format_path(path[:depth]) or "the document"
        if isinstance(key, str):
            fields = table_fields(info)
            if not isinstance(node, dict) or fields is None:
                raise LookupError(f"{here} is not a table")
            if key not in fields:
                raise LookupError(f"unknown key (allowed: keys {', '.join(fields)})")
            if key in node:
                node = node[key]
            else:
                node = _schema_default(fields[key])
                if node is None:
                    raise LookupError(
                        f"the base preset has no {format_path(path[: depth + 1])} and it has no default"
                    )
        else:
            if not isinstance(node, (list, tuple)):
                raise LookupError(f"{here} is not an array")
            if key >= len(node):
                raise LookupError(f"{here} has {len(node)} entries (indices 0..{len(node) - 1})")
            node = node[key]
        info = child_type(info, key)
    return node


def set_value(raw: dict, path: KeyPath, value: float) -> None:
    """Set ``path`` of a preset document in place, filling absent tables and arrays from the schema."""
    node: Any = raw
    for depth, key in enumerate(path[:-1]):
        if isinstance(key, str) and key not in node:
            node[key] = copy.deepcopy(materialize(raw, path[: depth + 1]))
        node = node[key]
    node[path[-1]] = value


def _payload_sources(raw: dict) -> int:
    params, loads = raw.get("params", {}), raw.get("loads", [])
    return ("payload" in params) + sum(isinstance(e, dict) and e.get("kind") == "payload" for e in loads)


def _world_target(raw: dict, path: KeyPath) -> Target:
    """The slot of a world key (``params.payload``, ``loads[i].*``, ``obstacles[i].*``, ``contact.*``),
    where the vector holds the value as it is; "generic" where it does not (a payload that sums with
    another, a load's section, a plane's normal: it is normalized)."""
    head, n = path[0], len(path)
    if path == ("params", "payload"):
        alone = _payload_sources(raw) - ("payload" in raw.get("params", {})) == 0
        return Target("param", layout.P_PAYLOAD) if alone else Target("generic")
    if head == "contact" and n == 2 and path[1] in CONTACT_SLOTS and raw.get("obstacles"):
        return Target("param", CONTACT_SLOTS[str(path[1])])
    if head not in ("loads", "obstacles") or n < 3 or not isinstance(path[1], int):
        return Target("generic")
    i, name, index = path[1], path[2], path[3] if n == 4 else None
    entries = raw.get(str(head), [])
    entry = entries[i]
    if head == "loads" and entry.get("kind") == "payload" and path[2:] == ("mass",):
        alone = _payload_sources(raw) == 1
        return Target("param", layout.P_PAYLOAD) if alone else Target("generic")
    if head == "loads" and entry.get("kind") == "force" and isinstance(index, int):
        row = layout.P_LOADS + layout.LOAD_SIZE * sum(e.get("kind") == "force" for e in entries[:i])
        if name == "force":  # its constant part: `kernels.inputs.inputs_at` puts it in effect
            return Target("param", row + layout.LOAD_CONSTANT + index)
        if name == "at" and index == 1:
            return Target("param", row + 1)
    if head == "obstacles":
        row = layout.P_OBSTACLES + layout.OBSTACLE_SIZE * i
        if name in ("center", "point") and isinstance(index, int):
            return Target("param", row + 1 + index)
        if name == "radius" and n == 3:
            return Target("param", row + 3)
    return Target("generic")


def _target(raw: dict, path: KeyPath) -> Target:
    if path[0] in WORLD_TABLES or path == ("params", "payload"):
        return _world_target(raw, path)
    if len(path) == 3 and path[0] == "params" and path[1] in PARAM_SLOTS and isinstance(path[2], int):
        return Target("param", PARAM_SLOTS[path[1]] + path[2])
    if len(path) == 2 and path[0] == "params" and path[1] in PARAM_SLOTS:
        return Target("param", PARAM_SLOTS[path[1]])
    if len(path) == 3 and path[0] == "initial" and path[1] in ("q0", "qd0") and isinstance(path[2], int):
        return Target("state", path[2] + (0 if path[1] == "q0" else layout.N_DOF))
    if (
        len(path) == 4
        and path[0] == "inputs"
        and path[1] in layout.CHANNEL_NAMES
        and isinstance(path[2], int)
        and path[3] in SEGMENT_COLUMNS
    ):
        channel = layout.CHANNEL_NAMES.index(str(path[1]))
        inputs = raw.get("inputs", {})
        before = sum(len(inputs.get(name, ())) for name in layout.CHANNEL_NAMES[:channel])
        return Target("table", SEGMENT_COLUMNS[str(path[3])], before + path[2])
    return Target("generic")


def resolve(ctx: ErrorContext, where: KeyPath, text: str, raw: dict) -> Key:
    """The `Key` for ``text`` in a base preset's document ``raw``; ``where`` is the spec's key path
    (for the error, which names the sweep file through ``ctx``)."""
    path = parse_path(text)
    if path is None:
        raise ctx.error(
            where, f"{text!r} is not a key path", "e.g. params.mass, initial.q0[2], inputs.tau3[0].value"
        )
    if path[0] == "params" and len(path) > 1 and path[1] in WORLD_TABLES:
        raise ctx.error(where, f"{text}: the world is not in [params]", f"e.g. {format_path(path[1:])}")
    try:
        value = materialize(raw, path)
    except LookupError as exc:
        raise ctx.error(where, f"{text}: {exc}", "a numeric key of the base preset") from None
    info: mi.Type | None = PRESET_SCHEMA
    for key in path:
        info = child_type(info, key)
    leaf = unwrap(info)[0]
    if (
        not isinstance(leaf, (mi.FloatType, mi.IntType))
        or isinstance(value, bool)
        or not isinstance(value, (int, float))
    ):
        shown = (
            "a table" if isinstance(value, dict) else "an array" if isinstance(value, list) else repr(value)
        )
        raise ctx.error(where, f"{text} is not a number in the base preset (it is {shown})", "a numeric key")
    return Key(text, path, leaf, _target(raw, path))
