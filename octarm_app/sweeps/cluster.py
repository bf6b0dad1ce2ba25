"""Running a sweep's chunks on a Dask cluster: `run_on_dask` (needs ``octarm_app[dask]``).

``scheduler`` is an existing scheduler's address (``tcp://HOST:8786``, from
``dask scheduler``, dask-jobqueue or dask-kubernetes), or "local" for a
`distributed.LocalCluster` started here and closed at the end (``workers``
single-threaded worker processes). Each chunk is one task, `plan.run_chunk`,
submitted with `RETRIES` retries; a worker that dies takes its running task
with it, and the scheduler runs it again elsewhere. Results come back to this
process, which writes them: workers need no shared file system.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator

try:
    import distributed
except ImportError as exc:  # pragma: no cover - the default install has no dask
    raise ImportError(
        f"running a sweep on Dask needs dask.distributed: pip install 'octarm_app[dask]' ({exc})"
    ) from exc

from .local import ChunkRunner, Task
from .plan import ChunkResult, Plan, run_chunk

RETRIES = 3  # a chunk's task is retried this many times (besides the scheduler's own reruns)


def run_on_dask(
    plan: Plan, tasks: list[Task], scheduler: str, workers: int, run: ChunkRunner = run_chunk
) -> Iterator[ChunkResult]:
    """Run the tasks on the cluster at ``scheduler`` ("local": a LocalCluster of ``workers``
    single-threaded processes); yields each chunk's result as it completes. ``run``: the
    function of each task (the tests give one that kills its worker once)."""
    cluster = None
    if scheduler == "local":
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
        )
        address = cluster.scheduler_address
    else:
        address = scheduler
    client = distributed.Client(address, set_as_default=False)
    token = uuid.uuid4().hex[:8]
    futures = []
    try:
        plan_future = client.scatter(plan, broadcast=True, hash=False)
        futures = [
            client.submit(
                run,
                plan_future,
                chunk,
                start,
                values,
                key=f"octarm-chunk-{chunk}-{token}",
                retries=RETRIES,
            )
            for chunk, start, values in tasks
        ]
        for future in distributed.as_completed(futures, loop=client.loop):
            result = future.result()
            future.release()
            yield result
    finally:
        for future in futures:
            future.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
