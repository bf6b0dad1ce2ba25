"""Running a sweep's chunks on this machine: `run_local`.

Three strategies, all over the same `plan.run_chunk`:

- "threads" (the default for the fast path): a thread pool of ``workers``
  threads, each running whole chunks; the batch kernel releases the GIL
  (``nogil``), so the threads run on all cores, with no process to start and
  nothing to pickle;
- "prange": one chunk at a time, its runs spread over Numba's threads
  (`kernels.batch.run_batch_parallel`);
- "processes" (the default for the generic path, whose per-run Python work
  holds the GIL): a `concurrent.futures.ProcessPoolExecutor` (forkserver,
  spawn where that is missing) over chunks; a chunk whose worker process died
  is submitted again (to a new pool) up to `RETRIES` times. Workers load the
  kernels from Numba's cache (cache=True), they do not compile them.

benchmarks/README.md ("Sweeps") has the measurements behind the default.
Results do not depend on the strategy: each run is computed by the same
kernel, alone, by one thread.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Literal

import numpy as np

from .plan import ChunkResult, Plan, run_chunk

Strategy = Literal["threads", "prange", "processes"]
STRATEGIES: tuple[Strategy, ...] = ("threads", "prange", "processes")
DEFAULT_STRATEGY: Strategy = "threads"
RETRIES = 3  # times a chunk is resubmitted after its worker process died

Task = tuple[int, int, np.ndarray]  # (chunk, first run, values (n, n_keys))
ChunkRunner = Callable[[Plan, int, int, np.ndarray], ChunkResult]  # `plan.run_chunk`


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, else os.cpu_count())."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _threads(plan: Plan, tasks: list[Task], workers: int) -> Iterator[ChunkResult]:
    if workers == 1:
        for task in tasks:
            yield run_chunk(plan, *task)
        return
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="octarm-sweep")
    try:
        pending = {pool.submit(run_chunk, plan, *task) for task in tasks}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _prange(plan: Plan, tasks: list[Task], workers: int) -> Iterator[ChunkResult]:
    import numba  # deferred: only this strategy sets Numba's thread count

    previous = numba.get_num_threads()
    numba.set_num_threads(min(workers, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    try:
        for task in tasks:
            yield run_chunk(plan, *task, parallel=True)
    finally:
        numba.set_num_threads(previous)


def _ignore_sigint() -> None:
    """Worker processes leave Ctrl-C to the parent, which stops the pool between chunks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _processes(plan: Plan, tasks: list[Task], workers: int, run: ChunkRunner) -> Iterator[ChunkResult]:
    left = {task[0]: task for task in tasks}
    tries = dict.fromkeys(left, 0)
    while left:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=_context(), initializer=_ignore_sigint)
        broken = False
        try:
            futures: dict[Future, int] = {pool.submit(run, plan, *task): c for c, task in left.items()}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    chunk = futures[future]
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        broken = True
                        tries[chunk] += 1
                        if tries[chunk] > RETRIES:
                            raise RuntimeError(
                                f"chunk {chunk}: its worker process died {tries[chunk]} times"
                            ) from None
                        continue
                    del left[chunk]
                    yield result
                if broken:
                    break
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)


def run_local(
    plan: Plan,
    tasks: list[Task],
    workers: int,
    strategy: Strategy = DEFAULT_STRATEGY,
    run: ChunkRunner = run_chunk,
):
    """Run the tasks on this machine with ``workers`` cores; yields each chunk's result as it completes.

    ``run`` is the function each chunk runs in a worker process ("processes" only; the tests
    give one that kills its process once, to show that the chunk runs again).
    """
    if strategy == "threads":
        return _threads(plan, tasks, workers)
    if strategy == "prange":
        return _prange(plan, tasks, workers)
    if strategy == "processes":
        return _processes(plan, tasks, workers, run)
    raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
