"""A chunk's runs by the fast path: their parameter vectors, initial states and tables, checked at once.

`fast_inputs` writes each run's values into copies of the base preset's
arrays (one column per key, `keys.Target`) and says, per run, why its preset
would be refused: the same rules, in the same words, as
`io.presets.preset_from_raw` applies one run at a time (a value out of its
key's schema bounds, a section not above min_length, the rules between
`ArmParams` fields). `plan` runs the valid ones on the batch kernel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.limits import first_short_sections, short_section_message
from ..core.params import (
    ArmParams,
    rest_pose_message,
    rest_pose_too_short,
    section_mass_message,
    section_mass_sums,
)
from ..io.presets import preset_context
from ..io.schema import KeyPath, describe_type, out_of_bounds
from ..kernels import layout

if TYPE_CHECKING:
    from collections.abc import Callable

    from .plan import Plan

INVALID = "invalid: "  # prefix of the status of a run whose preset is refused


def _check_fast(plan: Plan, values: np.ndarray, pvecs: np.ndarray, y0s: np.ndarray) -> list[str | None]:
    """Per run, None or why its preset would be refused: the same rules as `preset_from_raw`."""
    ctx = preset_context(plan.name)
    problems: list[str | None] = [None] * values.shape[0]

    def mark(refused: np.ndarray, problem: Callable[[int], tuple[KeyPath, str]]) -> None:
        """Give each refused run without a problem yet the one ``problem(run)`` says (key path, reason)."""
        for r in np.flatnonzero(refused):
            if problems[r] is None:
                problems[r] = INVALID + str(ctx.error(*problem(int(r))))

    for j, key in enumerate(plan.keys):
        x, expected = values[:, j], describe_type(key.leaf)
        mark(
            out_of_bounds(key.leaf, x),
            lambda r, key=key, x=x, expected=expected: (
                key.path,
                f"expected {expected}, got {float(x[r])!r}",
            ),
        )
    swept = {k.path[:2] for k in plan.keys}
    min_length = pvecs[:, layout.P_MIN_LENGTH]
    short = first_short_sections(y0s, min_length)  # as io.presets checks initial.q0
    mark(
        short >= 0,
        lambda r: (
            ("initial", "q0", int(short[r])),
            short_section_message(y0s[r], int(short[r]), "params.min_length", min_length[r]),
        ),
    )
    rest = pvecs[:, layout.P_REST : layout.P_REST + 6]
    mark(  # ArmParams: rest_pose lengths
        rest_pose_too_short(rest, min_length),
        lambda r: (("params", "rest_pose"), rest_pose_message(rest[r], min_length[r])),
    )
    if not plan.derived_section_masses and swept & {("params", "mass"), ("params", "section_masses")}:
        total = pvecs[:, layout.P_MASS]
        sums, off = section_mass_sums(pvecs[:, layout.P_SECTION_MASS : layout.P_SECTION_MASS + 3], total)
        mark(  # ArmParams: section_masses sum to mass
            off,
            lambda r: (("params", "section_masses"), section_mass_message(sums[r], total[r])),
        )
    return problems


def fast_inputs(plan: Plan, values: np.ndarray):
    """(y0s, pvecs, tables, problems) of runs with these values (n, n_keys), by the fast path."""
    n = values.shape[0]
    y0s = np.tile(plan.y0, (n, 1))
    pvecs = np.tile(plan.pvec, (n, 1))
    tables = np.tile(plan.table, (n, 1, 1))
    for j, key in enumerate(plan.keys):
        target = key.target
        if target.kind == "param":
            pvecs[:, target.slot] = values[:, j]
            if target.slot == layout.P_MASS and plan.derived_section_masses:  # as ArmParams._pack
                pvecs[:, layout.P_SECTION_MASS : layout.P_SECTION_MASS + 3] = (values[:, j] / 3.0)[:, None]
            load, offset = divmod(target.slot - layout.P_LOADS, layout.LOAD_SIZE)
            if 0 <= load < layout.MAX_LOADS and offset >= layout.LOAD_CONSTANT:  # in effect, as to_vector
                pvecs[:, target.slot - layout.LOAD_CONSTANT + layout.LOAD_FORCE] = values[:, j]
        elif target.kind == "state":
            y0s[:, target.slot] = values[:, j]
        else:
            tables[:, target.row, target.slot] = values[:, j]
    return y0s, pvecs, tables, _check_fast(plan, values, pvecs, y0s)


def params_of(plan: Plan, values: np.ndarray) -> ArmParams:
    """A fast-path run's ArmParams (the base's with its swept params.* values; it must be valid).

    A swept key of the world's tables (``loads``, ``obstacles``, ``contact``) is not applied: what
    this gives is for `describe_status`, which reads params.min_length only."""
    changes: dict = {}
    for key, value in zip(plan.keys, values):
        if key.target.kind == "param" and key.path[0] == "params":
            name = str(key.path[1])
            if len(key.path) == 3:
                entries = list(changes.get(name, getattr(plan.params, name)))
                entries[int(key.path[2])] = float(value)
                changes[name] = tuple(entries)
            else:
                changes[name] = float(value)
    return plan.params.replace(**changes) if changes else plan.params
