"""The GUI panel: folders of sliders and buttons whose callbacks only post engine commands.

viser runs these callbacks on a thread pool, possibly concurrently, so they
never touch the simulation state: each one turns a widget value into a
command (`engine.SetTau`, `engine.UpdateParams`, ...) and posts it. Writing a
widget's ``.value`` from Python runs its callbacks in the writing thread, so
`ControlPanel.sync_to` sets ``_syncing`` to keep preset loads from echoing
back as commands.
"""

from __future__ import annotations

import math

import numpy as np
import viser

from .. import engine as eng
from ..io.presets import Preset, list_presets, load_preset
from ..io.trajectory_csv import csv_bytes
from ..schedule import CHANNEL_UNITS

TAU_LABELS = tuple(f"tau_{i + 1} [{unit}]" for i, unit in enumerate(CHANNEL_UNITS))
SLIDER_STEPS = 200  # steps across a torque slider's range
MASS_RANGE = (0.05, 10.0)  # [kg]
RADIUS_RANGE = (0.0, 0.1)  # [m]
INPUT_SOURCES = {"sliders": "sliders", "preset schedule": "schedule"}


def _nice_step(span: float) -> float:
    """A round step close to span / SLIDER_STEPS (1, 2 or 5 times a power of ten)."""
    raw = span / SLIDER_STEPS
    exp = math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**exp >= raw:
            return m * 10.0**exp
    return 10.0 ** (exp + 1)


class ControlPanel:
    def __init__(self, server: viser.ViserServer, engine: eng.SimEngine, preset: Preset):
        self._server = server
        self._engine = engine
        self._syncing = False
        gui = server.gui
        self._preset_names = [p.name for p in list_presets()]
        if preset.name not in self._preset_names:
            self._preset_names.append(preset.name)
        self._custom_presets = {preset.name: preset}

        with gui.add_folder("Run"):
            buttons = gui.add_button_group("Simulation", ("Play", "Pause", "Step 10 ms", "Reset"))
            buttons.on_click(self._on_run_button)
            self.speed = gui.add_slider(
                "speed factor [x real time]", min=0.1, max=10.0, step=0.1, initial_value=1.0
            )
            self.speed.on_update(lambda _: self._post(eng.SetSpeed(float(self.speed.value))))
            self.preset = gui.add_dropdown("preset", tuple(self._preset_names), initial_value=preset.name)
            self.preset.on_update(self._on_preset)
            self.input_source = gui.add_dropdown(
                "input source", tuple(INPUT_SOURCES), initial_value="sliders"
            )
            self.input_source.on_update(self._on_input_source)
        with gui.add_folder("Inputs"):
            self.tau = []
            for i, label in enumerate(TAU_LABELS):
                slider = gui.add_slider(label, min=-1.0, max=1.0, step=0.01, initial_value=0.0)
                slider.on_update(lambda _, i=i, s=slider: self._post(eng.SetTau(i, float(s.value))))
                self.tau.append(slider)
            gui.add_button("zero all").on_click(self._on_zero)
        with gui.add_folder("Arm"):
            p = preset.params
            self.mass = gui.add_slider("mass [kg]", *MASS_RANGE, step=0.05, initial_value=p.mass)
            self.mass.on_update(self._on_mass)
            self.radius = gui.add_slider("radius [m]", *RADIUS_RANGE, step=0.001, initial_value=p.radius)
            self.radius.on_update(lambda e: self._update_params(e, radius=float(self.radius.value)))
            self.distribution = gui.add_dropdown(
                "mass distribution", ("uniform", "per_section"), initial_value=p.mass_distribution
            )
            self.distribution.on_update(
                lambda e: self._update_params(
                    e, mass_distribution=self.distribution.value, section_masses=None
                )
            )
            with gui.add_folder("Extensions"):
                vec3 = dict(min=(0.0, 0.0, 0.0), step=1e-4)
                self.stiffness_d = gui.add_vector3("stiffness d1-d3 [N/m]", p.stiffness[:3], **vec3)
                self.stiffness_k = gui.add_vector3("stiffness k1-k3 [N m^3]", p.stiffness[3:], **vec3)
                self.damping_d = gui.add_vector3("damping d1-d3 [N s/m]", p.damping[:3], **vec3)
                self.damping_k = gui.add_vector3("damping k1-k3 [N m^3 s]", p.damping[3:], **vec3)
                self.gravity = gui.add_vector2("gravity g_x, g_z [m/s^2]", p.gravity, step=0.01)
                for handle in (self.stiffness_d, self.stiffness_k):
                    handle.on_update(
                        lambda e: self._update_params(
                            e, stiffness=tuple(self.stiffness_d.value) + tuple(self.stiffness_k.value)
                        )
                    )
                for handle in (self.damping_d, self.damping_k):
                    handle.on_update(
                        lambda e: self._update_params(
                            e, damping=tuple(self.damping_d.value) + tuple(self.damping_k.value)
                        )
                    )
                self.gravity.on_update(lambda e: self._update_params(e, gravity=tuple(self.gravity.value)))
        with gui.add_folder("Data"):
            self.download = gui.add_button("Download CSV")
            self.download.on_click(self._on_download)
            self.recording = gui.add_markdown("")
        self.sync_to(preset)

    # ---- callbacks: only post commands -------------------------------------------------

    def _post(self, command) -> None:
        if not self._syncing:
            self._engine.post(command)

    def _on_run_button(self, event) -> None:
        command = {
            "Play": eng.Play(),
            "Pause": eng.Pause(),
            "Step 10 ms": eng.Step(),
            "Reset": eng.Reset(),
        }[event.target.value]
        self._post(command)

    def _on_input_source(self, _event) -> None:
        source = INPUT_SOURCES.get(self.input_source.value)
        if source is None:
            return
        for slider in self.tau:  # in schedule mode the preset drives the inputs
            slider.disabled = source == "schedule"
        self._post(eng.SetInputSource(source))

    def _on_zero(self, _event) -> None:
        self._post(eng.SetTauVector((0.0,) * 6))
        self._set_quietly(self.tau, [0.0] * 6)

    def _update_params(self, event, **changes) -> None:
        """Check the change against the current parameters, then post it (or tell the user why not)."""
        if self._syncing:
            return
        try:
            self._engine.snapshot().params.replace(**changes)
        except ValueError as exc:
            self._notify(event, "Parameter not changed", str(exc))
            return
        self._post(eng.UpdateParams(changes))

    def _on_mass(self, event) -> None:
        params = self._engine.snapshot().params
        mass = float(self.mass.value)
        changes: dict = {"mass": mass}
        if params.section_masses is not None:  # keep the sections' proportions
            scale = mass / params.mass
            changes["section_masses"] = tuple(m * scale for m in params.section_masses)
        self._update_params(event, **changes)

    def _on_preset(self, event) -> None:
        if self._syncing:
            return
        name = self.preset.value
        if name not in self._preset_names:  # only the offered names: never a path from the browser
            self._notify(event, "Preset not loaded", f"unknown preset {name!r}")
            return
        try:
            preset = self._custom_presets.get(name) or load_preset(name)
        except ValueError as exc:
            self._notify(event, "Preset not loaded", str(exc))
            return
        self._engine.post(eng.LoadPreset(preset))
        self.sync_to(preset)

    def _on_download(self, event) -> None:
        if event.client is None:
            return
        data = csv_bytes(self._engine.trajectory())
        event.client.send_file_download("octarm_trajectory.csv", data, save_immediately=True)

    def _notify(self, event, title: str, body: str) -> None:
        clients = [event.client] if event.client is not None else self._server.get_clients().values()
        for client in clients:
            client.add_notification(title, body, color="yellow", auto_close_seconds=8.0)

    # ---- writing widgets from the server side --------------------------------------------

    def _set_quietly(self, handles, values) -> None:
        self._syncing = True
        try:
            for handle, value in zip(handles, values):
                handle.value = value
        finally:
            self._syncing = False

    def sync_to(self, preset: Preset) -> None:
        """Show a newly loaded preset: slider ranges and values, parameters, input source."""
        self._syncing = True
        try:
            tau0 = preset.schedule(0.0)
            for slider, half_range, value in zip(self.tau, preset.tau_range, tau0):
                half_range = max(float(half_range), abs(float(value)), 1e-12)
                step = _nice_step(2.0 * half_range)
                half_range = step * math.ceil(half_range / step)
                slider.min, slider.max, slider.step = -half_range, half_range, step
                slider.value = float(np.clip(value, -half_range, half_range))
            p = preset.params
            self.mass.max = max(MASS_RANGE[1], 2.0 * p.mass)
            self.mass.value = p.mass
            self.radius.value = p.radius
            self.distribution.value = p.mass_distribution
            self.stiffness_d.value, self.stiffness_k.value = p.stiffness[:3], p.stiffness[3:]
            self.damping_d.value, self.damping_k.value = p.damping[:3], p.damping[3:]
            self.gravity.value = p.gravity
            constant = eng.input_source_for(preset) == "sliders"
            self.input_source.value = "sliders" if constant else "preset schedule"
            for slider in self.tau:
                slider.disabled = not constant
            if self.preset.value != preset.name:
                self.preset.value = preset.name
        finally:
            self._syncing = False
