"""Running a whole sweep: chunking, resuming, progress, and the summary (`run_sweep`, `sweep`)."""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import numpy as np
import pyarrow as pa

from .._version import __version__
from ..kernels.layout import METHODS, Method
from ..sim.simulate import grid_intervals
from . import results
from .local import DEFAULT_STRATEGY, Strategy, Task, run_local, usable_cores
from .plan import ChunkResult, Plan, run_chunk
from .spec import SweepError, SweepSpec, load_sweep

MAX_CHUNK = 1024  # runs per chunk
CHUNK_SECONDS = 0.25  # aimed-at work per chunk [s]: frequent progress, small loss on a crash
# Rough costs [s], to size chunks (they need not be exact, only the same for the same sweep).
RHS_SECONDS = 1.6e-6  # one right-hand side
SAMPLE_SECONDS = 1e-8  # one output sample of the adaptive summary
GENERIC_SECONDS = 1e-3  # reading and checking a run's preset (generic path)


class ResumeError(SweepError):
    """OUT_DIR holds another sweep's results (or is not a sweep's folder)."""


def chunk_size(plan: Plan) -> int:
    """Runs per chunk: a power of 2 near CHUNK_SECONDS of work, at most MAX_CHUNK.

    The cost of a run is estimated from the right-hand-side evaluations of the
    base preset's run (a count, not a time: the same sweep gets the same
    chunks on any machine, up to a rare power of 2 on the edge).
    """
    samples = grid_intervals(plan.t_end, plan.dt) + 1
    if plan.method == "scipy":
        rhs = 200 * samples
    else:
        pilot = run_chunk(plan, 0, 0, np.zeros((1, len(plan.keys))), base_only=True)
        rhs = max(int(pilot.counts[0, 2]), 1)
    cost = rhs * RHS_SECONDS + samples * SAMPLE_SECONDS + (0.0 if plan.fast else GENERIC_SECONDS)
    return int(2 ** min(math.log2(MAX_CHUNK), max(0, math.floor(math.log2(CHUNK_SECONDS / cost)))))


def _identity(spec: SweepSpec, method: Method, n_runs: int, size: int) -> dict:
    """What must agree for a folder's chunks to be reused: the spec, the base file, the method,
    the run count and the chunking, and the package version."""
    return {
        "spec": spec.document,
        "base": {"source": spec.base.source, "sha256": spec.base_sha256},
        "method": method,
        "runs": n_runs,
        "chunk_size": size,
        "chunks": math.ceil(n_runs / size),
        "version": __version__,
    }


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            out += _differences(x, y, f"{prefix}{key}.")
        elif x != y:
            out.append(f"{prefix}{key}")
    return out


def _prepare(out: Path, identity: dict) -> list:
    """Check that ``out`` is empty, new, or holds this same sweep's results; returns the
    executions its manifest records."""
    manifest = out / results.MANIFEST
    executions: list = []
    if manifest.is_file():
        try:
            old = msgspec.json.decode(manifest.read_bytes())
        except msgspec.DecodeError as exc:
            raise ResumeError(f"{manifest}: not a readable manifest ({exc})") from None
        if not isinstance(old, dict):
            raise ResumeError(f"{manifest}: not a sweep manifest")
        differ = _differences(old.get("resume", {}), identity)
        if differ:
            raise ResumeError(
                f"{manifest}: {out} holds the results of another sweep (it differs in "
                f"{', '.join(differ)}); write to another folder, or delete this one to start again"
            )
        executions = list(old.get("executions", []))
    elif out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ResumeError(f"{out}: exists and is not a sweep's output folder (no {results.MANIFEST})")
    (out / results.CHUNKS).mkdir(parents=True, exist_ok=True)
    return executions


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm  # deferred: only a sweep with a progress bar needs it

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc="sweep",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )


def _execute(plan: Plan, tasks: list[Task], workers: int, scheduler: str | None, strategy: Strategy):
    if scheduler is None:
        return run_local(plan, tasks, workers, strategy)
    from .cluster import run_on_dask  # deferred: dask is optional (the `dask` extra)

    return run_on_dask(plan, tasks, scheduler, workers)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    method: Method | None = None,
    progress: bool = False,
    strategy: Strategy | None = None,
) -> pa.Table:
    """Run a sweep; returns its summary as a pyarrow Table sorted by run (see `sweep`).

    ``strategy``: how to use this machine's cores (`local`); None (default):
    "threads" for the fast path, "processes" for the generic one.
    """
    if method is not None and method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    method = method or spec.base.method
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, method, spec.trajectory_every)
    if strategy is None:
        strategy = DEFAULT_STRATEGY if plan.fast else "processes"
    n_runs = spec.n_runs
    size = chunk_size(plan)
    n_chunks = math.ceil(n_runs / size)
    workers = workers or (usable_cores() if scheduler in (None, "local") else 0)
    identity = _identity(spec, method, n_runs, size)
    key_names = tuple(k.text for k in spec.keys)
    out = None if out_dir is None else Path(out_dir)
    done: set[int] = set()
    execution = {
        "mode": "local" if scheduler is None else "dask",
        "strategy": strategy if scheduler is None else None,
        "workers": workers or None,
        "scheduler": scheduler,
        "method": method,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    manifest = {
        "resume": identity,
        "spec": {"source": spec.source, "document": spec.document},
        "keys": list(key_names),
        "runs": n_runs,
        "version": __version__,
        "executions": [execution],
        "outputs": {"summary": results.SUMMARY, "chunks": results.CHUNKS}
        | ({"trajectories": results.TRAJECTORIES} if spec.trajectory_every else {}),
        "complete": False,
    }
    if out is not None:
        manifest["executions"] = _prepare(out, identity) + [execution]
        if spec.trajectory_every:
            (out / results.TRAJECTORIES).mkdir(exist_ok=True)
        results.clean_temporaries(out)
        done = results.done_chunks(out, n_chunks)
        results.write_json(manifest, out / results.MANIFEST)
    values = spec.values
    tasks: list[Task] = [
        (c, c * size, values[c * size : (c + 1) * size]) for c in range(n_chunks) if c not in done
    ]
    initial = sum(min(size, n_runs - c * size) for c in done)
    in_memory: list[ChunkResult] = []
    bar = _progress(n_runs, initial, progress)
    try:
        stream: Iterator[ChunkResult] = _execute(plan, tasks, workers, scheduler, strategy)
        try:
            for result in stream:
                if out is not None:
                    results.write_chunk(out, key_names, result)
                else:
                    in_memory.append(result)
                bar.update(result.runs.shape[0])
        finally:
            close = getattr(stream, "close", None)
            if close is not None:
                close()
    finally:
        bar.close()
    if out is None:
        tables = [results.summary_table(key_names, r) for r in sorted(in_memory, key=lambda r: r.chunk)]
        return pa.concat_tables(tables) if tables else results.summary_schema(key_names).empty_table()
    table = results.merge(out, key_names, n_chunks)
    manifest["complete"] = True
    results.write_json(manifest, out / results.MANIFEST)
    return table


def sweep(
    spec_or_path: SweepSpec | str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    method: Method | None = None,
    progress: bool = False,
):
    """Run a sweep: every run of a base preset with the sweep's values at its keys.

    Parameters
    ----------
    spec_or_path : SweepSpec, str or path
        A loaded spec (`load_sweep`), a shipped sweep's name, or a sweep file.
    out_dir : str or path, optional
        Folder for summary.parquet, chunks/, trajectories/ and manifest.json
        (docs/sweeps.md). Rerunning into a folder of an interrupted run runs
        only its missing chunks (and refuses a folder of another sweep).
        None (default): nothing is written.
    workers : int, optional
        Cores to use locally (default: all this process may use), or the
        LocalCluster's worker processes with ``scheduler="local"``.
    scheduler : str, optional
        None (default): run on this machine. A Dask scheduler's address
        (``"tcp://host:8786"``), or "local" for a LocalCluster started for this
        sweep (needs the ``dask`` extra).
    method : {"rk4", "adaptive", "implicit", "scipy"}, optional
        Integrator for every run; None (default) takes the base preset's.
    progress : bool, optional
        Show a progress bar on stderr (runs done, runs/s, ETA). Default False.

    Returns
    -------
    pandas.DataFrame or pyarrow.Table
        The summary, one row per run sorted by ``run``: a pandas DataFrame when
        pandas is installed, else a pyarrow Table (same columns). Columns: run,
        one per key (named by it), status ("ok", or why the run stopped or
        was refused), t_final [s] (the last valid sample), d1..k3 and
        d1_dot..k3_dot there, tip_x, tip_z [m], tip_angle [rad],
        kinetic_energy, potential_energy [J], min_section_length [m] and
        t_min_section_length [s] over the samples, steps, rejected_steps,
        rhs_evaluations, wall_time [s].

    Raises
    ------
    SweepError
        If the sweep file is invalid (the message names the file and the key),
        or ``out_dir`` holds another sweep's results (`ResumeError`).
    ValueError
        If ``method`` or ``workers`` is invalid.
    """
    spec = spec_or_path if isinstance(spec_or_path, SweepSpec) else load_sweep(spec_or_path)
    table = run_sweep(spec, out_dir, workers=workers, scheduler=scheduler, method=method, progress=progress)
    try:
        import pandas  # noqa: F401  # deferred: pandas is optional
    except ImportError:
        return table
    return table.to_pandas()
