"""What a fit returns: `FitResult`, its statistics and the fitted preset (a complete TOML document).

The statistics come from the Jacobian J of the scaled residuals at the optimum
(docs/fit.md, "Statistics"): with s^2 = |r|^2 / (N - p) the residual variance,
the covariance is s^2 (J^T J)^-1 (a pseudo-inverse over the directions the
data determine), the standard errors its diagonal's square roots, the
correlations its normalised entries. A parameter the data cannot identify is
one whose column of J is zero, or that lies along a singular vector of the
column-normalised J whose singular value is below `RCOND` times the largest
(the finite-difference Jacobian is not more accurate than that).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import tomli_w

from ..core.preset import Preset
from ..io.presets import PresetError, preset_from_raw
from ..sweeps.keys import plain, set_value
from .unknowns import Unknown

RCOND = 1e-6  # singular values below RCOND * the largest: directions the data do not determine
NULL_SHARE = 0.1  # a parameter whose share of the undetermined directions exceeds this is named
COORDINATES = ("d1", "d2", "d3", "k1", "k2", "k3")
COORDINATE_UNITS = ("m", "m", "m", "1/m", "1/m", "1/m")
_UNITS = {  # per array entry: lengths then curvatures
    "stiffness": ("N/m", "N m^3"),
    "damping": ("N s/m", "N m^3 s"),
    "rest_pose": ("m", "1/m"),
    "q0": ("m", "1/m"),
    "qd0": ("m/s", "1/(m s)"),
}
_SCALAR_UNITS = {
    "mass": "kg", "section_masses": "kg", "radius": "m", "gravity": "m/s^2", "min_length": "m",
    "payload": "kg",
}  # fmt: skip
_WORLD_UNITS = {  # loads[i].*, obstacles[i].*, contact.*
    "mass": "kg", "force": "N", "point": "m", "center": "m", "radius": "m", "stiffness": "N/m",
    "damping": "s/m",
    "slip_velocity": "m/s",
}  # fmt: skip


class FitError(RuntimeError):
    """A fit that cannot be made or finished (the model cannot run, the fitted preset is refused)."""


def unit_of(unknown: Unknown) -> str:
    """The unit of an unknown's value (for labels)."""
    path = unknown.key.path
    if path[0] == "inputs":
        channel = str(path[1])
        return "Hz" if path[-1] == "frequency" else "rad" if path[-1] == "phase" else (
            "N" if channel in ("tau1", "tau2", "tau3") else "N m^2"
        )  # fmt: skip
    if path[0] in ("loads", "obstacles", "contact"):  # a numeric leaf: contact.x, loads[i].x, ...
        return _WORLD_UNITS.get(str(path[1] if path[0] == "contact" else path[2]), "")
    name = str(path[1])
    if name in _UNITS and isinstance(path[-1], int):
        return _UNITS[name][0 if path[-1] < 3 else 1]
    return _SCALAR_UNITS.get(name, "")


@dataclass(frozen=True)
class Identifiability:
    """Standard errors (p,), correlations (p, p), numerical rank, condition number, undetermined keys."""

    standard_errors: np.ndarray
    correlation: np.ndarray
    rank: int
    condition: float
    unidentifiable: tuple[str, ...]


def statistics(jac: np.ndarray, r: np.ndarray, names: list[str]) -> Identifiability:
    """Standard errors, correlations and identifiability from the Jacobian (N, p) and residuals (N,)."""
    n, p = jac.shape
    norms = np.linalg.norm(jac, axis=0)
    seen = norms > 1e-12 * max(norms.max(), np.finfo(float).tiny)
    unseen = set(np.flatnonzero(~seen).tolist())
    cols = np.flatnonzero(seen)
    cov = np.full((p, p), np.nan)
    rank, condition = 0, np.inf
    if cols.size:
        _, s, vt = np.linalg.svd(jac[:, cols] / norms[cols], full_matrices=False)
        keep = s > RCOND * s[0]
        rank = int(keep.sum())
        condition = float(s[0] / s[-1]) if s[-1] > 0 and not unseen else np.inf
        share = (vt[~keep] ** 2).sum(axis=0)  # each column's weight in the undetermined directions
        unseen |= {int(cols[i]) for i in np.flatnonzero(share > NULL_SHARE)}
        variance = float(r @ r) / max(n - p, 1)
        inner = (vt[keep].T / s[keep] ** 2) @ vt[keep]
        cov[np.ix_(cols, cols)] = variance * inner / np.outer(norms[cols], norms[cols])
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    se[list(unseen)] = np.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    for i in unseen:
        corr[i, :] = corr[:, i] = np.nan
    np.fill_diagonal(corr, 1.0)
    return Identifiability(se, corr, rank, condition, tuple(names[i] for i in sorted(unseen)))


def fitted_document(
    raw: dict, unknowns: tuple[Unknown, ...], values: np.ndarray, description: str, inputs_doc: dict | None,
    t_end: float, source: str,
) -> tuple[dict, Preset]:  # fmt: skip
    """The base document with the fitted values (and the record's inputs and duration), checked.

    ``inputs_doc``: the [inputs] table of the record's held inputs (a base's
    [controller] is then dropped: the recorded torques replace it), or None
    to keep the base's schedule. Raises `FitError` if the preset is refused.
    """
    doc = copy.deepcopy(raw)
    for unknown, value in zip(unknowns, values):
        set_value(doc, unknown.key.path, float(value))
    if any(u.key.path[:2] == ("params", "section_masses") for u in unknowns):
        doc["params"]["mass"] = float(sum(doc["params"]["section_masses"]))
    doc["description"] = " ".join(description.split())
    if inputs_doc is not None:
        doc["inputs"] = plain(inputs_doc)
        doc.pop("controller", None)
    run = doc.setdefault("run", {})
    dt = float(run.get("dt", 1e-3))
    intervals = max(1, round(t_end / dt))
    run["t_end"] = intervals * dt
    try:
        preset = preset_from_raw(doc, source, "fitted")
    except PresetError as exc:
        raise FitError(f"the fitted preset is refused: {exc}") from None
    return doc, preset


@dataclass(frozen=True, eq=False)
class FitResult:
    """A fit's outcome. Values and standard errors are in each key's unit (`units`).

    rms_before / rms_after: residual RMS per coordinate d1..k3 [m x3, 1/m x3]
    at the start values and at the fitted ones; sigma: the noise levels the
    residual was weighted with (``noise_source``: "given" or "estimated from the
    data"). t, measured, fitted: the record's times [s] and q, and the fitted
    model's q there. document: the fitted preset's TOML document, preset: it
    read back. interrupted: stopped by Ctrl-C (or a stop request) with the best
    values so far; converged: the optimizer met its tolerances.
    """

    keys: tuple[str, ...]
    units: tuple[str, ...]
    start: np.ndarray
    values: np.ndarray
    standard_errors: np.ndarray
    correlation: np.ndarray
    rank: int
    condition: float
    unidentifiable: tuple[str, ...]
    rms_before: np.ndarray
    rms_after: np.ndarray
    sigma: np.ndarray
    noise_source: str
    converged: bool
    interrupted: bool
    message: str
    evaluations: int
    jacobians: int
    simulations: int
    wall_seconds: float
    kernel_seconds: float
    t: np.ndarray
    measured: np.ndarray
    fitted: np.ndarray
    document: dict
    preset: Preset
    interruption: BaseException | None = None  # the KeyboardInterrupt (or stop request) that ended it

    def value(self, key: str) -> float:
        """The fitted value of ``key``."""
        return float(self.values[self.keys.index(key)])

    def to_toml(self) -> str:
        """The fitted preset as TOML text (`octarm-app simulate` runs it)."""
        return tomli_w.dumps(self.document)

    def summary(self) -> str:
        """A plain-text table: each key's start, fitted value and standard error; the RMS; what is unseen."""
        lines = [f"{'key':<26} {'start':>12} {'fitted':>12} {'std. error':>11}  unit"]
        for key, unit, a, b, se in zip(self.keys, self.units, self.start, self.values, self.standard_errors):
            shown = "unidentif." if not np.isfinite(se) else f"{se:11.3g}"
            lines.append(f"{key:<26} {a:12.6g} {b:12.6g} {shown:>11}  {unit}")
        lines.append(f"{'residual RMS':<26} {'before':>12} {'after':>12} {'noise':>11}")
        for name, unit, a, b, s in zip(
            COORDINATES, COORDINATE_UNITS, self.rms_before, self.rms_after, self.sigma
        ):
            lines.append(f"{name:<26} {a:12.4g} {b:12.4g} {s:11.3g}  {unit}")
        lines.append(
            f"rank {self.rank} of {len(self.keys)}, condition number {self.condition:.3g}; "
            f"noise {self.noise_source}"
        )
        if self.unidentifiable:
            lines.append("the data cannot identify: " + ", ".join(self.unidentifiable))
        lines.append(
            f"{self.evaluations} evaluations + {self.jacobians} Jacobians = {self.simulations} simulations, "
            f"{self.wall_seconds:.2f} s ({self.kernel_seconds:.2f} s simulating); {self.message}"
        )
        return "\n".join(lines)
