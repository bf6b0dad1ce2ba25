"""The first seconds of a server: the page drawn at once, the kernels compiled behind it.

`serve` builds the whole page (every folder, the arm at the preset's initial
pose) before any kernel of the simulation runs; `StartupPanel` then shows in
the Run folder what is being compiled, with a bar that moves with the work
done (`live.compile_progress.CompileProgress`), while `InputHold` keeps every input
disabled until the engine is live. After the arm is live, `compile_the_rest`
compiles the controllers and the readouts' checks in the background, without
holding the engine back (each says so where it shows until it is ready).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from typing import Any

import viser

from ..live import engine as eng

COMPILE_NOTICE_AFTER = 2.0  # [s] of warm-up before "compiling..." is printed (a cache load takes < 1 s)


class StartupPanel:
    """A progress bar and a line in the Run folder while the kernels compile or load."""

    def __init__(self, server: viser.ViserServer, folder: Any, status: Any):
        self._started = time.monotonic()
        self._what = "loading the Numba kernels"
        self._status = status
        with folder:
            self.bar = server.gui.add_progress_bar(0.0, animated=True)
        self.tick()

    def _message(self) -> str:
        seconds = time.monotonic() - self._started
        hint = " (a first start compiles them; later starts load them from the cache)"
        hint = hint if seconds > COMPILE_NOTICE_AFTER else ""
        return (
            f"**Starting the simulation**: {self._what}{hint}... {seconds:.0f} s. "
            "The inputs work as soon as the arm is live."
        )

    def progress(self, fraction: float, what: str) -> None:
        self._what = f"compiling {what}" if fraction < 1.0 else "ready"
        self.bar.value = 100.0 * fraction
        self.tick()

    def tick(self) -> None:
        self._status.content = self._message()

    def remove(self) -> None:
        self.bar.remove()


def input_handles(*owners: object) -> list[Any]:
    """The GUI handles with a ``disabled`` switch among the attributes of ``owners`` (and their lists)."""
    found: list[Any] = []

    def visit(value: object) -> None:
        if isinstance(value, (list, tuple)):
            for item in value:
                visit(item)
        elif type(value).__module__.startswith("viser") and hasattr(value, "disabled"):
            found.append(value)

    for owner in owners:
        for value in vars(owner).values():
            visit(value)
    return found


class InputHold:
    """Disable every input of ``handles`` until `release` (each returns to what it was)."""

    def __init__(self, handles: Iterable[Any]):
        self._held = []
        for handle in handles:
            was = handle.disabled
            try:
                handle.disabled = True
            except AssertionError:  # viser's button groups cannot be disabled: their clicks queue
                continue
            self._held.append((handle, was))

    def release(self) -> None:
        for handle, was in self._held:
            handle.disabled = was
        self._held = []


def in_background(work, stop: threading.Event, tick=None, name: str = "octarm-start"):
    """``work()`` in a thread, waited for here in short sleeps, so that Ctrl-C and ``stop`` are seen at
    once even while Numba compiles (a signal that arrives inside a compile would otherwise only be
    raised after it); returns ``(result, seconds)``, or None if ``stop`` was set meanwhile."""
    start = time.monotonic()
    done = threading.Event()
    outcome: list = []

    def run() -> None:
        try:
            outcome.append((True, work()))
        except BaseException as exc:  # re-raised in the serving thread
            outcome.append((False, exc))
        finally:
            done.set()

    threading.Thread(target=run, name=name, daemon=True).start()
    while not done.wait(0.25):
        if stop.is_set():
            return None
        if tick is not None:
            tick(time.monotonic() - start)
    ok, value = outcome[0]
    if not ok:
        raise value
    return value, time.monotonic() - start


def warm_up_in_background(panel: StartupPanel, stop: threading.Event, controllers: bool) -> float | None:
    """Compile or load the live arm's kernels while the page shows progress; seconds, or None if ``stop``
    was set meanwhile."""
    printed = False

    def tick(seconds: float) -> None:
        nonlocal printed
        panel.tick()
        if not printed and seconds > COMPILE_NOTICE_AFTER:
            print("compiling Numba kernels (first start only; later starts load the cache)...", flush=True)
            printed = True

    done = in_background(
        lambda: eng.warm_up(
            progress=panel.progress, controllers=controllers, diagnostics=False, implicit=False
        ),
        stop,
        tick,
        "octarm-warm-up",
    )
    return None if done is None else done[1]


def compile_the_rest(controllers: bool, on_ready=None) -> threading.Thread:
    """After the arm is live: the controllers (unless compiled already), then the stiff-safe integrator
    and the readouts' checks; ``on_ready(what, seconds)`` as each is ready, seconds counted from this call."""
    if controllers:
        eng.CONTROLLERS_COMPILING.set()  # at once: a law chosen before the thread runs is refused too

    def run() -> None:
        started = time.monotonic()
        if controllers:
            eng.warm_up_controllers()
            if on_ready is not None:
                on_ready("controllers", time.monotonic() - started)
        eng.warm_up_implicit()
        if on_ready is not None:
            on_ready("stiff-safe integrator", time.monotonic() - started)
        eng.warm_up_diagnostics()
        if on_ready is not None:
            on_ready("readouts", time.monotonic() - started)

    thread = threading.Thread(target=run, name="octarm-warm-up-rest", daemon=True)
    thread.start()
    return thread
