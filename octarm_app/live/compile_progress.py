"""A first start's progress bar: Numba's compile events weighed by what each compile costs.

A kernel's own compile time grows with its own code and with the code of the
kernels it calls, which Numba links into it and LLVM optimises and emits again
(benchmarks/README.md, "First start"). Measured on a cold warm-up of the live
arm (36 kernels, least squares, R^2 = 0.88): about 2.1e-4 s per byte of a
kernel's bytecode plus 3.6e-5 s per byte of the kernels it links. Counting
compiles instead ran up to 19 % ahead of the time spent, since the largest
kernels (the integrator's, which link the whole dynamics) compile last.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from numba.core import event
from numba.core.dispatcher import Dispatcher

from ..kernels._jit import callees

LINKED_SHARE = 0.17  # a linked byte's cost over an own byte's (3.6e-5 / 2.1e-4)


def _is_inlined(kernel: Dispatcher) -> bool:
    return kernel.targetoptions.get("inline") == "always"


def _callees(kernel: Dispatcher) -> list[Dispatcher]:
    return list(callees(kernel).values())


def _own_bytes(kernel: Dispatcher) -> int:
    """Bytecode compiled as part of ``kernel``: its own and its inlined callees' (copied into it)."""
    size = len(kernel.py_func.__code__.co_code)
    return size + sum(_own_bytes(c) for c in _callees(kernel) if _is_inlined(c))


def compiled_with(roots: Iterable[Any]) -> set[Dispatcher]:  # Dispatchers; type checkers see functions
    """The kernels that compiling ``roots`` compiles: they and every kernel they call, but the inlined
    ones (Numba copies those into their callers)."""
    seen: set[Dispatcher] = set()
    todo = list(roots)
    while todo:
        kernel = todo.pop()
        if kernel in seen:
            continue
        seen.add(kernel)
        todo.extend(_callees(kernel))
    return {k for k in seen if not _is_inlined(k)}


def compile_weight(kernel: Dispatcher) -> float:
    """A kernel's own compile cost, in bytes of its own bytecode (module docstring)."""
    linked = compiled_with(_callees(kernel)) - {kernel}
    return _own_bytes(kernel) + LINKED_SHARE * sum(_own_bytes(k) for k in linked)


class CompileProgress:
    """Reports a warm-up's progress as Numba compiles: ``progress(fraction, what)``.

    ``expected``: the package's kernels a cold warm-up compiles (`compiled_with`
    its root kernels), or None (a warm-up whose bar goes by stage only). The
    fraction is the `compile_weight` of those compiled so far over theirs all,
    so that the bar moves with the time spent and never reaches 1 before the end
    (Numba's own helpers, np.empty's and the like, about 5 % of the time, are
    not weighed); ``what`` names the stage and the function being compiled. A
    warm start compiles nothing and goes straight to 1.
    """

    def __init__(self, progress, expected: set[Dispatcher] | None) -> None:
        self._progress = progress
        self._weights = {k: compile_weight(k) for k in expected} if expected else {}
        self._total = sum(self._weights.values())
        self._stage = ""
        self._done = 0.0
        self._listener = None

    def __enter__(self):
        if self._progress is not None:
            self._listener = _CompileListener(self._compiled)
            event.register("numba:compile", self._listener)
            self._progress(0.0, "starting")
        return self._say

    def __exit__(self, *exc) -> None:
        if self._listener is not None:
            event.unregister("numba:compile", self._listener)
            if exc[0] is None:
                self._progress(1.0, "ready")

    def _say(self, stage: str) -> None:
        self._stage = stage
        self._report("")

    def _compiled(self, kernel: Dispatcher) -> None:
        self._done += self._weights.get(kernel, 0.0)
        self._report(kernel.py_func.__name__)

    def _report(self, name: str) -> None:
        if self._progress is None:
            return
        fraction = 0.0 if not self._total else min(self._done / self._total, 0.99)
        self._progress(fraction, f"{self._stage}: {name}" if name else self._stage)


class _CompileListener(event.Listener):
    def __init__(self, compiled) -> None:
        self._compiled = compiled

    def on_start(self, ev) -> None:
        pass

    def on_end(self, ev) -> None:
        self._compiled(ev.data["dispatcher"])
