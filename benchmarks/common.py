"""Shared pieces of the benchmarks: the scenario, the targets, timing and the table."""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from octarm_app import ArmParams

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
