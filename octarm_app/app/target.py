"""The controller's target in the scene: a gizmo to drag in the x-z plane, and the tip's recent path.

The gizmo is a viser transform control restricted to the motion plane (x and
z arrows and the x-z square, no rotation). Dragging it only posts a
`SetTarget` command; the engine's controller does the rest. Poses from the
browser pass `firewall.install_pose_filter` first: a pose outside the
declared target range or not finite is dropped before viser stores or echoes
it, and an accepted one is projected onto the plane (y = 0, no rotation).
The gizmo shows whenever a controller runs, at the engine's target (which
moves by itself on a preset's circle path), except while a browser drags it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import viser

from ..kernels.layout import SAMPLE_OUTPUTS
from ..live import engine as eng
from ..live.inputs import TARGET_X, TARGET_Z, InvalidCommandError
from . import firewall

GIZMO = "/control/target"
TARGET_COLOR = (220, 40, 40)
PATH_COLOR = (60, 110, 200)
PATH_SECONDS = 3.0  # [s] of simulated time of the tip's path drawn
PATH_SEGMENTS = 150  # drawn with a fixed count: viser keeps a segment colour array of the first size
DRAG_QUIET_SECONDS = 0.3  # [s] after a browser's last drag update before the server moves the gizmo
_TIP_X = SAMPLE_OUTPUTS.start  # tip x, tip z columns of a recorded row
_TIP_Z = SAMPLE_OUTPUTS.start + 1
_IDENTITY = (1.0, 0.0, 0.0, 0.0)


def plane_pose(name: str, position: tuple, wxyz: tuple) -> tuple[tuple, tuple] | None:
    """The pose the target gizmo keeps for a browser's drag: on the x-z plane, unrotated; None if refused."""
    if name != GIZMO or len(position) != 3 or len(wxyz) != 4:
        return None
    x, _, z = position
    for value, spec in ((x, TARGET_X), (z, TARGET_Z)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None
        if not spec.min <= value <= spec.max:
            return None
    return (float(x), 0.0, float(z)), _IDENTITY


TARGET_LIMITS = ((TARGET_X.min, TARGET_X.max), (0.0, 0.0), (TARGET_Z.min, TARGET_Z.max))  # [m] x, y, z


def plane_handle(scene, name: str, scale: float, limits: tuple, **props) -> viser.TransformControlsHandle:
    """A gizmo that moves only in the motion plane: x and z arrows and the x-z square, no rotation,
    within ``limits`` (x, y, z ranges [m]; y held at 0), drawn over the arm; ``props`` as viser takes."""
    return scene.add_transform_controls(
        name,
        scale=scale,
        active_axes=(True, False, True),
        disable_rotations=True,
        translation_limits=limits,
        depth_test=False,
        **props,
    )


class TargetControl:
    """The target gizmo and the tip's path; ``post(event, command)`` sends a command from a browser."""

    def __init__(self, server: viser.ViserServer, post: Callable, notify: Callable) -> None:
        self._post = post
        self._notify = notify
        self._server = server
        scene = server.scene
        self._dragged_at = -math.inf
        start = (TARGET_X.default, 0.0, TARGET_Z.default)
        self.gizmo = plane_handle(scene, GIZMO, 0.18, TARGET_LIMITS, position=start, visible=False)
        scene.add_icosphere(f"{GIZMO}/marker", radius=0.012, color=TARGET_COLOR)
        self.gizmo.on_update(self._on_drag)
        firewall.install_pose_filter(server, plane_pose, self._on_refused, lambda name: name == GIZMO)
        self.path = scene.add_line_segments(
            "/control/tip_path",
            np.zeros((PATH_SEGMENTS, 2, 3), dtype=np.float32),
            colors=PATH_COLOR,
            thickness=2.0,
            thickness_units="screen",
        )

    def _on_drag(self, event) -> None:
        if event.client is None:
            return
        self._dragged_at = time.monotonic()
        x, _, z = (float(v) for v in event.target.position)
        try:
            command = eng.SetTarget(x, z)
        except InvalidCommandError as exc:  # the pose filter already refuses these; defence in depth
            self._notify(event.client, "Not applied", str(exc))
            return
        self._post(event, command)

    def _on_refused(self, client_id, name) -> None:
        self._dragged_at = -math.inf  # put the gizmo back at the engine's target at once
        client = self._server.get_clients().get(client_id)
        self._notify(
            client, "Not applied", "the target must stay in the motion plane, within 5 m of the base"
        )

    def update(self, snap: eng.Snapshot) -> None:
        """Show the gizmo at the engine's target while a controller runs (call inside server.atomic())."""
        active = snap.target is not None
        if self.gizmo.visible != active:
            self.gizmo.visible = active
        if not active or time.monotonic() - self._dragged_at < DRAG_QUIET_SECONDS:
            return
        assert snap.target is not None
        x, z = snap.target
        if not np.allclose(self.gizmo.position, (x, 0.0, z), rtol=0.0, atol=1e-6):
            self.gizmo.position = (x, 0.0, z)
            self.gizmo.wxyz = _IDENTITY

    def update_path(self, rows: np.ndarray) -> None:
        """Draw the tip's path through recorded rows (the last `PATH_SECONDS`)."""
        if rows.shape[0] < 2:
            return
        pick = np.linspace(0, rows.shape[0] - 1, PATH_SEGMENTS + 1).round().astype(int)
        points = np.zeros((PATH_SEGMENTS + 1, 3), dtype=np.float32)
        points[:, 0] = rows[pick, _TIP_X]
        points[:, 2] = rows[pick, _TIP_Z]
        self.path.points = np.stack([points[:-1], points[1:]], axis=1)
