"""The World folder: payload, obstacles to add and remove, the contact model, and the pull's spring.

Every slider is drawn from its declaration (`octarm_app.live.world_inputs`)
and bound like the other folders' (`ControlPanel.slider`: the engine is the
truth, a browser's edit only posts a command). The buttons post the whole
obstacles tuple with one obstacle added (placed clear of the arm by
`live.world.clear_obstacle`) or the last one removed; "release pull" posts
`EndPull`, and "hold pull on release" (a view setting, not an engine input)
says whether letting go of the pull's handle ends the pull. Obstacles are
moved by their gizmos in the scene and the arm is grabbed by a click on it
(`world_view`).
"""

from __future__ import annotations

import viser

from ..kernels.layout import MAX_OBSTACLES
from ..live import engine as eng
from ..live.world import OBSTACLE_KINDS, clear_obstacle
from ..live.world_inputs import (
    CONTACT_DAMPING,
    CONTACT_FRICTION,
    CONTACT_STIFFNESS,
    PAYLOAD,
    PULL_MAX_FORCE,
    PULL_STIFFNESS,
)
from .controls import ControlPanel
from .world_view import ARROW_METRES_PER_NEWTON

HELP = (
    "Click the arm to pull it: drag the magenta handle, the point follows on a spring "
    f"(at most {PULL_MAX_FORCE:g} N). Drag an obstacle by its gizmo. Arrows: "
    f"{100 * ARROW_METRES_PER_NEWTON:g} cm per N."
)


class WorldPanel:
    """The World folder's widgets; their callbacks only post engine commands."""

    def __init__(self, server: viser.ViserServer, engine: eng.SimEngine, controls: ControlPanel):
        self._engine = engine
        self._controls = controls
        gui = server.gui
        guarded = controls.guarded
        with gui.add_folder("World", expand_by_default=False):
            gui.add_markdown(HELP)
            self.payload = controls.slider(
                PAYLOAD, lambda s: s.params.payload, lambda v: eng.UpdateParams({"payload": v})
            )
            self.add_buttons = []
            for kind in OBSTACLE_KINDS:
                button = gui.add_button(f"add {kind}")
                button.on_click(guarded(lambda event, kind=kind: self._on_add(event, kind)))
                self.add_buttons.append(button)
            self.remove = gui.add_button("remove obstacle")
            self.remove.on_click(guarded(self._on_remove))
            self.contact = [
                controls.slider(
                    spec,
                    lambda s, name=name: getattr(s.params.contact, name),
                    lambda v, name=name: self._contact_command(name, v),
                )
                for name, spec in (
                    ("stiffness", CONTACT_STIFFNESS),
                    ("damping", CONTACT_DAMPING),
                    ("friction", CONTACT_FRICTION),
                )
            ]
            self.pull_stiffness = controls.slider(
                PULL_STIFFNESS, lambda s: s.pull_stiffness, lambda v: eng.SetPullStiffness(v)
            )
            self.hold = gui.add_checkbox(
                "hold pull on release",
                False,
                hint="off: letting go of the pull's handle ends the pull; on: it keeps pulling until "
                "'release pull'",
            )
            self.release = gui.add_button("release pull")
            self.release.on_click(guarded(self._on_release))

    def _contact_command(self, name: str, value) -> eng.UpdateParams:
        contact = self._engine.snapshot().params.contact.to_dict()
        contact[name] = value
        return eng.UpdateParams({"contact": contact})

    def _on_add(self, event, kind: str) -> None:
        if event.client is None:
            return
        snap = self._engine.snapshot()
        obstacles = snap.params.obstacles
        if len(obstacles) >= MAX_OBSTACLES:
            self._controls.notify(event.client, "Not applied", f"at most {MAX_OBSTACLES} obstacles")
            return
        new = clear_obstacle(kind, snap.q, snap.params)
        self._controls.post_from(event, eng.UpdateParams({"obstacles": (*obstacles, new)}))

    def _on_remove(self, event) -> None:
        if event.client is None:
            return
        obstacles = self._engine.snapshot().params.obstacles
        if not obstacles:
            self._controls.notify(event.client, "Not applied", "there is no obstacle to remove")
            return
        self._controls.post_from(event, eng.UpdateParams({"obstacles": obstacles[:-1]}))

    def _on_release(self, event) -> None:
        if event.client is None:
            return
        self._controls.post_from(event, eng.EndPull())
