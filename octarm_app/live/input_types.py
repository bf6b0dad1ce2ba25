"""The kinds of declared live input (`NumberInput`, `ChoiceInput`, `VectorInput`) and the error of a
value outside its declaration; `octarm_app.live.inputs` and `octarm_app.live.world_inputs` declare them."""

from __future__ import annotations

import math
from dataclasses import dataclass


class InvalidCommandError(ValueError):
    """A setting or command with invalid values; the message names the field and what is allowed."""


@dataclass(frozen=True)
class NumberInput:
    """A number the user may set: ``min <= value <= max`` [unit], shown with ``step``."""

    key: str  # the field it sets, e.g. "mass", "stiffness[3]"
    label: str  # GUI label, with the unit
    unit: str
    min: float
    max: float
    step: float
    default: float

    def check(self, value: object) -> float:
        """``value`` as a float, or `InvalidCommandError` naming the field and the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidCommandError(f"{self.key} must be a number, got {value!r}")
        x = float(value)
        if not (math.isfinite(x) and self.min <= x <= self.max):
            raise InvalidCommandError(
                f"{self.key} must be a finite number in [{self.min:g}, {self.max:g}] {self.unit}, got {x!r}"
            )
        return x + 0.0  # -0.0 -> 0.0: one value per setting

    def describe(self) -> dict:
        return {
            "key": self.key,
            "label": self.label,
            "unit": self.unit,
            "min": self.min,
            "max": self.max,
            "step": self.step,
            "default": self.default,
        }


@dataclass(frozen=True)
class ChoiceInput:
    """One of a fixed set of strings."""

    key: str
    label: str
    options: tuple[str, ...]
    default: str

    def check(self, value: object) -> str:
        if not isinstance(value, str) or value not in self.options:
            allowed = ", ".join(repr(o) for o in self.options)
            shown = value if not isinstance(value, str) or len(value) <= 60 else value[:60] + "..."
            raise InvalidCommandError(f"{self.key} must be one of {allowed}, got {shown!r}")
        return value

    def describe(self) -> dict:
        return {"key": self.key, "label": self.label, "options": list(self.options), "default": self.default}


@dataclass(frozen=True)
class VectorInput:
    """Consecutive entries of a vector field shown as one widget (e.g. stiffness d1-d3)."""

    key: str  # the ArmParams field
    label: str  # GUI label, with the unit
    start: int  # index in the field of the first entry
    entries: tuple[NumberInput, ...]
