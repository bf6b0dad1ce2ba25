"""A protocol-level viser client for tests: sends what a browser sends, keeps what a browser shows.

viser's wire format is private and this module relies on viser 1.1.x's:

- client -> server: one msgpack-encoded message per binary websocket frame;
- server -> client: a batch per frame, ``[8 bytes msgpack size][8 bytes zstd size]
  [zstd(msgpack {"messages", "timestampSec", "binaryBufferLengths"})][8-aligned raw
  buffers]``, numpy arrays replaced by ``{"__binary_index", "dtype"}`` placeholders.

Messages are built and decoded with viser's own message classes. A client counts
as connected (its GUI callbacks fire) only after its first `ViewerCameraMessage`,
which `ViserClient` sends on connecting.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np
import viser
import websockets.sync.client
import zstandard
from viser import _messages as vm
from viser.infra._messages import _non_init_field_names, is_binary_placeholder

BUTTON, BUTTON_GROUP = "GuiButtonMessage", "GuiButtonGroupMessage"


@dataclasses.dataclass
class GuiElement:
    """One GUI element as the client shows it: ``value`` plus the props (label, min, max, ...)."""

    uuid: str
    kind: str  # the creating message's class name, e.g. "GuiSliderMessage"
    value: Any
    props: dict
    container_uuid: str | None
    changed_at: float = 0.0  # time.monotonic() of the last change received or made

    @property
    def label(self) -> str:
        return str(self.props.get("label"))


def encode(message: vm.Message) -> bytes:
    """A message as a browser sends it (plain msgpack)."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def decode_frame(frame: bytes) -> list[dict]:
    """The messages of one server frame as dicts, numpy arrays restored (flat, with their dtype)."""
    inner_size = int.from_bytes(frame[0:8], "little")
    zstd_size = int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16 : 16 + zstd_size], max_output_size=inner_size)
    payload = msgspec.msgpack.decode(inner)
    buffers, offset = [], 16 + zstd_size
    for size in payload.get("binaryBufferLengths", ()):
        offset += -offset % 8
        buffers.append(frame[offset : offset + size])
        offset += size

    return [restore_arrays(d, buffers) for d in payload["messages"]]


def restore_arrays(obj, buffers: list):
    """``obj`` with viser's binary placeholders replaced by the numpy arrays they stand for."""
    if is_binary_placeholder(obj):
        return np.frombuffer(buffers[obj["__binary_index"]], dtype=np.dtype(obj["dtype"]))
    if isinstance(obj, dict):
        return {k: restore_arrays(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [restore_arrays(v, buffers) for v in obj]
    return obj


def message_from_dict(mapping: dict) -> vm.Message:
    """The same steps as viser's `Message.deserialize`, from an already decoded dict."""
    cls = vm.Message._subclass_from_type_string()[mapping.pop("type")]
    kwargs = cls._from_serializable_dict(mapping)
    late = {k: kwargs.pop(k) for k in _non_init_field_names(cls) if k in kwargs}
    message = cls(**kwargs)
    for k, v in late.items():
        setattr(message, k, v)
    return message


class ViserClient:
    """One websocket client of a viser server; its view is updated by a background thread.

    ``gui`` maps uuid -> `GuiElement`, ``scene`` maps node name -> props (with a
    ``"type"`` key), ``notifications`` lists the notifications shown (props as
    dicts). Read them under ``lock`` or through `wait_for` / `find`. With
    ``send_camera=False`` the client never counts as connected (no callbacks fire for it).
    """

    def __init__(self, url: str, *, timeout: float = 30.0, send_camera: bool = True):
        self.url = url.replace("http://", "ws://", 1)
        self.lock = threading.Condition()
        self.gui: dict[str, GuiElement] = {}
        self.scene: dict[str, dict] = {}
        self.notifications: list[dict] = []
        self.positions: dict[str, list[tuple]] = {}  # every position received per scene node, in order
        self.errors: list[str] = []  # frames the client could not decode
        self.replayed = threading.Event()  # the server's initial state has arrived
        self.closed = threading.Event()
        self.close_reason: str | None = None
        self._ws = websockets.sync.client.connect(
            self.url,
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=2**27,
            open_timeout=timeout,
        )
        self._thread = threading.Thread(target=self._receive, name="viser-ws-client", daemon=True)
        self._thread.start()
        if send_camera:
            self.send_camera()
        if not self.replayed.wait(timeout):
            self.close()
            raise TimeoutError(f"no initial state from {self.url} within {timeout} s (errors: {self.errors})")

    def send_camera(self) -> None:
        """The camera pose a browser reports first; viser counts the client as connected after it."""
        self.send_message(
            vm.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(0.0, -1.5, 0.5),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=800,
                image_width=1280,
                look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    # ---- receiving ------------------------------------------------------------------

    def _receive(self) -> None:
        try:
            for frame in self._ws:
                if not isinstance(frame, bytes):
                    continue
                with self.lock:
                    try:
                        for mapping in decode_frame(frame):
                            self._apply(message_from_dict(mapping))
                    except Exception as exc:  # keep receiving; tests can assert on errors
                        self.errors.append(f"{type(exc).__name__}: {exc}")
                    self.lock.notify_all()
        except websockets.exceptions.ConnectionClosed as exc:
            self.close_reason = f"{exc.rcvd.code if exc.rcvd else None} {exc.rcvd.reason if exc.rcvd else ''}"
        finally:
            self.closed.set()
            with self.lock:
                self.lock.notify_all()

    def _apply(self, m: vm.Message) -> None:
        now = time.monotonic()
        props = getattr(m, "props", None)  # decoded messages carry their props as dicts
        props = dict(props) if isinstance(props, dict) else {}
        if isinstance(m, vm._CreateGuiComponentMessage):
            value, container = getattr(m, "value", None), getattr(m, "container_uuid", None)
            self.gui[m.uuid] = GuiElement(m.uuid, type(m).__name__, value, props, container, now)
        elif isinstance(m, vm.GuiUpdateMessage):
            el = self.gui.get(m.uuid)
            if el is None:
                return
            for key, value in m.updates.items():
                if key == "value":
                    el.value = value
                elif key in el.props:  # a browser ignores properties the element does not have
                    el.props[key] = value
                else:
                    continue
                el.changed_at = now
        elif isinstance(m, vm.GuiRemoveMessage):
            self.gui.pop(m.uuid, None)
        elif isinstance(m, vm.ResetGuiMessage):
            self.gui.clear()
        elif isinstance(m, vm._CreateSceneNodeMessage):
            self.scene[m.name] = {"type": type(m).__name__, **props}
        elif isinstance(m, vm.SceneNodeUpdateMessage):
            self.scene.setdefault(m.name, {}).update(m.updates)
        elif isinstance(m, vm.SetPositionMessage):
            self.positions.setdefault(m.name, []).append(tuple(m.position))
            self.scene.setdefault(m.name, {})["position"] = tuple(m.position)
        elif isinstance(m, vm.RemoveSceneNodeMessage):
            self.scene.pop(m.name, None)
        elif isinstance(m, vm.NotificationShowMessage):
            self.notifications.append({"uuid": m.uuid, "received_at": now, **props})
        elif isinstance(m, vm.ReplayDoneMessage):
            self.replayed.set()

    # ---- looking ------------------------------------------------------------------

    def find(self, label: str) -> GuiElement:
        """The element whose label contains ``label`` (an exact match wins over several partial ones)."""
        with self.lock:
            hits = [el for el in self.gui.values() if label in el.label]
            exact = [el for el in hits if el.label == label]
            if len(exact) == 1 or len(hits) == 1:
                return (exact or hits)[0]
            labels = sorted(el.label for el in self.gui.values())
        raise LookupError(f"{len(hits)} GUI elements match {label!r}; labels: {labels}")

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``predicate()`` (called under ``lock`` after every frame) is true."""
        with self.lock:
            return self.lock.wait_for(predicate, timeout)

    # ---- sending --------------------------------------------------------------------

    def send_message(self, message: vm.Message) -> None:
        self._ws.send(encode(message))

    def send_updates(self, uuid: str, updates: dict) -> None:
        """Send any properties of a GUI element (what a forged browser could send)."""
        self.send_message(vm.GuiUpdateMessage(uuid, dict(updates)))

    def set_value(self, label_or_uuid: str, value: Any) -> None:
        """Change an input as a browser does: show it locally, send it (viser echoes nothing back)."""
        with self.lock:
            el = self.gui.get(label_or_uuid) or self.find(label_or_uuid)
            el.value = value
            el.changed_at = time.monotonic()
        self.send_updates(el.uuid, {"value": value})

    def click(self, label: str) -> None:
        """Click a button (``value=True``) or a button group's option (``value=<option label>``)."""
        with self.lock:
            buttons = [el for el in self.gui.values() if el.kind == BUTTON and el.label == label]
            groups = [
                el for el in self.gui.values() if el.kind == BUTTON_GROUP and label in el.props["options"]
            ]
        if buttons:
            self.send_updates(buttons[0].uuid, {"value": True})
        elif groups:
            self.send_updates(groups[0].uuid, {"value": label})
        else:
            raise LookupError(f"no button or button-group option labelled {label!r}")

    def send_raw(self, data: bytes | str) -> None:
        """Send one frame as is (binary for bytes, text for str)."""
        self._ws.send(data)

    def close(self) -> None:
        self._ws.close()
        self._thread.join(5.0)

    def __enter__(self) -> ViserClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
