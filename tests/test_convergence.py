"""Several browsers at once: every client ends up showing what the engine really uses.

Clients are protocol-level websocket clients (tests/viser_ws.py) that behave
like browsers: a changed input is shown locally and sent; viser never echoes
it to its sender. The app runs in this process so the tests can compare the
clients' views with the engine's own state.
"""

from __future__ import annotations

import math
import random
import threading
import time
from types import SimpleNamespace

import pytest
import viser
from viser_ws import ViserClient

import octarm_app.live.engine
from octarm_app.app.server import ArmApp, app_presets
from octarm_app.io.presets import load_preset
from octarm_app.live.engine import SimEngine

N_CLIENTS = 5
RACE_SECONDS = 5.0
SETTLE_SECONDS = 0.5  # after the last edit, every client must agree with the engine
MEASURE_SECONDS = 5.0  # how long to keep looking for agreement, for the reported time
STABLE_SECONDS = 0.3  # agreement counts once it has lasted this long

# Widget label -> how to read the value the engine uses from a snapshot.
TRUTH = {
    **{f"tau_{i + 1}": (lambda s, i=i: float(s.tau_sliders[i])) for i in range(6)},
    "mass [kg]": lambda s: float(s.params.mass),
    "radius [m]": lambda s: float(s.params.radius),
    "speed factor": lambda s: float(s.speed),
}


def test_client_value_reaches_the_server_callback_with_that_client():
    """The test client itself: a value it sets reaches on_update with its ClientHandle; others see it."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        slider = server.gui.add_slider("gain", min=0.0, max=1.0, step=0.01, initial_value=0.5)
        group = server.gui.add_button_group("run", ("Go", "Stop"))
        events: list = []
        slider.on_update(lambda e: events.append(("slider", e.client, slider.value)))
        group.on_click(lambda e: events.append(("group", e.client, e.target.value)))
        url = f"http://127.0.0.1:{server.get_port()}"
        with ViserClient(url) as sender, ViserClient(url) as other:
            assert sender.find("gain").value == 0.5 and sender.find("gain").props["max"] == 1.0
            sender.set_value("gain", 0.7)
            sender.click("Stop")
            deadline = time.monotonic() + 5.0
            while len(events) < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
            clients = list(server.get_clients().values())
            assert len(clients) == 2
            by_kind = {kind: (client, value) for kind, client, value in events}
            assert set(by_kind) == {"slider", "group"}, events
            assert by_kind["slider"][1] == 0.7 and by_kind["group"][1] == "Stop"
            senders = {by_kind["slider"][0].client_id, by_kind["group"][0].client_id}
            assert len(senders) == 1 and senders <= {c.client_id for c in clients}
            assert other.wait_for(lambda: other.find("gain").value == 0.7, 5.0), "not broadcast"
            assert sender.find("gain").value == 0.7, "the sender shows its own change"
    finally:
        server.stop()


@pytest.fixture(scope="module")
def live_app():
    """The real app (server, engine, publisher thread) in this process."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    preset = load_preset("octarm_interactive")
    octarm_app.live.engine.warm_up()
    engine = SimEngine(preset)
    app = ArmApp(server, engine, app_presets(preset))
    engine.start()
    stop = threading.Event()
    publisher = threading.Thread(target=app.publish_forever, args=(stop,), name="publisher", daemon=True)
    publisher.start()
    try:
        yield SimpleNamespace(url=f"http://127.0.0.1:{server.get_port()}", server=server, engine=engine)
    finally:
        stop.set()
        publisher.join(10.0)
        engine.stop()
        server.stop()


@pytest.fixture
def clients(live_app):
    opened = [ViserClient(live_app.url) for _ in range(N_CLIENTS)]
    yield opened
    for client in opened:
        client.close()


def _server_value(live_app, uuid: str):
    handle = live_app.server.gui._gui_input_handle_from_uuid.get(uuid)  # viser 1.1.x internals
    return None if handle is None else handle.value


def _disagreements(live_app, clients, labels) -> list[str]:
    """One line per widget whose clients differ from each other or from the engine."""
    snap = live_app.engine.snapshot()
    lines = []
    for label in labels:
        truth = TRUTH[label](snap)
        shown = []
        for client in clients:
            with client.lock:
                shown.append(client.find(label).value)
        if not all(isinstance(v, (int, float)) and float(v) == truth for v in shown):
            uuid = clients[0].find(label).uuid
            lines.append(
                f"{clients[0].find(label).label!r}: clients show {shown}, engine uses {truth!r}, "
                f"server handle holds {_server_value(live_app, uuid)!r}"
            )
    return lines


def _wait_for_agreement(live_app, clients, labels, since: float):
    """(lines disagreeing at since + SETTLE_SECONDS, seconds from since until the clients and the
    engine agreed for good, or None if they did not within MEASURE_SECONDS)."""
    at_settle = None
    agreed_since = None
    while True:
        now = time.monotonic()
        lines = _disagreements(live_app, clients, labels)
        agreed_since = None if lines else (agreed_since or now)
        if at_settle is None and now >= since + SETTLE_SECONDS:
            at_settle = lines
        stable = agreed_since is not None and now - agreed_since >= STABLE_SECONDS
        if at_settle is not None and (stable or now >= since + MEASURE_SECONDS):
            return at_settle, (agreed_since - since if stable else None)
        time.sleep(0.01)


@pytest.mark.slow
def test_racing_clients_converge_to_the_engine(live_app, clients, capsys, record_property):
    """5 clients edit the same 9 sliders at random for 5 s; 0.5 s later all show the engine's values."""
    labels = list(TRUTH)
    widgets = {label: clients[0].find(label) for label in labels}
    for el in widgets.values():
        assert not el.props["disabled"], f"{el.label!r} is disabled before the race"
    ranges = {label: (float(el.props["min"]), float(el.props["max"])) for label, el in widgets.items()}
    barrier = threading.Barrier(N_CLIENTS)
    sent = [0] * N_CLIENTS
    errors: list[str] = []

    def edit(k: int) -> None:
        rng = random.Random(1000 + k)
        client = clients[k]
        try:
            deadline = time.monotonic() + RACE_SECONDS
            while time.monotonic() < deadline:
                label = rng.choice(labels)
                lo, hi = ranges[label]
                client.set_value(widgets[label].uuid, rng.uniform(lo, hi))
                sent[k] += 1
                time.sleep(rng.uniform(0.002, 0.03))
            # Photo finish: every client changes the same slider at the same instant.
            barrier.wait(10.0)
            lo, hi = ranges["mass [kg]"]
            client.set_value(widgets["mass [kg]"].uuid, lo + (hi - lo) * (k + 1) / (N_CLIENTS + 1))
            sent[k] += 1
        except Exception as exc:  # reported below, with the thread's index
            errors.append(f"client {k}: {type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=edit, args=(k,)) for k in range(N_CLIENTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(RACE_SECONDS + 20.0)
    last_edit = time.monotonic()
    assert not errors, errors
    assert not any(t.is_alive() for t in threads), "an editing thread did not finish"

    disagreeing, agreed_after = _wait_for_agreement(live_app, clients, labels, last_edit)
    record_property("convergence_seconds", agreed_after)
    with capsys.disabled():
        took = "never (within 5 s)" if agreed_after is None else f"{agreed_after * 1e3:.0f} ms"
        print(
            f"\n[convergence] {sum(sent)} edits from {N_CLIENTS} clients; "
            f"all agreed with the engine after {took}"
        )
    assert all(not c.errors for c in clients), [c.errors for c in clients]
    assert not disagreeing, (
        f"{SETTLE_SECONDS} s after the last of {sum(sent)} racing edits the clients disagree "
        f"(all agreed after: {took}):\n" + "\n".join(disagreeing)
    )


@pytest.mark.parametrize(
    "label, bad",
    [("mass [kg]", math.nan), ("mass [kg]", -1.0), ("radius [m]", -1.0), ("tau_1", math.inf)],
    ids=["mass-nan", "mass-negative", "radius-negative", "tau1-inf"],
)
def test_refused_change_is_reported_and_every_client_shows_the_engine_value(live_app, clients, label, bad):
    """A refused change brings a notification to its sender and the engine's value back to everyone."""
    sender = clients[0]
    time.sleep(0.3)  # let earlier traffic settle
    before = TRUTH[label](live_app.engine.snapshot())
    with sender.lock:
        notices_before = len(sender.notifications)
    sender.set_value(label, bad)
    sent_at = time.monotonic()
    disagreeing, agreed_after = _wait_for_agreement(live_app, clients, [label], sent_at)
    after = TRUTH[label](live_app.engine.snapshot())
    notified = sender.wait_for(lambda: len(sender.notifications) > notices_before, 2.0)
    assert after == before, f"{label!r} = {bad!r} was applied: the engine went from {before!r} to {after!r}"
    assert notified, f"{label!r} = {bad!r} was refused but its sender got no notification"
    took = "never (within 5 s)" if agreed_after is None else f"{agreed_after * 1e3:.0f} ms"
    assert not disagreeing, (
        f"after {label!r} = {bad!r} was refused, {SETTLE_SECONDS} s later the clients do not all show "
        f"the engine's value (all agreed after: {took}):\n" + "\n".join(disagreeing)
    )
