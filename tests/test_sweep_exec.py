"""Executing sweeps: the command line (exit codes, signals, resume after a kill), worker processes
that die, and Dask (an in-process cluster, and real worker processes)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from octarm_app import cli, simulate_preset
from octarm_app.sweeps import load_sweep, run_sweep
from octarm_app.sweeps.local import run_local
from octarm_app.sweeps.plan import Plan, run_chunk, summarize
from octarm_app.sweeps.results import CHUNKS, MANIFEST, SUMMARY, WALL_TIME
from octarm_app.sweeps.runner import chunk_size

SMALL = """
base = "paper_step_extension"
[run]
t_end = 1.0
method = "adaptive"
[sweep]
method = "random"
samples = 60
seed = 3
[[sweep.axis]]
key = "params.mass"
range = [0.5, 2.0]
[[sweep.axis]]
key = "inputs.tau3[0].value"
range = [-0.03, 2e-4]
"""

# ~20 ms per run (springs and damping make the adaptive steps short): chunks of 16 runs, ~0.3 s each.
SLOW = """
base = "octarm_interactive"
[run]
t_end = 5.0
method = "adaptive"
[sweep]
method = "grid"
[[sweep.axis]]
key = "inputs.tau4[0].value"
values = [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 2.5, -2.5, 0.5]
[[sweep.axis]]
key = "inputs.tau5[0].value"
values = [-1.0, -0.5, 0.0, 0.5, 1.0, 0.25, -0.25, 0.75, -0.75, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4]
[outputs]
trajectory_every = 0.5
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def cli_command() -> list[str]:
    script = Path(sys.executable).parent / "octarm-app"
    return [str(script)] if script.exists() else [sys.executable, "-m", "octarm_app"]


def comparable(table):
    """Every column but the wall time (which differs between any two executions)."""
    return table.drop_columns([WALL_TIME])


# --------------------------------------------------------------------------- chunking


def test_the_pilot_run_takes_the_sweeps_path_so_a_closed_loop_base_runs_its_controller(tmp_path):
    """Chunks are sized from one run of the base preset (`run_chunk(..., base_only=True)`). It must be
    the run the sweep makes: a base with a [controller] goes the generic path (the batch kernel has no
    controller), so its pilot is the closed loop `simulate_preset` runs, steps and all."""
    spec = load_sweep(
        write(
            tmp_path,
            """
            base = "control_tip_setpoint"
            [run]
            t_end = 0.5
            method = "adaptive"
            [sweep]
            [[sweep.axis]]
            key = "params.mass"
            values = [1.0, 1.5]
            """,
        )
    )
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", None)
    assert not plan.fast, "a [controller] base takes the generic path"
    pilot = run_chunk(plan, 0, 0, np.zeros((1, len(plan.keys))), base_only=True)
    numbers, counts = summarize(simulate_preset(spec.base, method="adaptive"))
    assert pilot.status == ("ok",)
    assert pilot.counts[0].tolist() == counts, "the pilot's steps and rhs evaluations are the closed loop's"
    np.testing.assert_array_equal(pilot.numbers[0], numbers)


# --------------------------------------------------------------------------- command line


def test_cli_exit_codes(tmp_path, capsys):
    spec = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "-o", str(out), "--no-progress", "--method", "rk4"]) == 0
    assert "60 runs" in capsys.readouterr().out
    bad = write(tmp_path, SMALL.replace("params.mass", "params.mas"), "bad.toml")
    assert cli.main(["sweep", str(bad), "-o", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: sweep.axis[0].key: params.mas: unknown key" in err and "Traceback" not in err
    assert cli.main(["sweep", "no_such_sweep", "-o", str(tmp_path / "o3")]) == 2
    assert "unknown sweep 'no_such_sweep'" in capsys.readouterr().err
    # The same folder with another sweep: refused, naming what differs.
    other = write(tmp_path, SMALL.replace("seed = 3", "seed = 4"), "other.toml")
    assert cli.main(["sweep", str(other), "-o", str(out), "--method", "rk4"]) == 2
    assert "sweep.seed" in capsys.readouterr().err
    assert cli.main(["sweep", str(spec), "-o", str(out), "--method", "adaptive"]) == 2
    assert "method" in capsys.readouterr().err.split("differs in")[1]
    assert cli.main(["sweep", str(spec), "-o", str(out), "--workers", "0"]) == 2
    # A folder that is not a sweep's.
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.txt").write_text("x")
    assert cli.main(["sweep", str(spec), "-o", str(tmp_path / "full")]) == 2


def _wait_for_chunks(folder: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while len(list(folder.glob("chunk-*.parquet"))) < n:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the sweep ended ({proc.returncode}) before {n} chunks: {out} {err}")
        assert time.monotonic() < deadline, f"fewer than {n} chunks after {timeout} s"
        time.sleep(0.02)


@pytest.mark.slow
def test_resume_after_sigterm_and_sigkill_equals_an_uninterrupted_run(tmp_path):
    spec_path = write(tmp_path, SLOW)
    spec = load_sweep(spec_path)
    out = tmp_path / "out"
    base = [*cli_command(), "sweep", str(spec_path), "-o", str(out), "--workers", "1", "--no-progress"]
    n_chunks = -(-spec.n_runs // chunk_size(Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", 0.5)))
    assert n_chunks >= 8

    # SIGTERM after a first chunk: exit code 143, the completed chunks stay, nothing half-written.
    proc = subprocess.Popen(base, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_chunks(out / CHUNKS, 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "resume" in err and "Traceback" not in err
    first = sorted(p.name for p in (out / CHUNKS).iterdir())
    assert first and all(not name.startswith(".") for name in first)
    assert not (out / SUMMARY).exists()

    # SIGKILL a resumed run mid-sweep (no chance to clean up).
    proc = subprocess.Popen(base, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_chunks(out / CHUNKS, len(first) + 1, proc)
    proc.kill()
    proc.communicate(timeout=60)
    kept = {p.name for p in (out / CHUNKS).glob("chunk-*.parquet")}
    assert len(first) < len(kept) < n_chunks, (first, kept)

    # Resume to the end: only the missing chunks run.
    before = {name: (out / CHUNKS / name).stat().st_mtime_ns for name in kept}
    done = subprocess.run(base, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert all((out / CHUNKS / name).stat().st_mtime_ns == t for name, t in before.items())

    # An uninterrupted run of the same sweep gives the same files, but for the wall times; it runs
    # through the command line, as the resumed one did.
    fresh = tmp_path / "fresh"
    whole = [*cli_command(), "sweep", str(spec_path), "-o", str(fresh), "--workers", "2", "--no-progress"]
    done = subprocess.run(whole, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    resumed = pq.read_table(out / SUMMARY)
    assert comparable(resumed).equals(comparable(pq.read_table(fresh / SUMMARY)))
    assert resumed.column("run").to_pylist() == list(range(spec.n_runs))
    a = pd.read_parquet(out / "trajectories").sort_values(["run", "t"], ignore_index=True)
    b = pd.read_parquet(fresh / "trajectories").sort_values(["run", "t"], ignore_index=True)
    assert len(a) == spec.n_runs * 11 and a.equals(b)
    summary = pd.read_parquet(out / SUMMARY)  # pandas reads it with no options
    assert (summary["status"] == "ok").all() and summary["run"].is_unique
    assert (out / MANIFEST).read_text().count('"complete": true') == 1


# --------------------------------------------------------------------------- worker processes that die


def die_once(plan, chunk, start, values, marker_dir: str = ""):
    """run_chunk, except that the first process to run chunk 1 dies (a marker file in marker_dir)."""
    marker = Path(marker_dir) / f"died-{chunk}"
    if chunk == 1 and not marker.exists():
        marker.write_text("x")
        os._exit(3)
    return run_chunk(plan, chunk, start, values)


def _tasks(spec, size):
    return [(c, c * size, spec.values[c * size : (c + 1) * size]) for c in range(-(-spec.n_runs // size))]


@pytest.mark.slow
def test_a_chunk_whose_worker_process_died_runs_again(tmp_path):
    spec = load_sweep(write(tmp_path, SMALL))
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", None)
    results = list(
        run_local(plan, _tasks(spec, 10), 2, "processes", run=partial(die_once, marker_dir=str(tmp_path)))
    )
    assert (tmp_path / "died-1").exists()
    runs = np.concatenate([r.runs for r in results])
    assert sorted(runs.tolist()) == list(range(spec.n_runs))  # every run once
    expected = run_chunk(plan, 0, 0, spec.values)
    got = {int(run): i for i, run in enumerate(runs)}
    numbers = np.vstack([r.numbers for r in results])[[got[r] for r in range(spec.n_runs)]]
    assert np.array_equal(numbers, expected.numbers, equal_nan=True)


# --------------------------------------------------------------------------- Dask

distributed = pytest.importorskip("distributed")


def test_dask_in_process_cluster_equals_local(tmp_path):
    spec = load_sweep(write(tmp_path, SMALL))
    local = run_sweep(spec, workers=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as c:
        on_dask = run_sweep(spec, tmp_path / "out", scheduler=c.scheduler_address)
    assert comparable(on_dask).equals(comparable(local))
    assert '"mode": "dask"' in (tmp_path / "out" / MANIFEST).read_text()


@pytest.mark.slow
def test_dask_worker_processes_and_a_worker_that_dies(tmp_path):
    """scheduler="local" starts a LocalCluster of real worker processes; a worker killed while it
    runs a chunk loses nothing: the chunk runs again, and no run appears twice."""
    spec = load_sweep(write(tmp_path, SMALL))
    local = run_sweep(spec, workers=1)
    on_dask = run_sweep(spec, scheduler="local", workers=2)
    assert comparable(on_dask).equals(comparable(local))

    from octarm_app.sweeps.cluster import run_on_dask

    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", None)
    results = list(
        run_on_dask(plan, _tasks(spec, 10), "local", 2, run=partial(die_once, marker_dir=str(tmp_path)))
    )
    assert (tmp_path / "died-1").exists()
    runs = sorted(np.concatenate([r.runs for r in results]).tolist())
    assert runs == list(range(spec.n_runs))
