"""Shared pieces of the benchmarks.

- the paper's step-extension scenario and the dynamics targets (bench_dynamics.py,
  bench_soromox.py);
- timing (`best_time`, `interleaved_best`) and formatting (`fmt_time`, `mb`,
  `ratio`, the markdown `Table`, the plain `text_table`);
- the machine: CPU model, cores, load average, versions;
- processes: CPU times, RSS and threads through psutil, a thread's own CPU
  clock, the run-queue wait from schedstat, a periodic `Sampler`, handing freed
  memory back, and starting and ending subprocesses.

Importing this module puts the repository root on sys.path, so that the scripts
run from a checkout where octarm_app is not installed; they import it before
octarm_app.
"""

from __future__ import annotations

import ctypes
import gc
import importlib
import math
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(1, str(REPO))

import numpy as np  # noqa: E402

from octarm_app import ArmParams  # noqa: E402

# The paper's step-extension scenario (MODEL.md, "The paper's numerical experiments" 1).
SCENARIO_PARAMS = ArmParams(mass=1.0, radius=0.03)
Q0 = np.array([0.3, 0.3, 0.3, 1.0, 1.0, 1.0])  # d [m], k [1/m]: bent, theta_i = 0.3 rad
TAU_STEP = np.array([0.0, 0.0, 1e-4, 0.0, 0.0, 0.0])  # tau_3 = 1e-4 N, constant
T_END = 5.0
DT = 1e-3
ADAPTIVE_RTOL = 1e-8
REF_RTOL, REF_ATOL = 1e-12, 1e-14

TARGET_FD_US = 2.5
TARGET_RK4_S = 0.050
TARGET_ADAPTIVE_RTF = 10_000.0
TARGET_NUMPY_SPEEDUP = 100.0


class Table:
    """Rows of (measurement, value, target, result), printed as markdown."""

    def __init__(self):
        self.rows: list[tuple[str, str, str, str]] = []

    def add(self, name: str, value: str, target: str = "", ok: bool | None = None) -> None:
        result = "" if ok is None else ("PASS" if ok else "MISS")
        self.rows.append((name, value, target, result))
        note = f"  [{target}: {result}]" if target else ""
        print(f"  {name}: {value}{note}", file=sys.stderr, flush=True)

    def section(self, title: str) -> None:
        self.rows.append((f"**{title}**", "", "", ""))
        print(f"- {title}", file=sys.stderr, flush=True)

    def render(self) -> str:
        head = ("Measurement", "Value", "Target", "Result")
        widths = [max(len(r[i]) for r in [head, *self.rows]) for i in range(4)]

        def line(cells):
            return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths)) + " |"

        out = [line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
        out += [line(r) for r in self.rows]
        return "\n".join(out)


def best_time(fn, repeats: int, number: int = 1, warmup: int = 1) -> float:
    """Minimum over `repeats` of the mean time of `number` calls of fn() [s]."""
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB"


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}x" if b > 0 and math.isfinite(a) else "n/a"


def interleaved_best(fns: dict, rounds: int, per_round: dict | None = None) -> dict:
    """Minimum time of each fn() [s], measured in interleaved rounds.

    Each round runs every function (``per_round[name]`` times, default once),
    so that a change of the machine's load during the measurement hits all of
    them alike and their ratio stays fair. Functions must be warmed up.
    """
    per_round = per_round or {}
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for name, fn in fns.items():
            for _ in range(per_round.get(name, 1)):
                t0 = time.perf_counter()
                fn()
                best[name] = min(best[name], time.perf_counter() - t0)
    return best


def log(message: str) -> None:
    """Progress on stderr (the tables go to stdout)."""
    print(message, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- the machine


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (or what platform knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> str:
    """The 1 / 5 / 15 minute load averages."""
    try:
        return " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def machine_summary(usable_words: str = "usable") -> str:
    """CPU model, logical cores (and how many this process may use), operating system."""
    cores = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    return (
        f"{cpu_model()}, {cores} logical cores ({usable} {usable_words}), "
        f"{platform.system()} {platform.release()}"
    )


def versions(*modules: str) -> dict[str, str]:
    """{"Python": ..., module: its __version__} for the named modules, in that order."""
    found = {"Python": platform.python_version()}
    for name in modules:
        found[name] = importlib.import_module(name).__version__
    return found


def versions_line(found: dict[str, str]) -> str:
    return ", ".join(f"{name} {version}" for name, version in found.items())


def text_table(headers: list[str], rows: list[list[str]], title: str = "") -> str:
    """A plain-text table with aligned columns (text left, numbers right), under an optional title."""
    cells = [[str(c) for c in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]

    def numeric(text: str) -> bool:
        return bool(text) and (text[0].isdigit() or text[0] in "+-.") and text not in ("-",)

    def line(row: list[str]) -> str:
        parts = [c.rjust(w) if numeric(c) else c.ljust(w) for c, w in zip(row, widths)]
        return "  ".join(parts).rstrip()

    out = [title] if title else []
    out += [line(cells[0]), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells[1:]]
    return "\n".join(out)


# ---------------------------------------------------------------- processes


def process(pid: int | None = None):
    """psutil's handle on a process (this one by default); psutil comes with the `bench` extra."""
    import psutil  # deferred: bench_dynamics.py and bench_soromox.py run without it

    return psutil.Process(pid)


def rss_bytes(pid: int | None = None) -> int:
    """Resident memory of a process (this one by default)."""
    return process(pid).memory_info().rss


def cpu_seconds(proc) -> float:
    """User + system CPU seconds of a psutil process (its own threads, not its children)."""
    times = proc.cpu_times()
    return times.user + times.system


def thread_cpu_seconds(proc) -> dict[int, float]:
    """User + system CPU seconds of each thread of a psutil process, by thread id.

    These are the kernel's per-thread counters in clock ticks (10 ms): enough for
    a window of seconds; a thread's own CPU clock (time.pthread_getcpuclockid)
    counts nanoseconds, but only inside its own process.
    """
    return {t.id: t.user_time + t.system_time for t in proc.threads()}


def run_queue_wait(tid: int, pid: int | str = "self") -> float:
    """Seconds a thread has been runnable but waiting for a CPU (nan where there is no schedstat).

    psutil has no such number: it is the second field of /proc/PID/task/TID/schedstat.
    """
    try:
        return int(Path(f"/proc/{pid}/task/{tid}/schedstat").read_text().split()[1]) * 1e-9
    except (OSError, IndexError, ValueError):
        return math.nan


def named_thread(name: str) -> threading.Thread:
    """The running thread of this process called ``name`` (LookupError if there is none)."""
    for thread in threading.enumerate():
        if thread.name == name and thread.ident is not None:
            return thread
    raise LookupError(f"no running thread named {name!r}")


def thread_cpu(name: str) -> float:
    """CPU seconds (user + system) used so far by the running thread called ``name``.

    Read from the thread's own CPU clock, in nanoseconds: psutil's per-thread
    times are in clock ticks (10 ms), too coarse for the default preset's
    ~30 ms of engine CPU per simulated second.
    """
    return time.clock_gettime(time.pthread_getcpuclockid(named_thread(name).ident))


def thread_wait(name: str) -> float:
    """Seconds the thread called ``name`` has been runnable but waiting for a CPU (nan without schedstat)."""
    return run_queue_wait(named_thread(name).native_id)


def release_memory() -> None:
    """Collect garbage and hand freed heap back to the OS, so that RSS starts from a clean floor."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class Sampler:
    """Calls ``fn()`` every ``period`` seconds in a thread; ``samples`` holds (monotonic, value)."""

    def __init__(self, fn, period: float):
        self.fn, self.period = fn, period
        self.samples: list[tuple[float, object]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-sampler", daemon=True)

    def _run(self) -> None:
        while True:
            self.samples.append((time.monotonic(), self.fn()))
            if self._stop.wait(self.period):
                return

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.samples.append((time.monotonic(), self.fn()))


# The start-up milestones, by the line `python -m octarm_app` prints at each (app/server.py).
APP_MILESTONES = (
    ("open http://", "URL printed"),
    ("arm live", "arm live"),
    ("controllers ready", "controllers ready"),
    ("readouts ready", "readouts ready"),  # the last: what compiles after the arm is live is ready
)


def app_milestone(line: str) -> str | None:
    """The start-up milestone a line of the app's output marks (`APP_MILESTONES`), or None."""
    return next((name for text, name in APP_MILESTONES if text in line), None)


def child_env(**extra: str) -> dict[str, str]:
    """The environment of a benchmark's subprocess: unbuffered output, this checkout importable."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", **extra)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH", "")]))
    return env


def end_process(proc: subprocess.Popen, grace: float = 30.0, terminate_first: bool = False) -> None:
    """Let a subprocess end within ``grace`` seconds (after SIGTERM if ``terminate_first``);
    then SIGTERM, and SIGKILL 10 s later."""
    if terminate_first and proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(grace)
        return
    except subprocess.TimeoutExpired:
        proc.terminate()
    try:
        proc.wait(10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
