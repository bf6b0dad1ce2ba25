""" "Fit parameters" in the Runs folder: the shown loaded run fitted in a background thread, then applied.

The choice of what to fit is the declared `live.inputs.FIT_CHOICE` (its
options map to sweep keys, `FIT_KEYS`); nothing a browser sends becomes a key,
a path or code. The fit (`octarm_app.fitting`) starts from the live arm's
parameters and the live preset's initial state, with the run's own inputs (its
tau columns, else the preset's schedule), in a daemon thread that leaves one
core to the engine; the engine keeps running. Its progress and result are
shown by `update` (the publisher loop), never from the fit's thread. "Apply
to live arm" posts `UpdateParams` with the fitted fields, which the engine
refuses, with a notice, if a value lies outside the app's sliders.
"""

from __future__ import annotations

import os
import threading
from typing import TYPE_CHECKING

import numpy as np

from ..live import engine as eng
from ..live.inputs import FIT_CHOICE, FIT_KEYS

if TYPE_CHECKING:
    import viser

    from ..fitting import FitResult
    from .runs import RunsPanel

FIT_MAX_EVALUATIONS = 60  # a browser's fit gives up after this many residual evaluations


def _fields(result: FitResult) -> dict:
    """The ArmParams fields the fit changed, whole (as `UpdateParams` takes them), from its preset."""
    params = result.preset.params
    names = {key.split(".")[1].split("[")[0] for key in result.keys}
    return {name: getattr(params, name) for name in sorted(names)}


def result_text(result: FitResult) -> str:
    """The result as a short markdown table: each key's value and standard error, the RMS."""
    lines = ["| key | fitted | std. error |", "|---|---|---|"]
    for key, unit, value, se in zip(result.keys, result.units, result.values, result.standard_errors):
        shown = "not identifiable" if not np.isfinite(se) else f"{se:.3g}"
        lines.append(f"| {key} [{unit}] | {value:.5g} | {shown} |")
    before = ", ".join(f"{x:.3g}" for x in result.rms_before)
    after = ", ".join(f"{x:.3g}" for x in result.rms_after)
    state = "converged" if result.converged else "stopped" if result.interrupted else "not converged"
    return "\n".join(
        [
            *lines,
            "",
            f"{state}; residual RMS d1..k3 [m, 1/m]: before {before}; after {after}",
        ]
    )


class FitPanel:
    """The "Fit parameters" widgets of the Runs folder; ``post(event, command)`` and ``notify`` as there."""

    def __init__(
        self, server: viser.ViserServer, engine: eng.SimEngine, runs: RunsPanel, post, notify
    ) -> None:
        self._engine = engine
        self._runs = runs
        self._post = post
        self._notify = notify
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._status = "Fits the shown run's data: load a run first."
        self._shown_status = ""
        self.result: FitResult | None = None
        gui = server.gui
        self.choice = gui.add_dropdown(FIT_CHOICE.label, FIT_CHOICE.options, initial_value=FIT_CHOICE.default)
        self.start = gui.add_button("Fit parameters")
        self.stop = gui.add_button("Stop fit")
        self.apply = gui.add_button("Apply to live arm")
        self.status = gui.add_markdown(self._status)
        self.start.on_click(self._on_start)
        self.stop.on_click(self._on_stop)
        self.apply.on_click(self._on_apply)

    def running(self) -> bool:
        with self._lock:
            return self._thread is not None and self._thread.is_alive()

    def _set_status(self, text: str) -> None:
        with self._lock:
            self._status = text

    def _on_start(self, event) -> None:
        if event.client is None:
            return
        shown = self._runs.shown_run()
        if shown is None:
            self._notify(event.client, "Not started", "load a run (and show it) first")
            return
        if self.running():
            self._notify(event.client, "Not started", "a fit is running: wait for it, or press Stop fit")
            return
        try:
            choice = FIT_CHOICE.check(self.choice.value)
        except eng.InvalidCommandError as exc:
            self._notify(event.client, "Not started", str(exc))
            return
        run, _ = shown
        self._stop.clear()
        thread = threading.Thread(
            target=self._fit, args=(run.traj, run.name, choice), name="fit", daemon=True
        )
        with self._lock:
            self._thread = thread
            self.result = None
            self._status = f"fitting {choice} to {run.name} ..."
        thread.start()

    def _fit(self, traj, name: str, choice: str) -> None:
        """The fit, in its own thread: the status says how far it is, then its result."""

        def progress(done: int, most: int, cost: float) -> None:
            self._set_status(
                f"fitting {choice} to {name}: evaluation {done} (at most {most}), cost {cost:.4g}"
            )

        # deferred: scipy.optimize loads on the first fit, not at the app's start
        from ..fitting import FitError, FitInputError, fit

        try:
            result = fit(
                traj,
                self._engine.preset,
                list(FIT_KEYS[choice]),
                params=self._engine.snapshot().params,
                max_evaluations=FIT_MAX_EVALUATIONS,
                threads=max(1, (os.cpu_count() or 2) - 1),  # a core for the engine
                on_progress=progress,
                should_stop=self._stop.is_set,
            )
        except (FitInputError, FitError) as exc:
            self._set_status(f"not fitted: {exc}")
            return
        except Exception as exc:  # the panel must say what happened, and the app keeps running
            self._set_status(f"not fitted: {type(exc).__name__}: {exc}")
            return
        with self._lock:
            self.result = result
            self._status = result_text(result)

    def _on_stop(self, event) -> None:
        if event.client is None:
            return
        if not self.running():
            self._notify(event.client, "Nothing to stop", "no fit is running")
            return
        self._stop.set()

    def _on_apply(self, event) -> None:
        if event.client is None:
            return
        with self._lock:
            result = self.result
        if result is None:
            self._notify(event.client, "Not applied", "no fitted parameters yet: press Fit parameters")
            return
        try:
            command = eng.UpdateParams(_fields(result))
        except eng.InvalidCommandError as exc:
            self._notify(event.client, "Not applied", f"a fitted value lies outside the app's sliders: {exc}")
            return
        self._post(event, command)

    def update(self) -> None:
        """Show the latest status (called by the publisher loop)."""
        with self._lock:
            text = self._status
        if text != self._shown_status:
            self._shown_status = text
            self.status.content = text
