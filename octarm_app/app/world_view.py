"""The arm's world in the scene: obstacles with their gizmos, contact force arrows, and the pull.

Each obstacle of the engine's parameters is a transform control in the
motion plane (x and z arrows and the x-z square, no rotation) with its shape
as a child: a plane is a thin translucent slab across the view whose face
passes through the plane's point, a disc a cylinder along y (the bending
axis). Dragging one posts the whole obstacles tuple with that obstacle moved
(`UpdateParams`); the engine is the truth, and the nodes follow its
parameters (rebuilt when an obstacle is added, removed or changes shape).

Contact arrows: one per obstacle in contact, from the force-weighted centre
of its contact along its total force on the arm, `ARROW_METRES_PER_NEWTON`
long per newton; the engine computes them (`live.world`), the view only draws.

The pull: a click on the live arm's tube gives a ray; where it crosses the
motion plane the engine's geometry (`live.world.nearest_point`) finds the
nearest material point, and a `StartPull` there shows a handle (a gizmo) at
the anchor; dragging it posts `MovePull`, and letting go of it posts `EndPull`
(unless the World folder's "hold pull on release" is ticked: then its
"release pull" does). Every pose a browser sends for these gizmos passes
`firewall.install_pose_filter` first (finite, within the declared ranges,
projected onto the plane), and a click's ray is checked before use.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable

import numpy as np
import viser
import viser.transforms as vtf

from ..core.world import Obstacle
from ..kernels.layout import MAX_OBSTACLES
from ..live import engine as eng
from ..live.inputs import TARGET_X, TARGET_Z, InvalidCommandError
from ..live.world import clamp_to_target_range, moved_obstacle, nearest_point, obstacle_position
from ..live.world_inputs import OBSTACLE_X, OBSTACLE_Z
from . import firewall
from .target import TARGET_LIMITS, plane_handle

PREFIX = "/world"
PULL_GIZMO = f"{PREFIX}/pull"
_OBSTACLE_GIZMO = re.compile(rf"^{PREFIX}/obstacle(\d)$")
ARROW_METRES_PER_NEWTON = 0.01  # [m/N] contact and pull arrows: 1 cm per newton
MAX_ARROW_LENGTH = 0.5  # [m] longer arrows are drawn this long (the readouts give the force)
PLANE_SIZE = (3.0, 0.4, 0.01)  # [m] a plane's slab: along the plane, along y, thickness
OBSTACLE_COLOR = (150, 150, 170)
CONTACT_COLOR = (230, 120, 20)
PULL_COLOR = (200, 30, 200)
DRAG_QUIET_SECONDS = 0.3  # [s] after a browser's last drag before the server moves a gizmo again
DRAG_POST_SECONDS = 0.05  # [s] between two obstacle moves posted during a drag (and one at its end)
PICK_DISTANCE = 0.05  # [m] a click farther than this beyond the tube from the backbone is no grab
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_OBSTACLE_LIMITS = ((OBSTACLE_X.min, OBSTACLE_X.max), (0.0, 0.0), (OBSTACLE_Z.min, OBSTACLE_Z.max))
_ALONG_Y = tuple(vtf.SO3.from_x_radians(math.pi / 2).wxyz)  # a cylinder's axis (local z) along y


def _finite(values, n: int) -> bool:
    return len(values) == n and all(
        not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) for v in values
    )


def _in_plane(position: tuple, specs) -> tuple[tuple, tuple] | None:
    if not _finite(position, 3):
        return None
    x, _, z = position
    if not (specs[0].min <= x <= specs[0].max and specs[1].min <= z <= specs[1].max):
        return None
    return (float(x), 0.0, float(z)), _IDENTITY


def _arrow(start: tuple[float, float], force: tuple[float, float]) -> np.ndarray:
    """Three segments (shaft and head) of an arrow in the x-z plane, `ARROW_METRES_PER_NEWTON` per N."""
    fx, fz = force
    size = math.hypot(fx, fz)
    out = np.zeros((3, 2, 3), dtype=np.float32)
    if size <= 0.0 or not math.isfinite(size):
        return out
    length = min(size * ARROW_METRES_PER_NEWTON, MAX_ARROW_LENGTH)
    ux, uz = fx / size, fz / size
    x0, z0 = start
    x1, z1 = x0 + length * ux, z0 + length * uz
    head = min(0.3 * length, 0.03)
    out[0] = ((x0, 0.0, z0), (x1, 0.0, z1))
    for k, turn in enumerate((0.5, -0.5)):
        c, s = math.cos(math.pi - turn), math.sin(math.pi - turn)
        hx, hz = c * ux - s * uz, s * ux + c * uz
        out[1 + k] = ((x1, 0.0, z1), (x1 + head * hx, 0.0, z1 + head * hz))
    return out


class WorldView:
    """Obstacles, contact arrows and the pull's handle; ``post(event, command)`` sends a command."""

    def __init__(
        self,
        server: viser.ViserServer,
        engine: eng.SimEngine,
        post: Callable,
        notify: Callable,
        hold_pull: Callable[[], bool] = lambda: False,
    ) -> None:
        self._server = server
        self._hold_pull = hold_pull  # False: the end of a drag of the pull's handle ends the pull
        self._engine = engine
        self._post = post
        self._notify = notify
        self._shapes: tuple = ()  # (kind, normal, radius) of each drawn obstacle
        self._gizmos: list = []
        self._dragged_at: dict[str, float] = {}
        self._posted_at: dict[str, float] = {}
        scene = server.scene
        self.arrows = scene.add_line_segments(
            f"{PREFIX}/contact_arrows",
            np.zeros((3 * MAX_OBSTACLES, 2, 3), dtype=np.float32),
            colors=CONTACT_COLOR,
            thickness=4.0,
            thickness_units="screen",
        )
        self.pull_lines = scene.add_line_segments(
            f"{PREFIX}/pull_arrow",
            np.zeros((4, 2, 3), dtype=np.float32),
            colors=PULL_COLOR,
            thickness=3.0,
            thickness_units="screen",
        )
        self.pull = plane_handle(scene, PULL_GIZMO, 0.15, TARGET_LIMITS, visible=False)
        scene.add_icosphere(f"{PULL_GIZMO}/marker", radius=0.01, color=PULL_COLOR)
        self.pull.on_update(self._on_pull_drag)
        firewall.install_pose_filter(server, self._pose, self._on_refused, self._owns)

    # ---- browser input ---------------------------------------------------------------

    def _owns(self, name: str) -> bool:
        return name == PULL_GIZMO or _OBSTACLE_GIZMO.match(name) is not None

    def _pose(self, name: str, position: tuple, wxyz: tuple) -> tuple[tuple, tuple] | None:
        if len(wxyz) != 4:
            return None
        if name == PULL_GIZMO:
            return _in_plane(position, (TARGET_X, TARGET_Z))
        match = _OBSTACLE_GIZMO.match(name)
        if match is None or int(match[1]) >= len(self._gizmos):
            return None
        return _in_plane(position, (OBSTACLE_X, OBSTACLE_Z))

    def _on_refused(self, client_id, name: str) -> None:
        self._dragged_at.pop(name, None)  # put the gizmo back at the engine's pose at once
        client = self._server.get_clients().get(client_id)
        where = "within 5 m of the base" if name == PULL_GIZMO else "within 2 m of the base"
        self._notify(client, "Not applied", f"a handle must stay in the motion plane, {where}")

    def on_arm_click(self, event) -> None:
        """A click on the live arm's tube: start a pull at the material point nearest to the hit."""
        if event.client is None:
            return
        origin, direction = tuple(event.ray_origin), tuple(event.ray_direction)
        if not (_finite(origin, 3) and _finite(direction, 3)) or abs(direction[1]) < 1e-9:
            self._notify(event.client, "Not applied", "that click did not cross the motion plane")
            return
        t = -origin[1] / direction[1]
        x, z = origin[0] + t * direction[0], origin[2] + t * direction[2]
        snap = self._engine.snapshot()
        if t < 0.0 or not (math.isfinite(x) and math.isfinite(z)):
            self._notify(event.client, "Not applied", "that click did not cross the motion plane")
            return
        section, u, distance, point = nearest_point(snap.q, x, z)
        if distance > snap.params.radius + PICK_DISTANCE:
            self._notify(event.client, "Not applied", "click on the arm to pull it")
            return
        try:
            command = eng.StartPull(section, u, *clamp_to_target_range(*point))
        except InvalidCommandError as exc:
            self._notify(event.client, "Not applied", str(exc))
            return
        self._dragged_at.pop(PULL_GIZMO, None)
        self._post(event, command)

    def _on_pull_drag(self, event) -> None:
        if event.client is None:
            return
        self._dragged_at[PULL_GIZMO] = time.monotonic()
        if getattr(event, "phase", "update") == "end" and not self._hold_pull():
            self._post(event, eng.EndPull())  # let go: as a grab in MuJoCo's viewer ends
            return
        x, _, z = (float(v) for v in event.target.position)
        try:
            command = eng.MovePull(x, z)
        except InvalidCommandError as exc:  # the pose filter refuses these first; defence in depth
            self._notify(event.client, "Not applied", str(exc))
            return
        self._post(event, command)

    def _on_obstacle_drag(self, index: int, event) -> None:
        if event.client is None:
            return
        name = f"{PREFIX}/obstacle{index}"
        now = time.monotonic()
        self._dragged_at[name] = now
        if getattr(event, "phase", "update") != "end" and now - self._posted_at.get(name, -math.inf) < (
            DRAG_POST_SECONDS
        ):
            return
        self._posted_at[name] = now
        x, _, z = (float(v) for v in event.target.position)
        obstacles = list(self._engine.snapshot().params.obstacles)
        if index >= len(obstacles):
            return
        try:
            obstacles[index] = moved_obstacle(obstacles[index], x, z)
            command = eng.UpdateParams({"obstacles": tuple(obstacles)})
        except (InvalidCommandError, ValueError) as exc:
            self._notify(event.client, "Not applied", str(exc))
            return
        self._post(event, command)

    # ---- drawing the engine's world ------------------------------------------------------

    def _rebuild(self, obstacles: tuple[Obstacle, ...]) -> None:
        for gizmo in self._gizmos:
            gizmo.remove()
        self._gizmos = []
        scene = self._server.scene
        for i, obstacle in enumerate(obstacles):
            name = f"{PREFIX}/obstacle{i}"
            x, z = obstacle_position(obstacle)
            gizmo = plane_handle(scene, name, 0.12, _OBSTACLE_LIMITS, position=(x, 0.0, z))
            if obstacle.kind == "plane":
                assert obstacle.normal is not None
                nx, nz = obstacle.normal
                # The slab's local z (its thickness) along the normal; its face through the point.
                wxyz = vtf.SO3.from_y_radians(math.atan2(nx, nz)).wxyz
                t = PLANE_SIZE[2]
                scene.add_box(f"{name}/shape", color=OBSTACLE_COLOR, dimensions=PLANE_SIZE, opacity=0.5,
                              wxyz=wxyz, position=(-0.5 * t * nx, 0.0, -0.5 * t * nz), cast_shadow=False,
                              receive_shadow=False)  # fmt: skip
            else:
                assert obstacle.radius is not None
                scene.add_cylinder(f"{name}/shape", radius=obstacle.radius, height=0.2, color=OBSTACLE_COLOR,
                                   opacity=0.8, wxyz=_ALONG_Y, cast_shadow=False,
                                   receive_shadow=False)  # fmt: skip
            gizmo.on_update(lambda event, i=i: self._on_obstacle_drag(i, event))
            self._gizmos.append(gizmo)

    def update(self, snap: eng.Snapshot) -> None:
        """Follow the engine: obstacles, their contact arrows, the pull (call inside server.atomic())."""
        obstacles = snap.params.obstacles
        shapes = tuple((o.kind, o.normal, o.radius) for o in obstacles)
        if shapes != self._shapes:
            self._shapes = shapes
            self._rebuild(obstacles)
        now = time.monotonic()
        for i, (obstacle, gizmo) in enumerate(zip(obstacles, self._gizmos)):
            if now - self._dragged_at.get(f"{PREFIX}/obstacle{i}", -math.inf) < DRAG_QUIET_SECONDS:
                continue
            x, z = obstacle_position(obstacle)
            if not np.allclose(gizmo.position, (x, 0.0, z), rtol=0.0, atol=1e-6):
                gizmo.position = (x, 0.0, z)
                gizmo.wxyz = _IDENTITY
        arrows = np.zeros((3 * MAX_OBSTACLES, 2, 3), dtype=np.float32)
        world = snap.world
        for o in range(min(world.contact.shape[0], MAX_OBSTACLES)):
            centre = world.centre(o)
            if centre is not None:
                arrows[3 * o : 3 * o + 3] = _arrow(centre, (world.contact[o, 0], world.contact[o, 1]))
        self.arrows.points = arrows
        self._update_pull(snap)

    def _update_pull(self, snap: eng.Snapshot) -> None:
        pull = snap.world.pull
        if self.pull.visible != (pull is not None):
            self.pull.visible = pull is not None
        lines = np.zeros((4, 2, 3), dtype=np.float32)
        if pull is not None:
            lines[:3] = _arrow(pull.point, pull.force)
            lines[3] = ((pull.point[0], 0.0, pull.point[1]), (pull.anchor[0], 0.0, pull.anchor[1]))
            quiet = time.monotonic() - self._dragged_at.get(PULL_GIZMO, -math.inf) >= DRAG_QUIET_SECONDS
            x, z = pull.anchor
            if quiet and not np.allclose(self.pull.position, (x, 0.0, z), rtol=0.0, atol=1e-6):
                self.pull.position = (x, 0.0, z)
                self.pull.wxyz = _IDENTITY
        self.pull_lines.points = lines
