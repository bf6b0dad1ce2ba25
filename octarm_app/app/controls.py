"""The GUI panel: widgets built from the declared inputs, callbacks that only post engine commands.

Every widget comes from a declaration in `octarm_app.live.inputs` (label with
unit, range or options, step) and is bound to the engine value it shows. A
callback turns a browser's edit into a command (which checks itself) and
posts it; a refused edit is reported to the browser that made it.

The engine is the truth: `ControlPanel.reconcile` runs in the publisher loop
and, once an edit has been applied and no browser has touched the widget for
`QUIET_SECONDS`, sends the engine's value to every browser. viser broadcasts
a browser's change to the other browsers but never echoes it to the sender,
so after racing edits browsers would otherwise disagree with each other and
with the engine.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import viser

from ..core.control import CONTROLLER_LABELS
from ..core.preset import Preset
from ..live import engine as eng
from ..live.excitation import mode_excitation
from ..live.inputs import (
    CONTROL_MODE,
    CONTROL_OMEGA,
    CONTROL_ZETA,
    EXCITE_MODE,
    INPUT_SOURCE,
    MASS,
    MASS_DISTRIBUTION,
    PYTHON_MODE,
    RADIUS,
    SPEED,
    VECTOR_INPUTS,
    InvalidCommandError,
    NumberInput,
)
from . import firewall
from .downloads import Downloads
from .file_server import FileServer
from .viser_internals import publish_value

log = logging.getLogger(__name__)

QUIET_SECONDS = 0.15  # [s] without edits before a widget is set back to the engine's value
RUN_BUTTONS = ("Play", "Pause", "Step 10 ms", "Reset")
INPUT_SOURCE_LABELS = {"sliders": "sliders", "schedule": "preset schedule"}
CONTROL_MODE_LABELS = {"manual": "manual (torque sliders)", **CONTROLLER_LABELS, PYTHON_MODE: "Python"}
assert tuple(CONTROL_MODE_LABELS) == CONTROL_MODE.options
MAX_TRACKED_COMMANDS = 4096  # command sequence numbers remembered to route notices to their sender


def mode_labels_for(python_controller: str | None) -> dict[str, str]:
    """The Control folder's modes and their labels; the Python one only with a controller (its label)."""
    labels = dict(CONTROL_MODE_LABELS)
    if python_controller is None:
        del labels[PYTHON_MODE]
    else:
        labels[PYTHON_MODE] = f"Python: {python_controller}"
    return labels


@dataclass
class Binding:
    """A widget and the engine value it shows."""

    handle: Any  # a viser GUI input handle
    read: Callable[[eng.Snapshot], object]
    pending_seq: int = 0  # last command posted from this widget
    edited_at: float = -math.inf  # [s, monotonic] last edit by a browser
    dirty: bool = field(default=False)  # a browser may show something else than the server


def _same(a, b) -> bool:
    if isinstance(a, tuple) or isinstance(b, tuple):
        return tuple(a) == tuple(b)
    return a == b


class ControlPanel:
    def __init__(
        self,
        server: viser.ViserServer,
        engine: eng.SimEngine,
        presets: dict[str, Preset],
        files: FileServer | None = None,
    ):
        self._server = server
        self._engine = engine
        self._presets = dict(presets)
        self._bindings: list[Binding] = []
        self._origin: OrderedDict[int, int] = OrderedDict()  # command seq -> client id
        self._origin_lock = threading.Lock()
        self._shown_preset_seq = -1
        gui = server.gui
        snap = engine.snapshot()
        firewall.install(server, self._on_refused)

        with gui.add_folder("Run") as self.run_folder:
            self.status = gui.add_markdown("")
            self.run_buttons = gui.add_button_group("Simulation", RUN_BUTTONS)
            self.run_buttons.on_click(self._guarded(self._on_run_button))
            self.speed = self._slider(SPEED, lambda s: min(s.speed, SPEED.max), lambda v: eng.SetSpeed(v))
            names = tuple(self._presets)
            self.preset = gui.add_dropdown("preset", names, initial_value=snap.preset_name)
            self._bind(self.preset, lambda s: s.preset_name, self._load_preset_command)
            self.input_source = gui.add_dropdown(
                INPUT_SOURCE.label, tuple(INPUT_SOURCE_LABELS.values()), initial_value="sliders"
            )
            by_label = {v: k for k, v in INPUT_SOURCE_LABELS.items()}
            self._bind(
                self.input_source,
                lambda s: INPUT_SOURCE_LABELS[s.input_source],
                lambda v: eng.SetInputSource(by_label.get(v, v) if isinstance(v, str) else repr(v)),
            )
        with gui.add_folder("Control"):
            self.control_status = gui.add_markdown("")
            # The Python mode is offered only when the command line named a controller file.
            mode_labels = mode_labels_for(snap.python_controller)
            self.control_mode = gui.add_dropdown(
                CONTROL_MODE.label, tuple(mode_labels.values()), initial_value=mode_labels["manual"]
            )
            by_mode_label = {v: k for k, v in mode_labels.items()}
            self._bind(
                self.control_mode,
                lambda s: mode_labels[s.control_mode],
                lambda v: eng.SetControlMode(by_mode_label.get(v, v) if isinstance(v, str) else repr(v)),
            )
            self.omega = self._slider(
                CONTROL_OMEGA,
                lambda s: s.control_gains[0],
                lambda v: eng.SetControlGains(v, self._engine.snapshot().control_gains[1]),
            )
            self.zeta = self._slider(
                CONTROL_ZETA,
                lambda s: s.control_gains[1],
                lambda v: eng.SetControlGains(self._engine.snapshot().control_gains[0], v),
            )
            gui.add_markdown("Drag the red target in the scene (x-z plane); the tip follows.")
        with gui.add_folder("Inputs"):
            # While a controller drives, the sliders show its torques (and take no edits).
            self.tau = [
                self._slider(
                    spec,
                    lambda s, i=i: s.tau[i] if s.control_mode != "manual" else s.tau_sliders[i],
                    lambda v, i=i: eng.SetTau(i, v),
                )
                for i, spec in enumerate(snap.tau_inputs)
            ]
            gui.add_button("zero all").on_click(self._guarded(self._on_zero))
        with gui.add_folder("Arm"):
            self.mass = self._slider(MASS, lambda s: s.params.mass, self._mass_command)
            self.radius = self._slider(
                RADIUS, lambda s: s.params.radius, lambda v: eng.UpdateParams({"radius": v})
            )
            self.distribution = gui.add_dropdown(
                MASS_DISTRIBUTION.label,
                MASS_DISTRIBUTION.options,
                initial_value=snap.params.mass_distribution,
            )
            self._bind(
                self.distribution,
                lambda s: s.params.mass_distribution,
                lambda v: eng.UpdateParams({"mass_distribution": v, "section_masses": None}),
            )
            with gui.add_folder("Extensions"):
                self.vectors = [self._vector(vec) for vec in VECTOR_INPUTS]
        with gui.add_folder("Modes"):
            gui.add_markdown("Start the arm swinging in a mode's shape, about its pose under the inputs.")
            self.excite_mode = gui.add_dropdown(
                EXCITE_MODE.label, EXCITE_MODE.options, initial_value=EXCITE_MODE.default
            )
            gui.add_button("Excite").on_click(self._guarded(self._on_excite))
        with gui.add_folder("Data"):
            self.downloads = Downloads(server, engine, files, self._guarded, self.notify)
            self.recording = gui.add_markdown("")
        self.reconcile(snap)

    # ---- building widgets ------------------------------------------------------------

    def slider(self, spec: NumberInput, read, build) -> Any:
        """A slider of another folder (World), bound like this panel's: ``read(snapshot)`` shows the
        engine's value, ``build(value)`` makes the command an edit posts."""
        return self._slider(spec, read, build)

    def guarded(self, callback):
        """``callback`` with its exceptions logged and reported to the browser (`_guarded`)."""
        return self._guarded(callback)

    def _bind(self, handle, read, build: Callable[[object], object]) -> Binding:
        binding = Binding(handle, read)
        self._bindings.append(binding)
        handle.on_update(self._guarded(lambda event: self._on_edit(binding, event, build)))
        return binding

    def _slider(self, spec: NumberInput, read, build) -> Any:
        handle = self._server.gui.add_slider(
            spec.label, min=spec.min, max=spec.max, step=spec.step, initial_value=spec.default
        )
        self._bind(handle, read, build)
        return handle

    def _vector(self, vec) -> Any:
        n = len(vec.entries)
        add = self._server.gui.add_vector3 if n == 3 else self._server.gui.add_vector2
        handle = add(
            vec.label,
            tuple(e.default for e in vec.entries),
            min=tuple(e.min for e in vec.entries),
            max=tuple(e.max for e in vec.entries),
            step=vec.entries[0].step,
        )
        window = slice(vec.start, vec.start + n)

        def build(value):
            full = list(getattr(self._engine.snapshot().params, vec.key))
            full[window] = [e.check(v) for e, v in zip(vec.entries, value)]
            return eng.UpdateParams({vec.key: tuple(full)})

        self._bind(handle, lambda s: getattr(s.params, vec.key)[window], build)
        return handle

    # ---- callbacks: only post commands -------------------------------------------------

    def _guarded(self, callback):
        """A callback that logs and reports its own exceptions instead of losing them in viser's pool."""

        def run(event) -> None:
            try:
                callback(event)
            except Exception as exc:
                log.exception("GUI callback failed")
                self.notify(getattr(event, "client", None), "Internal error", f"{type(exc).__name__}: {exc}")

        return run

    def _on_edit(self, binding: Binding, event, build) -> None:
        if event.client is None:  # written by the server itself
            return
        binding.edited_at = time.monotonic()
        binding.dirty = True
        try:
            command = build(binding.handle.value)
        except InvalidCommandError as exc:
            self.notify(event.client, "Not applied", str(exc))
            return
        seq = self.post_from(event, command)
        if seq is not None:
            binding.pending_seq = seq

    def _on_refused(self, client_id, handle) -> None:
        """The firewall dropped a value from a browser: put its widget back soon, and say why."""
        for binding in self._bindings:
            if binding.handle is handle:
                binding.dirty = True
                binding.edited_at = time.monotonic()
        client = self._server.get_clients().get(client_id)
        label = getattr(handle, "label", "a setting")
        self.notify(client, "Not applied", f"{label}: that value is not allowed here")

    def post_from(self, event, command) -> int | None:
        try:
            seq = self._engine.post(command)
        except InvalidCommandError as exc:
            self.notify(event.client, "Not applied", str(exc))
            return None
        self._remember(seq, event.client_id)
        return seq

    def _remember(self, seq: int, client_id) -> None:
        with self._origin_lock:
            self._origin[seq] = client_id
            while len(self._origin) > MAX_TRACKED_COMMANDS:
                self._origin.popitem(last=False)

    def client_of(self, seq: int):
        """The browser that posted command ``seq``, if it is still connected."""
        with self._origin_lock:
            client_id = self._origin.get(seq)
        return None if client_id is None else self._server.get_clients().get(client_id)

    def _on_run_button(self, event) -> None:
        if event.client is None:
            return
        command = {
            "Play": eng.Play,
            "Pause": eng.Pause,
            "Step 10 ms": eng.Step,
            "Reset": eng.Reset,
        }.get(event.target.value)
        if command is not None:
            self.post_from(event, command())

    def _on_zero(self, event) -> None:
        if event.client is None:
            return
        seq = self.post_from(event, eng.SetTauVector((0.0,) * 6))
        for binding in self._bindings:
            if seq is not None and any(binding.handle is h for h in self.tau):
                binding.pending_seq, binding.dirty = seq, True

    def _on_excite(self, event) -> None:
        if event.client is None:
            return
        snap = self._engine.snapshot()  # the solve runs here, in viser's callback thread, not the engine's
        try:
            command = mode_excitation(snap.params, snap.q, snap.tau, self.excite_mode.value)
        except InvalidCommandError as exc:
            self.notify(event.client, "Not applied", str(exc))
            return
        self.post_from(event, command)

    def _mass_command(self, value):
        params = self._engine.snapshot().params
        mass = MASS.check(value)
        changes: dict = {"mass": mass}
        if params.section_masses is not None:  # keep the sections' proportions
            scale = mass / params.mass
            changes["section_masses"] = tuple(m * scale for m in params.section_masses)
        return eng.UpdateParams(changes)

    def offer_presets(self, presets: dict[str, Preset]) -> None:
        """Offer these presets in the preset dropdown (the start-up fills it once the page is drawn)."""
        self._presets = dict(presets)
        self.preset.options = tuple(self._presets)

    def _load_preset_command(self, name):
        preset = self._presets.get(name) if isinstance(name, str) else None
        if preset is None:  # only the offered names: never a path from the browser
            raise InvalidCommandError(f"unknown preset {name!r}")
        return eng.LoadPreset(preset)

    def notify(self, client, title: str, body: str) -> None:
        clients = [client] if client is not None else list(self._server.get_clients().values())
        for c in clients:
            c.add_notification(title, body, color="yellow", auto_close_seconds=8.0)

    # ---- the engine is the truth ------------------------------------------------------------

    def reconcile(self, snap: eng.Snapshot) -> None:
        """Show the engine's settings: slider ranges of its preset, and every value once edits settle."""
        if snap.preset_seq != self._shown_preset_seq:
            self._shown_preset_seq = snap.preset_seq
            for handle, spec in zip(self.tau, snap.tau_inputs):
                handle.min, handle.max, handle.step = spec.min, spec.max, spec.step
        # The preset's schedule or a controller drives the inputs: the sliders only show them.
        driven = snap.input_source == "schedule" or snap.control_mode != "manual"
        for handle in self.tau:
            if handle.disabled != driven:
                handle.disabled = driven
        if self.input_source.disabled != (snap.control_mode != "manual"):
            self.input_source.disabled = snap.control_mode != "manual"
        now = time.monotonic()
        for b in self._bindings:
            if b.pending_seq > snap.applied_seq or now - b.edited_at < QUIET_SECONDS:
                continue
            value = b.read(snap)
            if b.dirty or not _same(b.handle.value, value):
                publish_value(b.handle, value)
                b.dirty = False
