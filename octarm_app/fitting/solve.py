"""`fit`: the model's parameters from a recorded run, by output-error least squares over the simulator.

Single shooting: every evaluation simulates the whole record from the base
preset's initial state (or the fitted one, for ``initial.*`` keys) with the
record's inputs, and `scipy.optimize.least_squares` (trust-region reflective,
within the bounds) minimises the noise-weighted output error. The Jacobian is
forward differences, its p runs in one parallel batch
(`model.RecordModel.jacobian`). docs/fit.md says why single shooting is enough
for the damped arms of this project, and where it is not.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Literal

import numba
import numpy as np
from tqdm import tqdm

from ..core.loads import scheduled_inputs
from ..core.params import ArmParams
from ..core.preset import Preset
from ..core.trajectory import Trajectory
from .model import RecordModel
from .record import FitInputError, Record, estimate_noise, held_schedule, read_record
from .result import FitError, FitResult, fitted_document, statistics, unit_of
from .unknowns import base_document, resolve_unknowns, with_params

InputSource = Literal["auto", "data", "schedule"]
MIN_SIGMA = 1e-9  # [m or 1/m]: the smallest noise level a coordinate is weighted with
DEFAULT_MAX_EVALUATIONS = 100


class _StopRequestedError(Exception):
    """`fit`'s ``should_stop`` said to stop: end like Ctrl-C, with the best values so far."""


def _noise(noise, record: Record) -> tuple[np.ndarray, str]:
    if noise is None:
        sigma, source = estimate_noise(record.t, record.q), "estimated from the data"
    else:
        given = np.asarray(noise, dtype=float).ravel()
        if given.shape == (2,):
            given = np.repeat(given, 3)
        if given.shape != (6,) or not np.all(np.isfinite(given)) or not np.all(given > 0):
            raise FitInputError(
                f"fit: noise: expected 2 numbers > 0 [m, 1/m] (lengths, curvatures) or 6, got {noise!r}"
            )
        sigma, source = given, "given"
    return np.maximum(sigma, MIN_SIGMA), source


def _keys(keys: str | Sequence[str]) -> list[str]:
    items = keys.split(",") if isinstance(keys, str) else list(keys)
    return [k.strip() for k in items if k.strip()]


def fit(
    data: str | os.PathLike | bytes | Trajectory,
    base: str | os.PathLike | Preset,
    keys: str | Sequence[str],
    *,
    start: dict[str, float] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    noise: Sequence[float] | None = None,
    inputs: InputSource = "auto",
    params: ArmParams | None = None,
    max_evaluations: int = DEFAULT_MAX_EVALUATIONS,
    threads: int | None = None,
    progress: bool = False,
    on_progress: Callable[[int, int, float], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> FitResult:
    """Fit the numbers named by ``keys`` so that the model reproduces the measured q of ``data``.

    data: a CSV (path or bytes; this project's, or any with t, d1..d3, k1..k3
    and optionally tau1..tau6) or a Trajectory. base: the preset whose other
    numbers, initial state and (without tau columns) schedule the model uses.
    keys: sweep keys, comma-separated or a list; an array's key fits each entry.
    start: start values by key (default the base's); bounds: (lower, upper) by
    key, inside the schema's. noise: the noise levels [m, 1/m] (2 or 6
    numbers; default estimated from the data). inputs: "data" (the tau
    columns, held between samples), "schedule" (the base preset's) or "auto"
    (the tau columns if the file has them). params: the arm's parameters to
    start from instead of the base preset's (e.g. the live arm's; the fitted
    preset holds them). max_evaluations: residual
    evaluations before giving up (the result then says converged=False).
    threads: Numba threads for the batches (default all; a setting of the
    calling thread only, e.g. to leave a core to the live engine).
    on_progress(evaluations, max_evaluations, cost) is called after each
    evaluation; should_stop() is polled before each.

    Ctrl-C (KeyboardInterrupt) or should_stop() ends the fit with the best
    values so far (``interrupted=True``). Raises `FitInputError` for bad input,
    `FitError` if the model cannot run at the start values.
    """
    t_wall = time.perf_counter()
    if not (isinstance(max_evaluations, int) and max_evaluations >= 1):
        raise FitInputError(f"fit: max_evaluations: expected an integer >= 1, got {max_evaluations!r}")
    if inputs not in ("auto", "data", "schedule"):
        raise FitInputError(f"fit: inputs: expected 'auto', 'data' or 'schedule', got {inputs!r}")
    preset, raw = base_document(base)
    if params is not None:
        preset, raw = with_params(preset, raw, params)
    record = read_record(data, preset.params)
    use_data = inputs == "data" or (inputs == "auto" and record.tau is not None)
    if use_data and record.tau is None:
        raise FitInputError(f"{record.source}: no tau1 .. tau6 columns (needed with inputs='data')")
    if not use_data and preset.controller is not None:
        raise FitInputError(
            f"{preset.source}: the base preset has a [controller], and a fit runs the model open loop: "
            "give the record's tau1 .. tau6 columns (inputs='data')"
        )
    schedule = held_schedule(record.t, record.tau) if use_data and record.tau is not None else preset.schedule
    unknowns = resolve_unknowns(_keys(keys), preset, raw, start, bounds, inputs_from_schedule=not use_data)
    sigma, noise_source = _noise(noise, record)
    table, breaks = scheduled_inputs(
        schedule.table, schedule.breakpoints(float(record.t[-1])), preset.params.loads, float(record.t[-1])
    )
    model = RecordModel(
        unknowns=unknowns,
        t=record.t,
        measured=record.q,
        sigma=sigma,
        y0=np.concatenate([preset.q0, preset.qd0]),
        pvec=preset.params.to_vector(),
        table=np.array(table),
        breaks=breaks,
        derived_section_masses=preset.params.section_masses is None,
        params=preset.params,
    )
    scales = np.array([u.scale for u in unknowns])
    x0 = np.array([u.start for u in unknowns]) / scales
    best: dict = {}
    counts = {"evaluations": 0, "jacobians": 0}
    bar = tqdm(total=max_evaluations, desc="fit", unit="eval", disable=not progress, leave=False)

    def residuals(x: np.ndarray) -> np.ndarray:
        if should_stop is not None and should_stop():
            raise _StopRequestedError
        values = x * scales
        q, ok = model.run_one(values)
        r = model.residuals(q)
        counts["evaluations"] += 1
        if not ok and not best:
            raise FitError(f"the model cannot run at the start values: {model.last_failure}")
        cost = 0.5 * float(r @ r)
        if ok and ("cost" not in best or cost < best["cost"]):
            best.update(cost=cost, values=values.copy(), q=q.copy())
            best.setdefault("q_start", q.copy())
        bar.update(1)
        bar.set_postfix(cost=f"{cost:.4g}")
        if on_progress is not None:
            on_progress(counts["evaluations"], max_evaluations, cost)
        return r

    def jacobian(x: np.ndarray) -> np.ndarray:
        counts["jacobians"] += 1
        try:
            jac, _ = model.jacobian(x * scales)
        except RuntimeError as exc:
            raise FitError(f"the Jacobian cannot be computed: {exc}") from None
        return jac * scales

    from scipy.optimize import least_squares  # here, not at the top: the app's start imports this module

    interruption: BaseException | None = None
    message, converged = "", False
    lower = np.array([u.lower for u in unknowns]) / scales
    upper = np.array([u.upper for u in unknowns]) / scales
    with _numba_threads(threads):
        try:
            solution = least_squares(
                residuals,
                x0,
                jac=jacobian,  # pyright: ignore[reportArgumentType]  (scipy's stubs allow only strings)
                bounds=(lower, upper),
                method="trf",
                max_nfev=max_evaluations,
            )
            converged, message = solution.status > 0, str(solution.message)
        except (KeyboardInterrupt, _StopRequestedError) as exc:
            if not best:
                raise
            interruption = exc
            message = (
                "interrupted: the best values so far" if isinstance(exc, KeyboardInterrupt) else "stopped"
            )
        finally:
            bar.close()
        return _result(
            model, record, preset, raw, unknowns, best, counts, use_data, schedule, noise_source,
            converged, interruption, message, t_wall,
        )  # fmt: skip


@contextlib.contextmanager
def _numba_threads(threads: int | None) -> Iterator[None]:
    """Within the block, this thread's batches use ``threads`` Numba threads (None: leave it)."""
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(min(max(1, int(threads)), numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def _result(
    model, record, preset, raw, unknowns, best, counts, use_data, schedule, noise_source,
    converged, interruption, message, t_wall,
) -> FitResult:  # fmt: skip
    values = best["values"]
    try:
        jac, r = model.jacobian(values)  # at the best values, for the statistics
    except RuntimeError as exc:
        raise FitError(f"the Jacobian at the fitted values cannot be computed: {exc}") from None
    names = [u.name for u in unknowns]
    stats = statistics(jac, r, names)
    fitted_keys = ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values))
    description = f"{preset.name} fitted to {os.path.basename(record.source)}: {fitted_keys}"
    document, fitted_preset = fitted_document(
        raw, unknowns, values, description[:400], schedule.to_dict() if use_data else None,
        float(record.t[-1]), "fitted preset",
    )  # fmt: skip

    def rms(q: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean((q - record.q) ** 2, axis=0))

    return FitResult(
        keys=tuple(names),
        units=tuple(unit_of(u) for u in unknowns),
        start=np.array([u.start for u in unknowns]),
        values=values,
        standard_errors=stats.standard_errors,
        correlation=stats.correlation,
        rank=stats.rank,
        condition=stats.condition,
        unidentifiable=stats.unidentifiable,
        rms_before=rms(best["q_start"]),
        rms_after=rms(best["q"]),
        sigma=model.sigma,
        noise_source=noise_source,
        converged=converged and interruption is None,
        interrupted=interruption is not None,
        message=message,
        evaluations=counts["evaluations"],
        jacobians=counts["jacobians"] + 1,
        simulations=model.simulations,
        wall_seconds=time.perf_counter() - t_wall,
        kernel_seconds=model.kernel_seconds,
        t=record.t + record.t_offset,
        measured=record.q,
        fitted=best["q"],
        document=document,
        preset=fitted_preset,
        interruption=interruption,
    )


__all__ = ["DEFAULT_MAX_EVALUATIONS", "FitError", "FitInputError", "FitResult", "fit"]
