"""The GUI's protocol boundary: a client may change a widget's value, nothing else, and only validly.

viser 1.1.1 trusts what a browser sends for a GUI input: any property
(``disabled``, ``min``, ``options``, ...) can be set, values are cast with the
current value's type (so NaN, 1e308 or any string for a dropdown get in), and
the change is broadcast to every other browser before an app callback can
refuse it (../shared/viser-notes.md, "A browser is an untrusted client").

`install` replaces viser's handler of ``GuiUpdateMessage`` by one that lets
through only a ``value`` that fits the widget as the *server* declared it:
a finite number within the widget's own min/max, a tuple of those of the
right length, a bool for a checkbox or a button, one of the offered options
for a dropdown or button group. Anything else is dropped before viser sees
it, and ``on_refused(client_id, handle)`` is told so the app can put the
sender's widget back to the value the server holds. The app's callbacks and
the engine's commands check again (defence in depth); this layer keeps bad
values from ever being stored or broadcast.

`install_pose_filter` does the same for the poses of dragged transform
controls (the controller's target): a pose is checked and projected by the
app before viser stores or echoes it.

The filters sit in front of viser's own handlers through
`viser_internals` (the one module that touches viser's private names);
tests/test_hostile_client.py checks the behaviour over a real websocket.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Callable

import viser

from . import viser_internals
from .viser_internals import PoseCheck, widget_declaration

log = logging.getLogger(__name__)


def _number_ok(x: object, lo: float | None, hi: float | None) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    if not math.isfinite(x):
        return False
    return (lo is None or x >= lo) and (hi is None or x <= hi)


def value_fits(state, value: object) -> bool:
    """Whether ``value`` is one the widget can take, by its server-side props.

    ``state`` is viser's handle state (`viser_internals.gui_state`): its current
    value, and the ``min``, ``max`` and ``options`` the server declared.
    """
    declared = widget_declaration(state)
    current, options = declared.value, declared.options
    if isinstance(current, bool):
        return isinstance(value, bool)
    if isinstance(current, str):
        return isinstance(value, str) and (options is None or value in options)
    lo, hi = declared.min, declared.max
    if isinstance(current, (int, float)):
        return _number_ok(value, lo, hi)
    if isinstance(current, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(current):
            return False
        lo = lo or (None,) * len(current)
        hi = hi or (None,) * len(current)
        return all(_number_ok(v, a, b) for v, a, b in zip(value, lo, hi))
    return False


def install(server: viser.ViserServer, on_refused: Callable[[int, object], None]) -> None:
    """Put the value filter in front of viser's GUI update handler of ``server``."""

    def accept(client_id: int, handle: object, updates: dict) -> bool:
        state = viser_internals.gui_state(handle)
        if set(updates) != {"value"} or not value_fits(state, updates["value"]):
            log.info("dropped a GUI update from client %s: %.200r", client_id, updates)
            on_refused(client_id, handle)
            return False
        return True

    viser_internals.filter_gui_updates(server, accept)


def install_pose_filter(
    server: viser.ViserServer,
    check: PoseCheck,
    on_refused: Callable[[int, str], None],
    owns: Callable[[str], bool] | None = None,
) -> None:
    """Put ``check`` in front of viser's handlers of the drags of the gizmos ``owns(name)`` names.

    viser stores a dragged gizmo's pose as the browser sends it and echoes it to
    the other browsers. ``check(name, position, wxyz)`` returns the pose to keep
    instead (e.g. projected onto the motion plane), or None to drop the message;
    a dropped message never reaches viser, and ``on_refused(client_id, name)``
    is told. Each part of the app installs its own check for its own gizmos
    (the controller's target, the obstacles, the pull's handle); a drag of a
    gizmo no check owns is dropped. ``owns`` None: every gizmo not owned by an earlier check.
    """
    entries = _POSE_CHECKS.get(server)
    if entries is None:
        entries = []
        chosen: dict[str, Callable[[int, str], None]] = {}

        def dispatch(name: str, position: tuple, wxyz: tuple):
            for owner, entry_check, entry_refused in list(entries):
                if owner(name):
                    chosen[name] = entry_refused
                    return entry_check(name, position, wxyz)
            chosen.pop(name, None)
            return None

        def refused(client_id: int, name: str) -> None:
            handler = chosen.get(name)
            if handler is not None:
                handler(client_id, name)

        viser_internals.filter_transform_controls(server, dispatch, refused)
        _POSE_CHECKS[server] = entries
    entries.append((owns or (lambda name: True), check, on_refused))


_POSE_CHECKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # server -> [(owns, check, refused)]
