"""CPU use during a window: the server process by thread group, and Chromium's processes by kind.

Process and thread CPU times (user + system) come from psutil; the time a
thread was runnable but waiting for a CPU comes from schedstat, which psutil
does not read (`common.run_queue_wait`).
"""

from __future__ import annotations

import math
import time

from common import cpu_seconds, process, run_queue_wait, thread_cpu_seconds


def thread_group(name: str) -> str:
    """The group a server thread is counted in, from its Python name."""
    if name == "octarm-engine":
        return "engine thread"
    if name == "MainThread":
        return "publisher (main thread)"
    if name.startswith("bench-"):
        return "benchmark hooks (rpc, poller)"
    if name.startswith("ThreadPoolExecutor"):
        return "viser GUI callback pool"
    if not name:
        return "native threads (no Python name)"
    return "viser server threads (asyncio, websockets)"


def process_kind(proc) -> str:
    """What a process below the benchmark is: the playwright driver, or which Chromium process."""
    name = proc.name()
    if name.startswith("node"):
        return "playwright driver (node)"
    argv = proc.cmdline()
    for arg in argv:
        if arg.startswith("--type="):
            kind = arg[len("--type=") :]
            if kind == "utility":
                for a in argv:
                    if a.startswith("--utility-sub-type="):
                        return "chromium utility " + a.split("=", 1)[1].split(".")[-1]
            return "chromium " + kind
    return "chromium browser" if "chrom" in name else name


def browser_processes(server_pid: int) -> dict[int, tuple[str, float]]:
    """{pid: (kind, CPU seconds)} of this process's descendants outside the server's tree."""
    import psutil  # for its exceptions; deferred like common.process

    server = process(server_pid)
    skip = {server_pid} | {p.pid for p in server.children(recursive=True)}
    found = {}
    for proc in process().children(recursive=True):
        if proc.pid in skip:
            continue
        try:
            with proc.oneshot():
                found[proc.pid] = (process_kind(proc), cpu_seconds(proc))
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass  # ended between the listing and the read
    return found


class CpuMeter:
    """CPU seconds of the server (per thread) and of the browser processes, between two reads."""

    def __init__(self, server):
        self.server = server

    def read(self) -> dict:
        spid = self.server.pid
        proc = process(spid)
        threads = thread_cpu_seconds(proc)
        return {
            "mono": time.monotonic(),
            "server": cpu_seconds(proc),
            "threads": threads,
            "waits": {tid: run_queue_wait(tid, spid) for tid in threads},
            "names": dict(self.server.rpc("threads")),
            "browser": browser_processes(spid),
        }

    @staticmethod
    def diff(a: dict, b: dict) -> dict:
        """CPU seconds between reads a and b: server, by thread group (and their waits), browser by kind."""
        names = {**a["names"], **b["names"]}
        by_group: dict[str, float] = {}
        waits: dict[str, float] = {}
        for tid, cpu in b["threads"].items():
            group = thread_group(names.get(tid, ""))
            by_group[group] = by_group.get(group, 0.0) + cpu - a["threads"].get(tid, 0.0)
            wait = b["waits"].get(tid, math.nan) - a["waits"].get(tid, 0.0)
            if not math.isnan(wait):
                waits[group] = waits.get(group, 0.0) + wait
        by_kind: dict[str, float] = {}
        for pid, (kind, cpu) in b["browser"].items():
            before = a["browser"].get(pid, (kind, 0.0))[1]
            by_kind[kind] = by_kind.get(kind, 0.0) + cpu - before
        return {
            "wall": b["mono"] - a["mono"],
            "server": b["server"] - a["server"],
            "threads": by_group,
            "waits": waits,
            "browser": by_kind,
        }
