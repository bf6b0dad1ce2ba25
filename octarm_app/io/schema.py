"""Reading a TOML document against a msgspec schema, and saying precisely what is wrong with it.

A file format of the package (a preset, a sweep file) is a tree of msgspec
Structs and dataclasses whose field annotations are the schema: types, bounds
(``Meta(gt=0)``), allowed values (``Literal``) and a ``description`` per key.
This module reads that schema back (`msgspec.inspect`) to check a parsed
document and to word its errors: an `ErrorContext` names the file, the key
path (``params.stiffness[2]``, ``inputs.tau3[0].kind``) and what the key
allows, on one line. `decode` runs the whole check: `check_raw` (unknown and
missing keys, NaN, infinities, magnitudes above `MAX_MAGNITUDE`) before
msgspec's conversion, and `decode_error` to turn a msgspec error (or a
dataclass's ``__post_init__`` refusal) into the same kind of message.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import msgspec
import msgspec.inspect as mi
import numpy as np

from ..core.limits import MAX_MAGNITUDE
from ..core.params import FieldError
from ..core.schedule import INFINITY_ALLOWED

__all__ = [
    "DocumentError",
    "ErrorContext",
    "KeyPath",
    "Table",
    "allowed",
    "check_raw",
    "child_type",
    "decode",
    "decode_error",
    "describe_type",
    "error_path",
    "format_path",
    "out_of_bounds",
    "show_value",
    "table_fields",
    "unwrap",
    "value_at",
]

KeyPath = tuple[str | int, ...]
"""Table keys and array indices from the document's root: ``("params", "stiffness", 2)``."""

T = TypeVar("T")


class DocumentError(ValueError):
    """A document that the schema refuses; the message names the file, the key and what is allowed."""


class Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):  # subclasses inherit frozen
    """Base of a file's own tables: unknown keys are refused, and a decoded table is immutable."""


# --------------------------------------------------------------------------- the schema, read back


def unwrap(info: mi.Type | None) -> tuple[mi.Type | None, str, dict]:
    """The type under its Meta and ``| None``, with the Meta's description and extra."""
    description, extra = "", {}
    while True:
        if isinstance(info, mi.Metadata):
            description = description or (info.extra_json_schema or {}).get("description", "")
            extra = {**(info.extra or {}), **extra}
            info = info.type
        elif isinstance(info, mi.UnionType) and sum(not isinstance(t, mi.NoneType) for t in info.types) == 1:
            info = next(t for t in info.types if not isinstance(t, mi.NoneType))
        else:
            return info, description, extra


def table_fields(info: mi.Type | None) -> dict[str, mi.Field] | None:
    """A table's fields by key; None if ``info`` is not a table (or a union with one table member,
    as an array or a table: then the table's, which a table value is checked against)."""
    info = unwrap(info)[0]
    if isinstance(info, mi.UnionType):
        tables = [
            t
            for t in map(lambda t: unwrap(t)[0], info.types)
            if isinstance(t, (mi.StructType, mi.DataclassType))
        ]
        info = tables[0] if len(tables) == 1 else None
    if isinstance(info, (mi.StructType, mi.DataclassType)):
        return {f.encode_name: f for f in info.fields}
    return None


def child_type(info: mi.Type | None, key: str | int) -> mi.Type | None:
    """The type at a table key or array index inside ``info``; None where the schema has none."""
    fields = table_fields(info)
    info = unwrap(info)[0]
    if isinstance(key, str):
        return fields[key].type if fields and key in fields else None
    if isinstance(info, mi.UnionType):  # e.g. "tip" or [section, u]: an index is into the array
        arrays = [t for t in info.types if isinstance(unwrap(t)[0], (mi.TupleType, mi.VarTupleType))]
        info = unwrap(arrays[0])[0] if len(arrays) == 1 else None
    if isinstance(info, mi.TupleType):
        return info.item_types[key] if key < len(info.item_types) else None
    if isinstance(info, mi.VarTupleType):
        return info.item_type
    return None


def _alternatives(values: tuple) -> str:
    shown = [repr(v) for v in values]
    return shown[0] if len(shown) == 1 else f"{', '.join(shown[:-1])} or {shown[-1]}"


def allowed(path: KeyPath, schema: mi.Type) -> str:
    """What the key at ``path`` of a ``schema`` document allows: its description, with a Literal's
    values or a table's keys; else the nearest description above it (an array's for its entries)."""
    chain: list[mi.Type | None] = [schema]
    for key in path:
        chain.append(child_type(chain[-1], key))
    tp, description, _ = unwrap(chain[-1])
    if isinstance(tp, mi.LiteralType):
        return ", ".join(filter(None, (description, f"one of {_alternatives(tp.values)}")))
    if not isinstance(tp, mi.UnionType) and (fields := table_fields(tp)) is not None:
        return f"{description or 'a table'}, with keys {', '.join(fields)}"
    for info in reversed(chain):
        if description := unwrap(info)[1]:
            return description
    return ""


def describe_type(info: mi.Type | None, plural: bool = False) -> str:
    """The expected type of a value, as a message says it ("a number > 0", "an array of 6 numbers")."""
    tp = unwrap(info)[0]
    if isinstance(tp, (mi.FloatType, mi.IntType)):
        bounds = ((">", tp.gt), (">=", tp.ge), ("<", tp.lt), ("<=", tp.le))
        return " ".join(
            ["numbers" if plural else "a number"] + [f"{op} {x:g}" for op, x in bounds if x is not None]
        )
    if isinstance(tp, mi.StrType):
        return "strings" if plural else "a string"
    if isinstance(tp, mi.LiteralType):
        return "allowed values" if plural else "an allowed value"
    if isinstance(tp, (mi.TupleType, mi.VarTupleType)):
        array = "arrays" if plural else "an array"
        if isinstance(tp, mi.VarTupleType):
            return f"{array} of {describe_type(tp.item_type, plural=True)}"
        items = {describe_type(t, plural=True) for t in tp.item_types}
        return f"{array} of {len(tp.item_types)} {items.pop() if len(items) == 1 else 'values'}"
    if isinstance(tp, mi.UnionType):
        return " or ".join(describe_type(t, plural) for t in tp.types if not isinstance(t, mi.NoneType))
    if table_fields(tp) is not None:
        return "tables" if plural else "a table"
    return "values" if plural else "a value"


def out_of_bounds(leaf: mi.Type, x: np.ndarray) -> np.ndarray:
    """Which of the numbers ``x`` the schema refuses at a numeric leaf, element-wise: NaN, infinities,
    |x| > MAX_MAGNITUDE, the leaf's Meta bounds, and a fraction where it takes an integer."""
    bad = ~np.isfinite(x) | (np.abs(x) > MAX_MAGNITUDE)
    if isinstance(leaf, (mi.FloatType, mi.IntType)):
        for bound, test in (
            ("gt", np.less_equal),
            ("ge", np.less),
            ("lt", np.greater_equal),
            ("le", np.greater),
        ):
            limit = getattr(leaf, bound)
            if limit is not None:
                bad |= test(x, limit)
    if isinstance(leaf, mi.IntType):
        bad |= x != np.round(x)
    return bad


# --------------------------------------------------------------------------- messages


def show_value(value: Any) -> str:
    """A TOML value for a message; a huge integer by its order of magnitude."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int) and abs(value) >= 10**20:
        sign = "-" if value < 0 else ""
        return f"{sign}~1e{math.floor((value.bit_length() - 1) * math.log10(2))} (an integer)"
    if isinstance(value, (int, float, str)):
        return repr(value)
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return f"a TOML {type(value).__name__}"  # date, time, datetime


def format_path(path: KeyPath) -> str:
    """('inputs', 'tau3', 0, 'kind') -> 'inputs.tau3[0].kind'."""
    text = ""
    for key in path:
        text += f"[{key}]" if isinstance(key, int) else f".{key}" if text else key
    return text


# The path of a msgspec.ValidationError is in its message after this documented suffix, as
# "$.params.stiffness[2]"; the keys in it are the schema's own (unknown keys are refused first).
_AT = " - at `$"


def error_path(exc: msgspec.ValidationError) -> KeyPath:
    """The key path a msgspec.ValidationError names; () for the document itself."""
    text = str(exc)
    if _AT not in text:
        return ()
    path: list[str | int] = []
    for piece in text.rpartition(_AT)[2].rstrip("`").replace("[", ".[").split("."):
        if piece.startswith("["):
            path.append(int(piece.strip("[]")))
        elif piece:
            path.append(piece)
    return tuple(path)


def value_at(raw: Any, path: KeyPath) -> Any:
    """The value at ``path`` of a parsed document (raises KeyError, IndexError or TypeError if none)."""
    for key in path:
        raw = raw[key]
    return raw


class ErrorContext:
    """Builds the errors of one file: ``source`` names it, ``schema`` is its document type
    (`msgspec.inspect.type_info`), and ``error_type`` is the exception each message is raised as."""

    def __init__(self, source: str, schema: mi.Type, error_type: type[DocumentError] = DocumentError):
        self.source = source
        self.schema = schema
        self.error_type = error_type

    def error(self, path: KeyPath, reason: str, allowed_text: str | None = None) -> DocumentError:
        """The error at ``path``: "SOURCE: PATH: REASON (allowed: ...)" on one line; ``allowed_text``
        replaces what the schema says the key allows ("" says nothing)."""
        allowed_text = allowed(path, self.schema) if allowed_text is None else allowed_text
        where = f"{self.source}: {format_path(path)}" if path else self.source
        text = f"{where}: {reason}"
        if allowed_text:
            text += f" (allowed: {allowed_text})"
        return self.error_type(" ".join(text.split()))  # one line


# --------------------------------------------------------------------------- checks


def check_raw(ctx: ErrorContext, value: Any, info: mi.Type | None, path: KeyPath = ()) -> None:
    """Before decoding, by the schema: unknown and missing keys; NaN, infinities (except where the
    schema allows them) and |x| > MAX_MAGNITUDE anywhere."""
    if isinstance(value, dict):
        fields = table_fields(info)
        if fields is not None:
            for key in value:
                if key not in fields:
                    raise ctx.error(path + (key,), "unknown key", f"keys {', '.join(fields)}")
            for key, f in fields.items():
                if f.required and key not in value:
                    raise ctx.error(path + (key,), "required key is missing")
        for key, v in value.items():
            check_raw(ctx, v, child_type(info, key), path + (key,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            check_raw(ctx, v, child_type(info, i), path + (i,))
    elif isinstance(value, float) and not math.isfinite(value):
        if value == math.inf and INFINITY_ALLOWED.items() <= unwrap(info)[2].items():
            return
        raise ctx.error(path, f"{value} is not allowed, numbers must be finite")
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) > MAX_MAGNITUDE:
        raise ctx.error(
            path, f"{show_value(value)} is too large, numbers must have magnitude <= {MAX_MAGNITUDE:g}"
        )


def decode_error(ctx: ErrorContext, exc: msgspec.ValidationError, raw: dict) -> DocumentError:
    """A ValidationError as the context's error: the path from msgspec, the reason from the schema (a
    type or bound the value misses) or from the dataclass check (``__post_init__``) that refused it."""
    path = error_path(exc)
    cause = exc.__cause__
    if isinstance(cause, ValueError):  # raised by a dataclass's __post_init__
        if isinstance(cause, FieldError):
            path += (cause.field,)
        return ctx.error(path, str(cause))
    info: mi.Type | None = ctx.schema
    for key in path:
        info = child_type(info, key)
    try:
        got = f", got {show_value(value_at(raw, path))}"
    except (KeyError, IndexError, TypeError):
        got = ""
    return ctx.error(path, f"expected {describe_type(info)}{got}")


def decode(ctx: ErrorContext, raw: dict, document_type: type[T]) -> T:
    """``raw`` (a parsed TOML document; not modified) as a ``document_type``, checked by `check_raw`
    first; raises the context's error."""
    check_raw(ctx, raw, ctx.schema)
    try:
        return msgspec.convert(raw, document_type)
    except msgspec.ValidationError as exc:
        raise decode_error(ctx, exc, raw) from None
