"""Every use of viser's private internals, in one place; the rest of the app calls the functions here.

viser 1.1.1 has no public way to do three things the app needs:

- filter what a browser sends for a GUI input before viser stores and
  broadcasts it (`filter_gui_updates`; the policy is in `firewall`),
- filter a dragged gizmo's pose before viser stores and echoes it
  (`filter_transform_controls`),
- send a widget's value to every browser even when the server already holds
  it, without running the widget's callbacks (`publish_value`).

`INTERNALS` lists each private name these rely on: where it is, what about it
we rely on, and why. `check_internals` tells which of them are missing or
changed (tests/test_viser_internals.py runs it against the installed viser),
and `require_internals` raises `ViserInternalsError` naming them, so a viser
that moved one fails at the app's start with that name instead of
misbehaving later. viser is pinned below 1.2 in pyproject.toml for these.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import viser
from viser import _messages
from viser.infra import ClientId

log = logging.getLogger(__name__)

Kind = Literal["module attribute", "class attribute", "dataclass field", "instance attribute"]

# Owners of instance attributes, and how `check_internals` finds an instance of each on a server.
GUI_API = "viser._gui_api.GuiApi"
SCENE_API = "viser._scene_api.SceneApi"
MESSAGE_HANDLER = "viser.infra._infra.WebsockMessageHandler"
GUI_HANDLE = "viser._gui_handles._GuiHandle"
HANDLE_STATE = "viser._gui_handles._GuiHandleState"


def _anything(value: Any) -> bool:
    return True


def _is_handler_table(value: Any) -> bool:
    return isinstance(value, dict)


def _is_message_handler(value: Any) -> bool:
    return all(callable(getattr(value, m, None)) for m in ("register_handler", "unregister_handler"))


@dataclass(frozen=True)
class Internal:
    """One private viser name the app relies on."""

    owner: str  # dotted path of the module or class that holds it
    name: str  # attribute (or dataclass field) name
    kind: Kind
    relied_on: str  # the shape we rely on
    why: str  # what in the app needs it
    shape: Callable[[Any], bool] = _anything  # checks the attribute's value (not used for fields)

    @property
    def path(self) -> str:
        return f"{self.owner}.{self.name}"


def _field(owner: str, name: str, relied_on: str, why: str) -> Internal:
    return Internal(owner, name, "dataclass field", relied_on, why)


INTERNALS: tuple[Internal, ...] = (
    Internal(
        "viser._messages", "GuiUpdateMessage", "module attribute",
        "a dataclass with fields uuid (str) and updates (dict); GuiUpdateMessage(uuid, updates)",
        "the message of a browser's widget edit (filtered) and of a value sent to every browser",
        dataclasses.is_dataclass,
    ),
    Internal(
        "viser._messages", "TransformControlsUpdateMessage", "module attribute",
        "a dataclass with fields name, position, wxyz",
        "the message of a dragged gizmo (the controller's target), filtered and projected",
        dataclasses.is_dataclass,
    ),
    _field("viser._messages.GuiUpdateMessage", "uuid",
           "the uuid of the widget the update is for", "finds the widget a browser edited"),
    _field("viser._messages.GuiUpdateMessage", "updates",
           "a dict of property name -> new value", "only {'value': ...} may pass the firewall"),
    _field("viser._messages.TransformControlsUpdateMessage", "name",
           "the scene node name of the gizmo", "the pose check is per gizmo"),
    _field("viser._messages.TransformControlsUpdateMessage", "position",
           "3 floats, assignable before the message reaches viser", "the pose is projected onto the plane"),
    _field("viser._messages.TransformControlsUpdateMessage", "wxyz",
           "4 floats, assignable before the message reaches viser", "the rotation is dropped"),
    Internal(
        GUI_API, "_handle_gui_updates", "class attribute",
        "an async method (client_id, message), registered for GuiUpdateMessage on the server's "
        "message handler; it casts, stores and broadcasts the value, then runs the callbacks",
        "the firewall replaces it by a filter that calls it for accepted values only",
        inspect.iscoroutinefunction,
    ),
    Internal(
        GUI_API, "_websock_interface", "instance attribute",
        "the server's WebsockMessageHandler (register_handler, unregister_handler, queue_message)",
        "where the GUI update handler is registered, and where widget values are queued",
        _is_message_handler,
    ),
    Internal(
        GUI_API, "_gui_input_handle_from_uuid", "instance attribute",
        "a dict uuid -> GUI input handle of every live widget",
        "the firewall finds the widget an update is for",
        _is_handler_table,
    ),
    Internal(
        SCENE_API, "_websock_interface", "instance attribute",
        "the same WebsockMessageHandler, holding the transform-control handlers",
        "the pose filter replaces those handlers",
        _is_message_handler,
    ),
    Internal(
        MESSAGE_HANDLER, "_incoming_handlers", "instance attribute",
        "a dict message class -> list of handlers (async or not) called with (client_id, message)",
        "the pose filter takes every handler of TransformControlsUpdateMessage and calls them itself",
        _is_handler_table,
    ),
    Internal(
        MESSAGE_HANDLER, "register_handler", "class attribute",
        "register_handler(message_cls, callback)", "puts the filters in place", callable,
    ),
    Internal(
        MESSAGE_HANDLER, "unregister_handler", "class attribute",
        "unregister_handler(message_cls, callback)", "takes viser's own handlers out", callable,
    ),
    Internal(
        MESSAGE_HANDLER, "queue_message", "class attribute",
        "queue_message(message) sends it to every browser", "publish_value", callable,
    ),
    Internal(
        GUI_HANDLE, "_impl", "instance attribute",
        "the handle's _GuiHandleState", "the value and the declared limits of a widget",
    ),
    _field(HANDLE_STATE, "uuid", "the widget's uuid", "publish_value addresses the widget"),
    _field(HANDLE_STATE, "value",
           "the server-side value, assignable without running callbacks or sending anything",
           "the firewall judges a value by its type; publish_value stores the value it sends"),
    _field(HANDLE_STATE, "props",
           "the widget's declared props (Gui*Props below)", "the firewall reads min, max and options"),
    _field(HANDLE_STATE, "gui_api",
           "the GuiApi that made the widget", "publish_value queues through its _websock_interface"),
    *(
        _field(
            f"viser._messages.{props}", field, f"the widget's declared {field} (None: no bound)",
            "the firewall lets through only values within it: without it a widget would take any value",
        )
        for props, fields in (
            ("GuiSliderProps", ("min", "max")),
            ("GuiNumberProps", ("min", "max")),
            ("GuiVector2Props", ("min", "max")),
            ("GuiVector3Props", ("min", "max")),
            ("GuiDropdownProps", ("options",)),
            ("GuiButtonGroupProps", ("options",)),
        )
        for field in fields
    ),
)  # fmt: skip


class ViserInternalsError(RuntimeError):
    """A private viser name the app relies on is missing or changed (a viser other than 1.1.x)."""


def _resolve(path: str) -> Any:
    """The module, or the attribute of a module, named by a dotted path."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for part in parts[i:]:
            obj = getattr(obj, part)
        return obj
    raise ImportError(path)


def _instances(server: viser.ViserServer | None, handle: Any) -> dict[str, Any]:
    """An instance of each owner of instance attributes, found on ``server`` (and ``handle``)."""
    if server is None:
        return {}
    found: dict[str, Any] = {GUI_API: server.gui, SCENE_API: server.scene}
    interface = getattr(server.gui, "_websock_interface", None)
    if interface is not None:
        found[MESSAGE_HANDLER] = interface
    if handle is not None:
        found[GUI_HANDLE] = handle
    return found


def _is_as_relied_on(internal: Internal, instances: dict[str, Any]) -> bool:
    if internal.kind == "dataclass field":  # its value is per instance: only its presence is checked
        return internal.name in {f.name for f in dataclasses.fields(_resolve(internal.owner))}
    owner = instances[internal.owner] if internal.kind == "instance attribute" else _resolve(internal.owner)
    return bool(internal.shape(getattr(owner, internal.name)))


def check_internals(server: viser.ViserServer | None = None, handle: Any = None) -> list[str]:
    """What is missing or changed among `INTERNALS`, one message each ([] if all is as relied on).

    Without ``server`` only the names on viser's modules and classes are
    checked; with it, also the attributes its GuiApi, SceneApi and message
    handler get in ``__init__``; with ``handle`` (a GUI input handle), its ``_impl``.
    """
    instances = _instances(server, handle)
    problems = []
    for internal in INTERNALS:
        if internal.kind == "instance attribute" and internal.owner not in instances:
            continue  # no instance to look at
        try:
            ok = _is_as_relied_on(internal, instances)
        except Exception:  # missing module, class or attribute, or an owner that is no dataclass
            ok = False
        if not ok:
            problems.append(_message(internal))
    return problems


def _message(internal: Internal) -> str:
    return (
        f"viser {viser.__version__}: {internal.path} ({internal.kind}) is missing or changed; "
        f"octarm_app relies on: {internal.relied_on} ({internal.why}). "
        "octarm_app supports viser 1.1.x (pyproject.toml pins viser<1.2)"
    )


def require_internals(server: viser.ViserServer | None = None, handle: Any = None) -> None:
    """Raise `ViserInternalsError` naming every internal that is missing or changed."""
    problems = check_internals(server, handle)
    if problems:
        raise ViserInternalsError("\n".join(problems))


def _internal(path: str) -> Internal:
    return next(i for i in INTERNALS if i.path == path)


# --------------------------------------------------------------------------- widgets


def gui_state(handle: Any) -> Any:
    """A GUI input handle's state: ``.value`` (server side), ``.props`` (declared), ``.uuid``."""
    try:
        return handle._impl
    except AttributeError:
        raise ViserInternalsError(_message(_internal(f"{GUI_HANDLE}._impl"))) from None


@dataclass(frozen=True)
class WidgetDeclaration:
    """What the server declared for a widget: its current value, and its bounds or options."""

    value: Any
    min: Any = None  # a number, a tuple (vectors) or None
    max: Any = None
    options: tuple[str, ...] | None = None


def widget_declaration(state: Any) -> WidgetDeclaration:
    """The declaration of the widget whose state (`gui_state`) is ``state``."""
    props = state.props
    options = getattr(props, "options", None)
    return WidgetDeclaration(
        value=state.value,
        min=getattr(props, "min", None),
        max=getattr(props, "max", None),
        options=None if options is None else tuple(options),
    )


def publish_value(handle: Any, value: Any) -> None:
    """Set a widget's value and send it to every browser, even if the server already holds it.

    viser's ``handle.value = x`` sends nothing when the server-side value is
    already x, and runs the widget's callbacks; neither is wanted here.
    """
    state = gui_state(handle)
    current = state.value
    value = (
        tuple(type(c)(v) for c, v in zip(current, value))
        if isinstance(current, tuple)
        else type(current)(value)
    )
    state.value = value
    state.gui_api._websock_interface.queue_message(_messages.GuiUpdateMessage(state.uuid, {"value": value}))


# --------------------------------------------------------------------------- filters in front of viser


GuiUpdateCheck = Callable[[ClientId, Any, dict], bool]
PoseCheck = Callable[[str, tuple, tuple], "tuple[tuple, tuple] | None"]


def filter_gui_updates(server: viser.ViserServer, accept: GuiUpdateCheck) -> None:
    """Put ``accept(client_id, handle, updates)`` in front of viser's handler of a browser's widget edits.

    An update for no live widget, one whose ``updates`` is not a dict, one that
    ``accept`` refuses (False) or one that makes it raise never reaches viser:
    it is not stored, broadcast, or seen by the widget's callbacks.
    """
    require_internals(server)
    gui = server.gui
    interface = gui._websock_interface
    original = gui._handle_gui_updates
    if original not in interface._incoming_handlers.get(_messages.GuiUpdateMessage, []):
        raise ViserInternalsError(_message(_internal(f"{GUI_API}._handle_gui_updates")))
    interface.unregister_handler(_messages.GuiUpdateMessage, original)

    async def filtered(client_id: ClientId, message: _messages.GuiUpdateMessage) -> None:
        try:
            handle = gui._gui_input_handle_from_uuid.get(message.uuid)
            if handle is None or not isinstance(message.updates, dict):
                return
            if not accept(client_id, handle, message.updates):
                return
        except Exception:  # a malformed message: never let it reach viser's handler
            log.info("dropped a malformed GUI update from client %s", client_id, exc_info=True)
            return
        await original(client_id, message)

    interface.register_handler(_messages.GuiUpdateMessage, filtered)


def filter_transform_controls(
    server: viser.ViserServer, check: PoseCheck, on_refused: Callable[[ClientId, str], None]
) -> None:
    """Put ``check(name, position, wxyz)`` in front of viser's handlers of transform-control drags.

    ``check`` returns the pose to keep instead (e.g. projected onto a plane), or
    None to drop the message; a dropped message (or one that makes ``check``
    raise) never reaches viser, and ``on_refused(client_id, name)`` is told.
    """
    require_internals(server)
    interface = server.scene._websock_interface
    cls = _messages.TransformControlsUpdateMessage
    originals = list(interface._incoming_handlers.get(cls, []))
    for handler in originals:
        interface.unregister_handler(cls, handler)

    async def filtered(client_id: ClientId, message: _messages.TransformControlsUpdateMessage) -> None:
        try:
            pose = check(message.name, tuple(message.position), tuple(message.wxyz))
        except Exception:  # a malformed message: never let it reach viser's handlers
            log.info("dropped a malformed gizmo update from client %s", client_id, exc_info=True)
            pose = None
        if pose is None:
            log.info("dropped a gizmo update from client %s: %.200r", client_id, message)
            on_refused(client_id, str(getattr(message, "name", "")))
            return
        message.position, message.wxyz = pose
        for handler in originals:
            result = handler(client_id, message)
            if inspect.isawaitable(result):
                await result

    interface.register_handler(cls, filtered)
