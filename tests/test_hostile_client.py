"""The hostile-client contract: whatever a websocket client sends, the app stays up and truthful.

A browser is an untrusted client: it can send any value, any property and any
bytes to the app's websocket. The real server runs as a subprocess
(``python -m octarm_app --port 0``); a hostile client (tests/viser_ws.py)
sends every GUI input non-finite and huge numbers, wrong types, options that
are not offered, forged properties, garbage frames and a button storm, and
well-behaved clients check what every browser would then show. All traffic
goes to 127.0.0.1 and every loop is bounded in count and time.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import msgspec
import numpy as np
import pytest
import zstandard
from viser import _messages as vm
from viser_ws import BUTTON, BUTTON_GROUP, ViserClient, encode

import octarm_app

APP_DIR = Path(octarm_app.__file__).resolve().parent
STARTUP_SECONDS = 180.0  # a cold start compiles the Numba kernels
QUIET_SECONDS = 0.15  # a widget is settled when nothing about it arrived for this long ...
SETTLE_SECONDS = 1.0  # ... or after this long anyway
STORM_CLICKS = 2000
STORM_SECONDS = 30.0
CHECKED_PROPS = ("label", "min", "max", "step", "options", "disabled", "visible")

NUMBER, VECTOR, CHOICE, GROUP, FLAG, TEXT = "number", "vector", "choice", "group", "flag", "text"
INPUT_KINDS = {
    "GuiSliderMessage": NUMBER,
    "GuiNumberMessage": NUMBER,
    "GuiVector2Message": VECTOR,
    "GuiVector3Message": VECTOR,
    "GuiRgbMessage": VECTOR,
    "GuiRgbaMessage": VECTOR,
    "GuiMultiSliderMessage": VECTOR,
    "GuiDropdownMessage": CHOICE,
    "GuiButtonGroupMessage": GROUP,
    "GuiButtonMessage": FLAG,
    "GuiCheckboxMessage": FLAG,
    "GuiTextMessage": TEXT,
}
NAN, INF = math.nan, math.inf
WRONG_TYPES = ["abc", "", [], {}, {"a": 1}, None, True, False, [[1.0]]]
HOSTILE_STRINGS = ["evil", "\x00", "../../etc/passwd", "/etc/passwd", "", "A" * 100_000]


# --------------------------------------------------------------------------- the server


class AppProcess:
    """``python -m octarm_app --port 0`` with its output captured to ``log_path``."""

    def __init__(self, log_path: Path, extra_args: tuple[str, ...] = ()):
        self.log_path = log_path
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # Where the server's octarm_app lives (the same interpreter, environment and directory).
        probe = "import os, octarm_app; print(os.path.dirname(os.path.realpath(octarm_app.__file__)))"
        where = subprocess.run(
            [sys.executable, "-c", probe],
            cwd=log_path.parent,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.app_dir = Path(where.stdout.strip())
        assert where.returncode == 0 and self.app_dir.is_dir(), f"cannot import octarm_app: {where.stderr}"
        self._log = open(log_path, "wb")  # noqa: SIM115 (closed by stop)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "octarm_app", "--port", "0", *extra_args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=log_path.parent,
            env=env,
        )
        deadline = time.monotonic() + STARTUP_SECONDS
        self.url = None
        while self.url is None and time.monotonic() < deadline and self.proc.poll() is None:
            found = re.search(r"open (http://127\.0\.0\.1:\d+)", self.log())
            self.url = found.group(1) if found else None
            time.sleep(0.1)
        if self.url is None:
            self.stop()
            pytest.fail(f"the app printed no URL within {STARTUP_SECONDS:.0f} s; its output:\n{self.log()}")

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 30.0) -> int | None:
        """SIGTERM, then wait; returns the exit code (None if it had to be killed)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
                self._log.close()
                return None
        self._log.close()
        return self.proc.returncode


def _app_is_up(client: ViserClient) -> bool:
    """The arm's GUI is shown (the page is served at once, before the kernels are ready)."""
    labels = [el.label for el in client.gui.values()]
    return any("tau_1" in label for label in labels) and "Readouts" in labels


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    """The running app, plus ``baseline``: every input as the server first published it."""
    yield from app_with_baseline(tmp_path_factory.mktemp("hostile") / "server.log")


def app_with_baseline(log_path: Path, extra_args: tuple[str, ...] = ()):
    """`AppProcess` (``extra_args`` on its command line) with its ``baseline``; stopped after."""
    process = AppProcess(log_path, extra_args)
    try:
        with ViserClient(process.url, timeout=60.0) as fresh:
            up = fresh.wait_for(lambda: _app_is_up(fresh), STARTUP_SECONDS)
            assert up, f"the app's GUI did not appear within {STARTUP_SECONDS:.0f} s:\n{process.log()}"
            # The page is drawn before the kernels are ready, its inputs held and the preset list not
            # yet read: the baseline is what the server publishes once the arm is live.
            live = fresh.wait_for(lambda: "arm live" in process.log(), STARTUP_SECONDS)
            assert live, f"the arm did not go live within {STARTUP_SECONDS:.0f} s:\n{process.log()}"
            count = -1
            for _ in range(20):  # until no GUI element arrived for half a second (at most 10 s)
                if count == len(fresh.gui):
                    break
                count = len(fresh.gui)
                time.sleep(0.5)
            with fresh.lock:
                process.baseline = {
                    el.uuid: (el.kind, el.value, {k: _plain(el.props.get(k)) for k in CHECKED_PROPS})
                    for el in fresh.gui.values()
                    if el.kind in INPUT_KINDS
                }
        yield process
    finally:
        process.stop()


# --------------------------------------------------------------------------- helpers


def _plain(x):
    """Lists (as msgpack delivers tuples) as tuples, recursively, for comparisons."""
    if isinstance(x, (list, tuple)):
        return tuple(_plain(v) for v in x)
    return x


def _short(x) -> str:
    text = repr(x)
    return text if len(text) <= 80 else f"{text[:60]}... ({len(text)} chars)"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def invalid(kind: str, value, props: dict, initial) -> str | None:
    """Why ``value`` is not a valid value of an input with the pre-attack ``props``, or None."""
    value = _plain(value)
    if kind == NUMBER:
        if not _is_number(value) or not math.isfinite(value):
            return "not a finite number"
        lo, hi = props["min"], props["max"]
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return f"outside [{lo}, {hi}]"
    elif kind == VECTOR:
        n = len(initial)
        if not isinstance(value, tuple) or len(value) != n:
            return f"not {n} numbers"
        if not all(_is_number(v) and math.isfinite(v) for v in value):
            return "not all finite numbers"
        for bound, outside in ((props["min"], lambda v, b: v < b), (props["max"], lambda v, b: v > b)):
            if bound is not None and any(outside(v, b) for v, b in zip(value, bound) if b is not None):
                return f"outside min {props['min']} / max {props['max']}"
    elif kind in (CHOICE, GROUP):
        if not isinstance(value, str) or value not in props["options"]:
            return f"not one of the options {props['options']}"
    elif kind == FLAG:
        if not isinstance(value, bool):
            return "not a bool"
    elif kind == TEXT and not isinstance(value, str):
        return "not a string"
    return None


def hostile_values(kind: str, initial, props: dict) -> list:
    """What a hostile client sends as the value of an input of this kind."""
    if kind == NUMBER:
        lo, hi = props["min"], props["max"]
        beyond = [hi + 10.0 * (abs(hi) + 1.0)] if hi is not None else []
        beyond += [lo - 10.0 * (abs(lo) + 1.0)] if lo is not None else []
        return [NAN, INF, -INF, 1e308, -1e308, -0.0, 5e-324, 2**63 - 1, -(2**63), "nan", "inf", "-inf",
                "1e308", *beyond, *WRONG_TYPES]  # fmt: skip
    if kind == VECTOR:
        n = len(initial)
        return [[NAN] * n, [INF] * n, [-INF] * n, [1e308] * n, [-1e308] * n, [-0.0] * n, [-1.0] * n,
                [1e308] + [0.0] * (n - 1), [1.0] * (n - 1), [1.0] * (n + 1), [None] * n, [True] * n,
                ["nan"] * n, [[1.0]] * n, "1" * n, 1.0, *WRONG_TYPES]  # fmt: skip
    if kind in (CHOICE, GROUP):
        first = props["options"][0]
        shipped = APP_DIR.parent / "static_presets" / "straight_start.toml"
        return [*HOSTILE_STRINGS, first + "\x00", " " + first, first.upper(), first.lower() + " ",
                str(shipped), NAN, 1, 1.5, None, True, [first], {first: 1}]  # fmt: skip
    if kind == FLAG:
        return ["evil", None, 0, NAN, [], {}, "A" * 1000]
    return [None, 1, NAN, [], {}, "A" * 100_000]


# Properties a browser never sends, one forgery per message (viser refuses a whole message as
# soon as one name is unknown to it), then values smuggled in front of a forged property.
FORGED_PROPS = [
    {"disabled": True},
    {"visible": False},
    {"label": "pwned"},
    {"hint": "<img src=x onerror=alert(1)>"},
    {"min": -1e9},
    {"max": 1e9},
    {"step": 0.0},
    {"options": ["evil"]},
    {"order": -1e9},
    {"precision": 99},
    {"no_such_property": 1},
    {"value": NAN, "min": -1e9},
    {"value": 1e308, "no_such_property": 1},
]


class Hostile:
    """A hostile client that reconnects whenever the server drops it (and counts the drops)."""

    def __init__(self, url: str, **kwargs):
        self.url, self.kwargs, self.drops = url, kwargs, 0
        self.client = ViserClient(url, **kwargs)

    def send(self, uuid: str, updates: dict) -> None:
        for _ in range(2):
            try:
                if self.client.closed.is_set():
                    raise ConnectionError("closed")
                self.client.send_updates(uuid, updates)
                return
            except Exception:  # the server dropped us: come back, as an attacker would
                self.drops += 1
                self.client.close()
                self.client = ViserClient(self.url, **self.kwargs)

    def close(self) -> None:
        self.client.close()


def settle(observer: ViserClient, uuids, since: float, ok=lambda uuid: True) -> None:
    """Wait until every widget in ``uuids`` is quiet (nothing about it arrived for QUIET_SECONDS)
    and ``ok``, or until SETTLE_SECONDS after ``since``."""
    deadline = since + SETTLE_SECONDS
    while time.monotonic() < deadline:
        now = time.monotonic()
        with observer.lock:
            quiet = all(
                now - max(since, el.changed_at) >= QUIET_SECONDS
                for el in (observer.gui.get(uuid) for uuid in uuids)
                if el is not None
            )
        if quiet and all(ok(uuid) for uuid in uuids):
            return
        time.sleep(0.02)


def attack_values(
    app, hostile: Hostile, observer: ViserClient, uuids: list[str], failures: list[str], who: str = ""
) -> None:
    """Send the widgets their hostile values, round by round (one value per widget at a time);
    after each round every widget must settle at a valid value as a well-behaved client shows it."""
    plans = {}
    for uuid in uuids:
        kind, initial, props = app.baseline[uuid]
        plans[uuid] = hostile_values(INPUT_KINDS[kind], initial, props)

    def why(uuid: str) -> str | None:
        kind, initial, props = app.baseline[uuid]
        return invalid(INPUT_KINDS[kind], shown(observer, uuid)[0], props, initial)

    for r in range(max(len(plan) for plan in plans.values())):
        sent = {uuid: plan[r] for uuid, plan in plans.items() if r < len(plan)}
        for uuid, value in sent.items():
            hostile.send(uuid, {"value": value})
        settle(observer, sent, time.monotonic(), ok=lambda uuid: why(uuid) is None)
        broken = [uuid for uuid in sent if why(uuid)]
        for uuid in broken:
            failures.append(
                f"{label_of(app, uuid)}: {who + ' ' if who else ''}sent value={_short(sent[uuid])} -> "
                f"a well-behaved client shows "
                f"{_short(shown(observer, uuid)[0])} ({why(uuid)}) {SETTLE_SECONDS:g} s later"
            )
            observer.set_value(uuid, app.baseline[uuid][1])  # put it back: judge the next value alone
        if broken:
            settle(observer, broken, time.monotonic())


def attack_every_input(app, hostile: Hostile, observer: ViserClient, failures: list[str], who: str = ""):
    """Hostile values for every input. Numbers and vectors are independent settings, attacked
    side by side; a dropdown can change other widgets (a preset sets slider ranges), so each goes
    alone; buttons and button groups show no value to other clients, so they are only sent."""
    numeric = [uuid for uuid, kind, *_ in inputs_of(app) if INPUT_KINDS[kind] in (NUMBER, VECTOR)]
    attack_values(app, hostile, observer, numeric, failures, who)
    for uuid, kind, *_ in inputs_of(app):
        if kind not in (BUTTON, BUTTON_GROUP) and INPUT_KINDS[kind] not in (NUMBER, VECTOR):
            attack_values(app, hostile, observer, [uuid], failures, who)
    for uuid, kind, initial, props in inputs_of(app, {BUTTON, BUTTON_GROUP}):
        for value in hostile_values(INPUT_KINDS[kind], initial, props):
            hostile.send(uuid, {"value": value})
            time.sleep(0.005)


def shown(client: ViserClient, uuid: str):
    with client.lock:
        el = client.gui.get(uuid)
        return (el.value, dict(el.props)) if el is not None else (None, None)


def readouts(client: ViserClient) -> str | None:
    """The markdown inside the "Readouts" folder, as this client shows it."""
    with client.lock:
        folders = [
            el.uuid for el in client.gui.values() if el.kind == "GuiFolderMessage" and el.label == "Readouts"
        ]
        texts = [
            el.props.get("_markdown", "")
            for el in client.gui.values()
            if el.kind == "GuiMarkdownMessage" and el.container_uuid in folders
        ]
    return "\n".join(texts) if texts else None


NON_FINITE_TEXT = re.compile(r"(?i)\b(nan|inf|infinity)\b")


def inputs_of(app, kinds=None):
    return [(uuid, *entry) for uuid, entry in app.baseline.items() if kinds is None or entry[0] in kinds]


def label_of(app, uuid: str) -> str:
    return repr(app.baseline[uuid][2]["label"])


def garbage_frames(slider_uuid: str) -> list[tuple[str, bytes | str]]:
    rng = random.Random(7)
    update = encode(vm.GuiUpdateMessage(slider_uuid, {"value": 0.0}))
    return [
        ("256 random bytes", bytes(rng.getrandbits(8) for _ in range(256))),
        ("2 MiB of random bytes", rng.randbytes(2 * 2**20)),
        ("a zstd frame of random bytes", zstandard.ZstdCompressor().compress(rng.randbytes(512))),
        ("a zstd frame of a valid message", zstandard.ZstdCompressor().compress(update)),
        ("an empty binary frame", b""),
        ("a text frame", "hello"),
        ("msgpack of an unknown message type", msgspec.msgpack.encode({"type": "NoSuchMessage"})),
        ("msgpack of a list", msgspec.msgpack.encode([1, 2, 3])),
        ("GuiUpdateMessage without fields", msgspec.msgpack.encode({"type": "GuiUpdateMessage"})),
        (
            "GuiUpdateMessage with wrong field types",
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": 5, "updates": [1]}),
        ),
        (
            "GuiUpdateMessage with updates as a list",
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": slider_uuid, "updates": [1]}),
        ),
        (
            "GuiUpdateMessage with an unknown field",
            msgspec.msgpack.encode(
                {"type": "GuiUpdateMessage", "uuid": slider_uuid, "updates": {"value": 0.0}, "x": 1}
            ),
        ),
        ("a truncated message", update[: len(update) // 2]),
        ("msgpack nested 100,000 deep", b"\x91" * 100_000 + b"\xc0"),
        ("a msgpack extension type", b"\xc7\x01\x05x"),
    ]


# --------------------------------------------------------------------------- the attack


@pytest.mark.slow
def test_hostile_client_cannot_break_the_app(app, capsys):
    """Hostile values, types, options, forged properties, garbage and a button storm; then all is well."""
    assert app.baseline, "the app shows no inputs"
    failures: list[str] = []
    observer = ViserClient(app.url)  # a well-behaved browser watching the whole attack
    hostile = Hostile(app.url)
    started = time.monotonic()
    try:
        # 1. Every input: non-finite and huge numbers, wrong types, options that are not offered.
        attack_every_input(app, hostile, observer, failures)

        # 2. Forged properties on every input (checked below, after the attack).
        for uuid, *_ in inputs_of(app):
            for updates in FORGED_PROPS:
                hostile.send(uuid, updates)
            time.sleep(0.02)

        # 3. Garbage frames, each on a fresh connection (viser drops a connection it cannot decode).
        slider = next(uuid for uuid, kind, *_ in inputs_of(app) if kind == "GuiSliderMessage")
        for name, frame in garbage_frames(slider):
            with contextlib.closing(ViserClient(app.url)) as junk:
                with contextlib.suppress(Exception):
                    junk.send_raw(frame)
                junk.closed.wait(2.0)
            if not app.alive():
                failures.append(f"the server died after {name}")
                break

        # 4. A button storm: thousands of clicks in a burst, every button and button-group option.
        clicks = []
        for uuid, _kind, _initial, props in inputs_of(app, {BUTTON_GROUP}):
            clicks += [(uuid, option) for option in props["options"]]
        for uuid, _kind, _initial, props in inputs_of(app, {BUTTON}):
            if "download" not in props["label"].lower():
                clicks.append((uuid, True))
        downloads = [
            uuid for uuid, kind, *_ in inputs_of(app, {BUTTON}) if "download" in label_of(app, uuid).lower()
        ]
        storm_end = time.monotonic() + STORM_SECONDS
        for i in range(STORM_CLICKS):
            if time.monotonic() > storm_end:
                failures.append(f"the button storm took over {STORM_SECONDS} s: only {i} clicks sent")
                break
            uuid, value = clicks[i % len(clicks)]
            hostile.send(uuid, {"value": value})
        for uuid in downloads:
            for _ in range(50):
                hostile.send(uuid, {"value": True})
        attack_seconds = time.monotonic() - started
    finally:
        hostile.close()
        observer.close()

    # ---- after the attack: a new, well-behaved client checks everything.
    assert app.alive(), f"the server process died during the attack; its output:\n{app.log()[-5000:]}"
    with urllib.request.urlopen(app.url, timeout=30) as page:
        assert page.status == 200, f"the page answers HTTP {page.status}"
    time.sleep(1.0)
    checker = ViserClient(app.url, timeout=60.0)
    try:
        for uuid, kind, initial, props in inputs_of(app):
            value, now_props = shown(checker, uuid)
            if now_props is None:
                failures.append(f"{label_of(app, uuid)}: gone after the attack")
                continue
            why = invalid(INPUT_KINDS[kind], value, props, initial)
            if why:
                failures.append(
                    f"{label_of(app, uuid)}: after the attack a new client shows {_short(value)} ({why})"
                )
            for name in CHECKED_PROPS:
                if _plain(now_props.get(name)) != props[name]:
                    failures.append(
                        f"{label_of(app, uuid)}: property {name!r} was {_short(props[name])} before the "
                        f"attack, a new client sees {_short(now_props.get(name))} (forged or lost)"
                    )
        text = readouts(checker)
        if text is None:
            failures.append("no markdown in the 'Readouts' folder")
        elif NON_FINITE_TEXT.search(text):
            failures.append(f"the readouts show non-finite numbers:\n{text}")

        drive_failure = _drive_the_arm(checker)
        if drive_failure:
            failures.append(drive_failure)
        assert not checker.errors, f"frames the client could not decode: {checker.errors}"
    finally:
        checker.close()
    with capsys.disabled():
        print(f"\n[hostile] attack took {attack_seconds:.1f} s; hostile client dropped {hostile.drops} times")
    assert not failures, f"{len(failures)} problems after the hostile client:\n" + "\n".join(failures)


def _drive_the_arm(client: ViserClient) -> str | None:
    """Reset, Play, tau_3 to its max: the backbone spline must move. A message if it does not."""

    def points():
        with client.lock:
            node = client.scene.get("/arm/backbone")
            return None if node is None else np.asarray(node["points"], dtype=float).copy()

    try:
        client.click("Reset")
        time.sleep(0.5)
        before = points()
        if before is None:
            return "the scene has no '/arm/backbone' spline"
        client.click("Play")
        tau3 = client.find("tau_3")
        client.set_value(tau3.uuid, tau3.props["max"])
        moved = client.wait_for(
            lambda: (
                (p := points()) is not None and p.shape == before.shape and np.max(np.abs(p - before)) > 1e-3
            ),
            15.0,
        )
        client.click("Pause")
    except Exception as exc:
        return f"a well-behaved client could not drive the arm: {type(exc).__name__}: {exc}"
    if not moved:
        return "after Reset, Play and tau_3 at its max, the '/arm/backbone' spline did not move within 15 s"
    return None


TARGET = "/control/target"
HOSTILE_POSES = [
    ((math.nan, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)),
    ((0.5, 0.0, math.inf), (1.0, 0.0, 0.0, 0.0)),
    ((1e308, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)),
    ((5.5, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)),  # beyond the declared target range
    ((0.5, 0.0, -7.0), (1.0, 0.0, 0.0, 0.0)),
    ((0.5, 0.0), (1.0, 0.0, 0.0, 0.0)),  # wrong lengths
    ((0.5, 0.0, 0.2, 1.0), (1.0, 0.0, 0.0)),
]


def _control_line(client: ViserClient) -> str:
    text = readouts(client) or ""
    return next((line for line in text.splitlines() if "| control |" in line), "")


def test_forged_target_poses_never_reach_the_controller(app):
    """Gizmo poses from a browser: non-finite, out of range or malformed ones are dropped before viser
    stores or echoes them; a valid one off the plane or rotated is projected onto the plane."""
    with ViserClient(app.url) as hostile, ViserClient(app.url) as observer:
        deadline = time.monotonic() + STARTUP_SECONDS  # a first start compiles the controllers after the arm
        while time.monotonic() < deadline and "tip impedance" not in _control_line(observer):
            hostile.set_value(hostile.find("mode").uuid, "tip impedance")
            observer.wait_for(lambda: "tip impedance" in _control_line(observer), 3.0)
        assert "tip impedance" in _control_line(observer), "choosing a mode did not start the controller"
        hostile.send_message(
            vm.TransformControlsUpdateMessage(TARGET, wxyz=(0.9, 0.1, 0.3, 0.2), position=(0.6, 0.25, 0.2))
        )
        assert observer.wait_for(lambda: "target (+0.6000, +0.2000)" in _control_line(observer), 10.0), (
            f"a valid drag did not move the target: {_control_line(observer)!r}"
        )
        assert observer.wait_for(
            lambda: observer.scene.get(TARGET, {}).get("position") == (0.6, 0.0, 0.2), 5.0
        )
        for position, wxyz in HOSTILE_POSES:
            hostile.send_raw(
                msgspec.msgpack.encode(
                    {
                        "type": "TransformControlsUpdateMessage",
                        "name": TARGET,
                        "wxyz": wxyz,
                        "position": position,
                        "owner": "",
                    }
                )
            )
        hostile.send_message(
            vm.TransformControlsUpdateMessage("/arm/backbone", wxyz=(1.0, 0.0, 0.0, 0.0), position=(9, 9, 9))
        )
        time.sleep(1.5)
        assert "target (+0.6000, +0.2000)" in _control_line(observer), _control_line(observer)
        with observer.lock:
            shown = list(observer.positions.get(TARGET, []))
        for position in shown:
            assert all(math.isfinite(v) for v in position) and position[1] == 0.0, shown
            assert abs(position[0]) <= 5.0 and abs(position[2]) <= 5.0, shown
        assert any("Not applied" in str(n.get("title")) for n in hostile.notifications)
        hostile.set_value(hostile.find("mode").uuid, "manual (torque sliders)")
        assert observer.wait_for(lambda: _control_line(observer) == "", 10.0), (
            f"back to manual, the readouts still show {_control_line(observer)!r}; "
            f"the server's output ends:\n{app.log()[-3000:]}"
        )


@pytest.mark.slow
def test_client_that_never_sent_a_camera_cannot_push_values(app):
    """viser runs no callback for a client before its first camera message, but it does store and
    broadcast that client's values: they must not stick either."""
    failures: list[str] = []
    observer = ViserClient(app.url)
    ghost = Hostile(app.url, send_camera=False)
    try:
        attack_every_input(app, ghost, observer, failures, who="a client without a camera message")
    finally:
        ghost.close()
        observer.close()
    assert app.alive(), "the server died"
    assert not failures, f"{len(failures)} problems:\n" + "\n".join(failures)


# Attributes of viser's server-side handle state (not props): viser 1.1.1 lets a client set any
# attribute the state object has. Each goes to its own widget so one cannot mask another.
FORGED_INTERNALS = [
    ("tau_1", {"update_cb": []}),
    ("tau_2", {"sync_cb": None}),
    ("tau_3", {"removed": True}),
    ("tau_4", {"uuid": "forged-uuid"}),
    ("tau_5", {"gui_api": None}),
    ("tau_6", {"props": {}}),
    ("speed factor", {"is_button": True}),
    ("mass [kg]", {"update_timestamp": "evil"}),
    ("radius [m]", {"parent_container_id": "evil"}),
]


def _tau_readouts(text: str) -> list[float] | None:
    """tau_1..tau_6 as the readouts show them (rows "tau 1-3" and "tau 4-6")."""
    values = []
    for row in ("tau 1-3", "tau 4-6"):
        line = next((ln for ln in text.splitlines() if row in ln), None)
        if line is None:
            return None
        cell = line.split("|")[2] if line.count("|") >= 3 else line
        values += [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?", cell)]
    return values if len(values) == 6 else None


def _value(client: ViserClient, uuid: str):
    el = client.gui.get(uuid)
    return None if el is None else el.value


def _check_tau_readouts(watcher: ViserClient, taus: list[float], what: str, failures: list[str]) -> None:
    """Within 5 s the readouts must show the engine using ``taus`` (3 significant digits)."""
    seen = None
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        seen = _tau_readouts(readouts(watcher) or "")
        if seen is not None and np.allclose(seen, taus, rtol=1e-2, atol=1e-9):
            return
        time.sleep(0.1)
    if seen is None:
        failures.append(f"the readouts have no 'tau 1-3' / 'tau 4-6' rows of 3 numbers:\n{readouts(watcher)}")
        return
    for i, (s, t) in enumerate(zip(seen, taus)):
        if not math.isclose(s, t, rel_tol=1e-2, abs_tol=1e-9):
            label, updates = FORGED_INTERNALS[i]
            failures.append(
                f"{label!r}: after a client sent {updates}, {what}: the engine should use {t!r}, "
                f"its input (readouts) is {s!r}"
            )


def test_forged_handle_internals_cannot_detach_a_widget(app):
    """After a client forges viser's handle attributes, the widget still syncs and still drives the engine."""
    failures: list[str] = []
    hostile = Hostile(app.url)
    driver, watcher = ViserClient(app.url), ViserClient(app.url)
    try:
        for label, updates in FORGED_INTERNALS:
            hostile.send(driver.find(label).uuid, updates)
        time.sleep(0.5)
        expected = {}
        for label, _updates in FORGED_INTERNALS:
            el = driver.find(label)
            lo, hi, step = (float(el.props[k]) for k in ("min", "max", "step"))
            target = lo + step * round(0.73 * (hi - lo) / step)
            if target == el.value:
                target = lo + step * round(0.27 * (hi - lo) / step)
            driver.set_value(el.uuid, target)
            expected[label] = target
        for label, updates in FORGED_INTERNALS:
            uuid = driver.find(label).uuid
            if not watcher.wait_for(lambda u=uuid, v=expected[label]: _value(watcher, u) == v, 3.0):
                failures.append(
                    f"{label!r}: after a client sent {updates}, a well-behaved client set "
                    f"{expected[label]!r} and another one still shows {_value(watcher, uuid)!r}"
                )
        taus = [expected[f"tau_{i + 1}"] for i in range(6)]
        _check_tau_readouts(watcher, taus, "a well-behaved client set it", failures)
        # The server writes these widgets too (here: "zero all"); those writes must reach every client.
        zero = [el.label for el in driver.gui.values() if el.kind == BUTTON and "zero" in el.label.lower()]
        if zero:
            driver.click(zero[0])
            for i in range(6):
                label, updates = FORGED_INTERNALS[i]
                uuid = driver.find(label).uuid
                if not watcher.wait_for(lambda u=uuid: _value(watcher, u) == 0.0, 3.0):
                    failures.append(
                        f"{label!r}: after a client sent {updates}, {zero[0]!r} was pressed and another "
                        f"client still shows {_value(watcher, uuid)!r}"
                    )
            _check_tau_readouts(watcher, [0.0] * 6, f"{zero[0]!r} was pressed", failures)
    finally:
        hostile.close()
        driver.close()
        watcher.close()
    assert app.alive(), "the server died"
    notes = [f"{n.get('title')}: {n.get('body')}" for n in driver.notifications]
    assert not failures, "\n".join(
        [*failures, f"the driver was told: {notes}", f"the server's output ends:\n{app.log()[-3000:]}"]
    )


OBSTACLE = "/world/obstacle0"
PULL = "/world/pull"


def _pull_line(client: ViserClient) -> str:
    text = readouts(client) or ""
    return next((line for line in text.splitlines() if "| pull |" in line), "")


def _click(name: str, origin, direction) -> bytes:
    return msgspec.msgpack.encode(
        {"type": "SceneNodeClickMessage", "name": name, "instance_index": None, "ray_origin": origin,
         "ray_direction": direction, "screen_pos": (0.5, 0.5), "modifier": None, "owner": ""}
    )  # fmt: skip


def _pose(name: str, position, wxyz=(1.0, 0.0, 0.0, 0.0)) -> bytes:
    return msgspec.msgpack.encode(
        {"type": "TransformControlsUpdateMessage", "name": name, "wxyz": wxyz, "position": position,
         "owner": ""}
    )  # fmt: skip


def _shown_positions_ok(observer: ViserClient, name: str, limit: float) -> list:
    with observer.lock:
        shown = list(observer.positions.get(name, []))
    ok = [all(math.isfinite(v) for v in p) and p[1] == 0.0 and max(map(abs, p)) <= limit for p in shown]
    return [p for p, good in zip(shown, ok) if not good]


def test_forged_obstacle_and_pull_poses_and_clicks_are_dropped(app):
    """An obstacle's gizmo and the pull's handle take only finite poses within their declared ranges
    (projected onto the plane); a click whose ray is not finite or misses the arm starts no pull."""
    with ViserClient(app.url) as hostile, ViserClient(app.url) as observer:
        while observer.wait_for(lambda: OBSTACLE in observer.scene, 1.0):  # leftovers of the storm
            hostile.click("remove obstacle")
            observer.wait_for(lambda: OBSTACLE not in observer.scene, 2.0)
        hostile.click("Pause")
        hostile.click("add disc")
        assert observer.wait_for(lambda: OBSTACLE in observer.scene, 10.0), "add disc drew no obstacle"
        hostile.send_raw(_pose(OBSTACLE, (0.4, 0.3, -0.5), (0.9, 0.1, 0.3, 0.2)))  # valid, off the plane
        moved = (0.4, 0.0, -0.5)
        assert observer.wait_for(lambda: observer.scene.get(OBSTACLE, {}).get("position") == moved, 5.0)
        for position, wxyz in [*HOSTILE_POSES, ((2.5, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))]:
            for name in (OBSTACLE, "/world/obstacle7", PULL):
                hostile.send_raw(_pose(name, position, wxyz))
        bad_rays = [
            ((math.nan, -1.0, 0.0), (0.0, 1.0, 0.0)),
            ((0.5, -1.0, 0.0), (math.inf, 1.0, 0.0)),
            ((0.5, -1.0, 0.0), (1.0, 0.0, 0.0)),  # parallel to the motion plane
            ((0.5, -1.0, 0.0), (0.0, -1.0, 0.0)),  # pointing away from it
            ((4.0, -1.0, 4.0), (0.0, 1.0, 0.0)),  # far from the arm
            ((1e308, -1.0, 0.0), (1e308, 1e-300, 0.0)),
        ]
        for origin, direction in bad_rays:
            hostile.send_raw(_click("/arm/section3", origin, direction))
        hostile.send_raw(_click("/arm/section3", (0.5, 0.0), (0.0, 1.0, 0.0)))  # malformed
        time.sleep(1.5)
        assert app.alive()
        assert _pull_line(observer) == "", f"a forged click started a pull: {_pull_line(observer)}"
        assert observer.scene.get(OBSTACLE, {}).get("position") == (0.4, 0.0, -0.5)
        assert not _shown_positions_ok(observer, OBSTACLE, 2.0)
        assert "/world/obstacle7" not in observer.positions
        # A real click on the arm: the ray through the middle of its backbone.
        with observer.lock:
            points = np.asarray(observer.scene["/arm/backbone"]["points"], dtype=float).reshape(-1, 3)
        x, _, z = points[len(points) // 2]
        hostile.send_raw(_click("/arm/section2", (float(x), -1.0, float(z)), (0.0, 1.0, 0.0)))
        assert observer.wait_for(lambda: " u = " in _pull_line(observer), 10.0), "a click on the arm: no pull"
        for position, wxyz in HOSTILE_POSES:
            hostile.send_raw(_pose(PULL, position, wxyz))
        hostile.send_raw(_pose(PULL, (0.5, 0.2, 0.6), (0.9, 0.1, 0.3, 0.2)))  # valid
        moved_to = "(+0.500, +0.600)"
        assert observer.wait_for(lambda: moved_to in _pull_line(observer), 5.0), _pull_line(observer)
        time.sleep(0.5)
        assert not _shown_positions_ok(observer, PULL, 5.0)
        hostile.click("release pull")
        assert observer.wait_for(lambda: _pull_line(observer) == "", 5.0)
        hostile.click("remove obstacle")
        assert observer.wait_for(lambda: OBSTACLE not in observer.scene, 5.0)
        hostile.click("Play")


# --------------------------------------------------------------------------- the log


TRACEBACK_FRAME = re.compile(r'^\s*File "([^"]+)", line \d+, in (.+)$')


def tracebacks(log: str) -> list[list[str]]:
    """Every traceback in the log, as its lines (from "Traceback" to the exception line)."""
    found, current = [], None
    for line in log.splitlines():
        if line.startswith("Traceback (most recent call last):"):
            current = [line]
            found.append(current)
        elif current is not None:
            current.append(line)
            if line and not line.startswith((" ", "\t")):  # the exception line ends it
                current = None
    return found


def _in_app(path: str, app_dir: Path) -> bool:
    try:
        return Path(path).resolve().is_relative_to(app_dir)
    except (OSError, ValueError):
        return False


def test_server_stops_cleanly_and_its_log_has_no_app_traceback(app, capsys):
    """SIGTERM stops the attacked server; no traceback in its output goes through octarm_app code."""
    code = app.stop()
    log = app.log()
    found = tracebacks(log)
    in_app = [
        tb
        for tb in found
        if any(_in_app(m.group(1), app.app_dir) for ln in tb if (m := TRACEBACK_FRAME.match(ln)))
    ]
    library_only = [tb for tb in found if tb not in in_app]
    with capsys.disabled():
        print(f"\n[hostile] server log: {len(found)} tracebacks, {len(in_app)} through octarm_app code")
        kinds: dict[str, int] = {}
        for tb in library_only:
            kinds[tb[-1]] = kinds.get(tb[-1], 0) + 1
        for last, n in sorted(kinds.items(), key=lambda kv: -kv[1]):
            print(f"[hostile]   {n:4d} x library-only traceback ending {last[:150]!r}")
    assert code is not None, "the server did not stop within 30 s of SIGTERM"
    assert code == 0, f"the server exited with code {code} after SIGTERM"
    if in_app:
        groups: dict[tuple, list[list[str]]] = {}  # same app frames and exception type: one group
        for tb in in_app:
            frames = tuple(
                ln.strip()
                for ln in tb
                if (m := TRACEBACK_FRAME.match(ln)) and _in_app(m.group(1), app.app_dir)
            )
            groups.setdefault((frames, tb[-1].split(":")[0]), []).append(tb)
        excerpt = "\n\n".join(
            f"{len(tbs)} x, e.g.:\n" + "\n".join(ln[:200] for ln in tbs[0][-12:]) for tbs in groups.values()
        )
        pytest.fail(f"{len(in_app)} tracebacks through octarm_app code, {len(groups)} kinds:\n{excerpt}")
