"""The Runs folder (`app.runs.RunsPanel`) on a real viser server, its callbacks fed events directly:
loading, refusing bad files, scrubbing, locking to live time, starting live from a run, removing."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from panels import Client, runs_panel

from octarm_app import load_preset, simulate_preset
from octarm_app.app.runs import MAX_LOADED_RUNS, RunsPanel, display_name
from octarm_app.core.model import backbone
from octarm_app.io.trajectory_csv import csv_bytes
from octarm_app.live import engine as eng


@pytest.fixture
def panel():
    yield from runs_panel()


def upload(panel: RunsPanel, name: str, content: bytes, client=None):
    client = client or Client()
    event = SimpleNamespace(
        client=client, target=SimpleNamespace(value=SimpleNamespace(name=name, content=content))
    )
    panel._on_upload(event)
    return client


@pytest.fixture(scope="module")
def run():
    return simulate_preset(load_preset("vertical_gravity"), t_end=1.0)


def test_a_loaded_run_is_drawn_at_the_time_chosen(panel, run):
    p, engine, _ = panel
    client = upload(p, "gravity.csv", csv_bytes(run))
    assert client.notes == [] and len(p.runs) == 1
    loaded = p.runs[0]
    np.testing.assert_array_equal(loaded.traj.q, run.q)
    loaded.slider.value = 0.5  # the browser scrubs
    p._on_scrub(SimpleNamespace(client=client), loaded)
    p.update(engine.snapshot())
    i = int(np.searchsorted(run.t, 0.5, side="right")) - 1
    tip = loaded.ghost.spline.points[-1]
    assert tip[0] == pytest.approx(run.tip[i, 0], abs=1e-6) and tip[2] == pytest.approx(
        run.tip[i, 1], abs=1e-6
    )
    overlay = p.overlay(np.array([0.0, 1.0]), 1.0)
    np.testing.assert_allclose(overlay[-1], run.q[i], atol=1e-12)  # the plots' window ends at its time
    assert "live tip - run tip" in p.readout(engine.snapshot())


def test_locked_runs_follow_live_time_and_start_live_sets_the_state(panel, run):
    p, engine, applied = panel
    upload(p, "gravity.csv", csv_bytes(run))
    loaded = p.runs[0]
    loaded.lock.value = True
    engine._apply(eng.Step(0.3))
    p.update(engine.snapshot())
    assert loaded.run_t == pytest.approx(engine.snapshot().t)
    p._on_start_live(SimpleNamespace(client=Client()), loaded)
    i = loaded.index_at(loaded.run_t)
    assert isinstance(applied[-1], eng.SetState)
    np.testing.assert_array_equal(engine.snapshot().q, run.q[i])
    np.testing.assert_array_equal(engine.snapshot().qd, run.qd[i])


def test_bad_files_change_nothing_and_say_why(panel):
    p, _, _ = panel
    client = upload(p, "bad.csv", b"t,d1,d2,d3,k1,k2,k3\n0,0.3,0.3,0.3,0,0,0\n0.1,x,0.3,0.3,0,0,0\n")
    assert p.runs == []
    assert client.notes and "line 3, column d1" in client.notes[0][1]
    client = upload(p, "../../etc/passwd\n\x00", b"")
    assert p.runs == [] and "empty file" in client.notes[0][1]
    assert display_name("../../etc/passwd\n\x00") == "../../etc/passwd"  # shown as text, never opened


def test_at_most_max_runs_and_remove(panel, run):
    p, _, _ = panel
    data = csv_bytes(run)
    for _ in range(MAX_LOADED_RUNS):
        upload(p, "r.csv", data)
    client = upload(p, "one more.csv", data)
    assert len(p.runs) == MAX_LOADED_RUNS and "remove one first" in client.notes[0][1]
    p._on_remove(SimpleNamespace(client=client), p.runs[0])
    assert len(p.runs) == MAX_LOADED_RUNS - 1


def test_save_recording_downloads_the_live_run_as_a_viser_file(panel):
    from test_replay import backbone_frames

    p, engine, _ = panel
    client = Client()
    sent = []
    client.send_file_download = lambda name, data, save_immediately=False: sent.append((name, data))
    p._on_save(SimpleNamespace(client=client))
    assert sent == [] and "nothing recorded" in client.notes[0][1]
    engine._apply(eng.Step(0.5))
    p._on_save(SimpleNamespace(client=client))
    deadline = time.monotonic() + 60.0  # drawn in its own thread
    while not sent and time.monotonic() < deadline:
        time.sleep(0.05)
    ((name, data),) = sent
    assert name.endswith(".viser")
    _, frames = backbone_frames(data)
    q_end = engine.trajectory().q[-1]
    np.testing.assert_allclose(frames[-1][1], backbone(q_end, frames[-1][1].shape[0]), atol=1e-6)


def test_a_burst_of_save_clicks_draws_one_recording_and_refuses_the_rest(panel, monkeypatch):
    """Saving draws in its own thread, one at a time: the clicks return at once, and while one
    recording is drawn the others are refused with a notice (viser's callback pool stays free)."""
    import octarm_app.app.runs as runs_module

    p, engine, _ = panel
    engine._apply(eng.Step(0.2))
    release, drawing = threading.Event(), threading.Event()
    real_record_run = runs_module.record_run

    def slow_record_run(traj):
        drawing.set()
        assert release.wait(30.0)
        return real_record_run(traj)

    monkeypatch.setattr(runs_module, "record_run", slow_record_run)
    sent = []
    clients = [Client() for _ in range(20)]
    for client in clients:
        client.send_file_download = lambda name, data, save_immediately=False: sent.append(name)
    p._on_save(SimpleNamespace(client=clients[0]))
    assert drawing.wait(10.0)
    for client in clients[1:]:
        p._on_save(SimpleNamespace(client=client))  # would block here if drawn in the callback
    assert all("being saved" in c.notes[0][1] for c in clients[1:]), [c.notes for c in clients[1:]]
    assert clients[0].notes == [] and sent == []
    release.set()
    deadline = time.monotonic() + 60.0
    while not sent and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sent == ["octarm_run.viser"]
    deadline = time.monotonic() + 10.0
    while p._saving.locked() and time.monotonic() < deadline:
        time.sleep(0.05)
    p._on_save(SimpleNamespace(client=clients[1]))  # the next save starts once one is done
    deadline = time.monotonic() + 60.0
    while len(sent) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sent == ["octarm_run.viser"] * 2 and len(clients[1].notes) == 1


def test_an_upload_while_another_file_is_read_is_refused(panel, run, monkeypatch):
    """Files are read one at a time, so concurrent uploads can neither pile up in viser's callback
    pool nor load more than MAX_LOADED_RUNS between the count check and the add."""
    import octarm_app.app.runs as runs_module

    p, _, _ = panel
    release, reading = threading.Event(), threading.Event()
    real_read_run = runs_module.read_run

    def slow_read_run(*args):
        reading.set()
        assert release.wait(30.0)
        return real_read_run(*args)

    monkeypatch.setattr(runs_module, "read_run", slow_read_run)
    before = len(p.runs)
    data = csv_bytes(run)
    first = threading.Thread(target=upload, args=(p, "first.csv", data))
    first.start()
    assert reading.wait(10.0)
    second = upload(p, "second.csv", data)
    assert "being read" in second.notes[0][1]
    release.set()
    first.join(30.0)
    assert len(p.runs) == before + 1
    third = upload(p, "third.csv", data)
    assert third.notes == [] and len(p.runs) == before + 2
