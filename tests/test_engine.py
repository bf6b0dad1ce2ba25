"""SimEngine without a browser: threading, commands, pacing, failures, bounded memory."""

from __future__ import annotations

import dataclasses
import math
import re
import threading
import time

import numpy as np
import pytest

from octarm_app.io.presets import load_preset
from octarm_app.kernels.layout import SAMPLE_T as COL_T
from octarm_app.live import engine as eng


@pytest.fixture(scope="module")
def preset():
    eng.warm_up()
    return load_preset("octarm_interactive")


@pytest.fixture
def engine(preset):
    e = eng.SimEngine(preset)
    e.start()
    yield e
    e.stop()


def post_and_wait(e: eng.SimEngine, command) -> None:
    assert e.wait_applied(e.post(command), timeout=5.0), f"{command} not applied within 5 s"


def test_start_stop_joins_thread(preset):
    """stop() ends the engine thread, even while it runs unpaced, and is idempotent."""
    e = eng.SimEngine(preset)
    e.start()
    assert e.alive
    post_and_wait(e, eng.SetSpeed(math.inf))
    post_and_wait(e, eng.Play())
    e.stop()
    assert not e.alive
    e.stop()
    assert not e.alive


def test_pause_step_reset(engine, preset):
    """Paused time stands still; Step advances exactly STEP_SECONDS; Reset restores the preset's state."""
    snap = engine.snapshot()
    assert snap.t == 0.0 and not snap.running
    time.sleep(0.3)
    assert engine.snapshot().t == 0.0
    post_and_wait(engine, eng.SetTau(2, 1.0))
    post_and_wait(engine, eng.Step())
    snap = engine.snapshot()
    assert snap.t == pytest.approx(eng.STEP_SECONDS, abs=1e-12)
    assert not np.array_equal(snap.q, preset.q0), "a push on d3 must move the arm"
    time.sleep(0.2)
    assert engine.snapshot().t == snap.t, "Step must not start the simulation"
    post_and_wait(engine, eng.Reset())
    snap = engine.snapshot()
    assert snap.t == 0.0
    np.testing.assert_array_equal(snap.q, preset.q0)
    np.testing.assert_array_equal(snap.qd, preset.qd0)
    assert snap.recorded == 1, "reset starts a new recording with the initial sample"


def test_commands_from_many_threads_apply_in_posting_order(engine):
    """Concurrent posts are applied in sequence order: the highest sequence number wins."""
    post_and_wait(engine, eng.Play())
    n_threads, per_thread = 8, 100
    last_posted: dict[int, tuple[int, tuple]] = {}
    lock = threading.Lock()

    def worker(k: int) -> None:
        rng = np.random.default_rng(k)
        for _ in range(per_thread):
            values = tuple(float(v) for v in rng.uniform(-0.25, 0.25, 6))  # inside every slider range
            seq = engine.post(eng.SetTauVector(values))
            with lock:
                if seq > last_posted.get(0, (0, ()))[0]:
                    last_posted[0] = (seq, values)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seq, values = last_posted[0]
    assert engine.wait_applied(seq, timeout=5.0)
    snap = engine.snapshot()
    assert snap.applied_seq >= seq
    np.testing.assert_array_equal(snap.tau_sliders, values)
    assert np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.qd))
    assert snap.failure is None


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_pacing_follows_wall_clock(engine, speed):
    """Over 3 s of wall time, simulated time advances at speed x wall time.

    Sampled at 20 Hz: the fitted rate is within 3 % of the speed factor, the
    engine never lags its wall-clock target by more than its contract
    (MAX_LAG_SECONDS, plus two ticks), and the real-time factor it reports is
    within 10 % (it is measured over the last RTF_WINDOW_SECONDS only).
    """
    post_and_wait(engine, eng.SetSpeed(speed))
    post_and_wait(engine, eng.Play())
    samples = []
    t_wall0 = time.monotonic()
    while time.monotonic() - t_wall0 < 3.0:
        snap = engine.snapshot()
        samples.append((time.monotonic(), snap.t, snap.realtime_factor))
        time.sleep(0.05)
    if engine.snapshot().resyncs:
        pytest.skip(f"the machine stalled the engine for > {eng.MAX_LAG_SECONDS} s (it resynchronised)")
    wall, sim, rtf = (np.array(column) for column in zip(*samples))
    rate = np.polyfit(wall - wall[0], sim, 1)[0]
    assert rate == pytest.approx(speed, rel=0.03)
    lag = speed * (wall - wall[0]) - (sim - sim[0])
    assert np.max(np.abs(lag)) <= speed * (eng.MAX_LAG_SECONDS + 2 * eng.TICK_SECONDS)
    assert np.median(rtf[wall - wall[0] > eng.RTF_WINDOW_SECONDS]) == pytest.approx(speed, rel=0.1)


def test_blow_up_pauses_and_keeps_the_trajectory(engine, preset):
    """A force that collapses section 1 pauses the engine with a message; all valid samples stay."""
    wide = dataclasses.replace(preset, tau_range=(80.0,) * 3 + preset.tau_range[3:])
    post_and_wait(engine, eng.LoadPreset(wide))
    post_and_wait(engine, eng.SetSpeed(math.inf))
    post_and_wait(engine, eng.SetTau(0, -60.0))  # K d = 100 N/m x 0.3 m: this collapses d1
    post_and_wait(engine, eng.Play())
    deadline = time.monotonic() + 20.0
    while engine.snapshot().failure is None and time.monotonic() < deadline:
        time.sleep(0.05)
    snap = engine.snapshot()
    assert snap.failure is not None and "d1" in snap.failure and "minimum length" in snap.failure
    assert not snap.running and engine.alive
    traj = engine.trajectory()
    assert len(traj) >= 2
    assert np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.qd))
    assert np.all(traj.q[:, :3] > preset.params.min_length)
    assert traj.q[-1, 0] < traj.q[0, 0], "the recording reaches toward the collapse"
    # Play is refused until the user resets; reset clears the failure.
    post_and_wait(engine, eng.Play())
    assert not engine.snapshot().running
    post_and_wait(engine, eng.SetTau(0, 0.0))
    post_and_wait(engine, eng.Reset())
    post_and_wait(engine, eng.Play())
    snap = engine.snapshot()
    assert snap.failure is None and snap.running


def test_exception_in_engine_thread_is_reported_not_fatal(preset, monkeypatch):
    """An unexpected error inside a tick pauses with 'internal error'; the thread keeps serving commands."""
    e = eng.SimEngine(preset)
    calls = {"n": 0}
    real = e._integrate

    def flaky(n):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("boom")
        real(n)

    monkeypatch.setattr(e, "_integrate", flaky)
    e.start()
    try:
        post_and_wait(e, eng.Play())
        deadline = time.monotonic() + 5.0
        while e.snapshot().failure is None and time.monotonic() < deadline:
            time.sleep(0.02)
        snap = e.snapshot()
        assert snap.failure is not None and "internal error" in snap.failure and "boom" in snap.failure
        assert e.alive
        post_and_wait(e, eng.Reset())
        assert e.snapshot().failure is None
    finally:
        e.stop()


def test_memory_cap_holds(preset):
    """With a small recorder the engine keeps exactly `capacity` newest samples, in time order."""
    capacity = 500
    e = eng.SimEngine(preset, recorder_capacity=capacity)
    e.start()
    try:
        post_and_wait(e, eng.SetSpeed(math.inf))
        post_and_wait(e, eng.Play())
        deadline = time.monotonic() + 20.0
        while e.snapshot().t < 5.0 and time.monotonic() < deadline:
            time.sleep(0.05)
        post_and_wait(e, eng.Pause())
        snap = e.snapshot()
        assert snap.t >= 5.0
        assert snap.recorded == capacity
        assert snap.recorder_dropped > 0
        traj = e.trajectory()
        assert len(traj) == capacity
        np.testing.assert_allclose(np.diff(traj.t), eng.RECORD_EVERY * eng.PHYSICS_DT, rtol=1e-9)
        assert traj.t[-1] == pytest.approx(snap.t, abs=eng.RECORD_EVERY * eng.PHYSICS_DT)
        rows = e.recent(1.0)
        assert rows[-1, COL_T] == traj.t[-1]
    finally:
        e.stop()


def test_recording_matches_a_reference_and_beats_fixed_step_rk4(preset):
    """The engine's samples match DOP853 at tight tolerances, closer than a 1 ms RK4 run does.

    The live engine integrates tick by tick (here: 50 Steps of 10 ms), so it
    is judged against an independent reference, and against the fixed-step
    RK4 it replaced: at the default preset it must be at least as accurate.
    """
    from octarm_app import Schedule, simulate

    tau = (0.0, 0.0, 4.0, 1.0, -0.5, 0.1)
    n_steps = 50
    e = eng.SimEngine(preset)
    e.start()
    try:
        post_and_wait(e, eng.SetTauVector(tau))
        for _ in range(n_steps):
            post_and_wait(e, eng.Step())
    finally:
        e.stop()
    traj = e.trajectory()
    t_end = n_steps * eng.STEP_SECONDS
    assert traj.t[-1] == pytest.approx(t_end)
    run = {"t_end": t_end, "dt": eng.PHYSICS_DT}
    args = (preset.params, preset.q0, preset.qd0, Schedule.constant(tau))
    ref = simulate(*args, **run, method="scipy", rtol=1e-12, atol=1e-14)
    rk4 = simulate(*args, **run, method="rk4")
    idx = np.round(traj.t / eng.PHYSICS_DT).astype(int)
    err_engine = np.max(np.abs(traj.q - ref.q[idx]))
    err_rk4 = np.max(np.abs(rk4.q[idx] - ref.q[idx]))
    assert err_rk4 > 0
    assert err_engine <= err_rk4, f"engine error {err_engine:.2e} > RK4 error {err_rk4:.2e}"
    np.testing.assert_allclose(traj.kinetic_energy, ref.kinetic_energy[idx], rtol=1e-5, atol=1e-12)


def test_param_update_applies_and_bad_update_is_a_notice(engine):
    """UpdateParams changes the engine's parameters; an invalid one leaves them and raises a notice."""
    post_and_wait(engine, eng.UpdateParams({"radius": 0.05}))
    assert engine.snapshot().params.radius == 0.05
    with pytest.raises(eng.InvalidCommandError, match="mass"):
        eng.UpdateParams({"mass": -1.0})


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: eng.SetTau(2, math.nan), "tau3"),
        (lambda: eng.SetTau(2, 1e308), "tau3"),
        (lambda: eng.SetTau(7, 1.0), "index"),
        (lambda: eng.SetTau(2.0, 1.0), "index"),
        (lambda: eng.SetTau(True, 1.0), "index"),
        (lambda: eng.SetTau(2, "1.0"), "tau3"),
        (lambda: eng.SetTauVector((1.0, 2.0)), "6 numbers"),
        (lambda: eng.SetTauVector((math.inf,) * 6), "tau1"),
        (lambda: eng.SetTauVector(None), "6 numbers"),
        (lambda: eng.SetSpeed(0.0), "speed"),
        (lambda: eng.SetSpeed(-0.0), "speed"),
        (lambda: eng.SetSpeed(-1.0), "speed"),
        (lambda: eng.SetSpeed(math.nan), "speed"),
        (lambda: eng.SetSpeed("x"), "speed"),
        (lambda: eng.SetInputSource("file:///etc/passwd"), "input_source"),
        (lambda: eng.SetInputSource("evil\x00"), "input_source"),
        (lambda: eng.UpdateParams({"no_such_field": 1.0}), "no_such_field"),
        (lambda: eng.UpdateParams({"mass": 1e308}), "mass"),
        (lambda: eng.UpdateParams({"mass": math.nan}), "mass"),
        (lambda: eng.UpdateParams({"gravity": (1e308, 1e308)}), "gravity[0]"),
        (lambda: eng.UpdateParams({"stiffness": (1.0,) * 5}), "stiffness"),
        (lambda: eng.UpdateParams({"mass_distribution": "evil"}), "mass_distribution"),
        (lambda: eng.UpdateParams({}), "non-empty"),
        (lambda: eng.Step(seconds=math.nan), "step"),
        (lambda: eng.Step(seconds=-1.0), "step"),
        (lambda: eng.LoadPreset("octarm_interactive"), "Preset"),
    ],
)
def test_invalid_commands_are_refused_when_built(build, field):
    """A command with a wrong type, a non-finite or out-of-range value or an unknown option never exists."""
    with pytest.raises(eng.InvalidCommandError, match=re.escape(field)):
        build()


def test_post_refuses_what_is_not_a_command(engine):
    with pytest.raises(eng.InvalidCommandError, match="not an engine command"):
        engine.post(("SetTau", 2, 1.0))


@pytest.mark.parametrize(
    "command",
    [
        eng.SetTau(2, 9.0),  # the default preset's tau_3 slider spans -8 .. 8 N
        eng.SetTauVector((0.0, 0.0, 0.0, 0.0, 0.0, -1.0)),  # tau_6 spans -0.3 .. 0.3 N m^2
        eng.UpdateParams(
            {"mass_distribution": "per_section", "section_masses": (0.5, 0.5, 0.4)}
        ),  # sum != 1.5
    ],
)
def test_commands_the_engine_cannot_apply_are_a_notice(engine, command):
    """Valid commands the current state cannot take change nothing, pause nothing, and give a notice."""
    post_and_wait(engine, eng.Play())
    before = engine.snapshot()
    seq = engine.post(command)
    assert engine.wait_applied(seq)
    snap = engine.snapshot()
    assert snap.notice_seq == before.notice_seq + 1 and snap.notice and snap.notice_command == seq
    np.testing.assert_array_equal(snap.tau_sliders, before.tau_sliders)
    assert snap.speed == before.speed and snap.input_source == before.input_source
    assert snap.params == before.params
    assert snap.failure is None and snap.running and engine.alive


def test_play_after_a_failure_says_to_reset(engine):
    engine._fail("section length d1 reached the minimum length")
    before = engine.snapshot()
    post_and_wait(engine, eng.Play())
    snap = engine.snapshot()
    assert not snap.running
    assert snap.notice_seq == before.notice_seq + 1 and "Reset" in snap.notice


def test_load_preset_switches_scenario_and_input_source(engine):
    """LoadPreset replaces parameters and state; a time-varying schedule drives the inputs."""
    step = load_preset("paper_step_extension")
    post_and_wait(engine, eng.LoadPreset(step))
    snap = engine.snapshot()
    assert snap.preset_name == "paper_step_extension" and snap.input_source == "schedule"
    assert snap.params == step.params
    np.testing.assert_array_equal(snap.q, step.q0)
    np.testing.assert_array_equal(snap.tau, step.schedule(0.0))
    for _ in range(3):
        post_and_wait(engine, eng.Step())
    traj = engine.trajectory()
    np.testing.assert_array_equal(traj.tau, np.array([step.schedule(t) for t in traj.t]))
    assert traj.info["input_source"] == "schedule" and traj.info["schedule"] == step.schedule.to_dict()


def test_export_of_a_full_ring_survives_overwrites(preset):
    """A download of a full recording that keeps recording skips only the rows overwritten meanwhile."""
    e = eng.SimEngine(preset, recorder_capacity=500)
    for _ in range(40):
        e._apply(eng.Step(0.1))  # 4 s at 200 Hz: the 500-row ring is full
    export, chunks = e.export()
    assert export.rows == 500
    e._apply(eng.Step(0.1))  # 20 more rows overwrite the 20 oldest before the first chunk is read
    rows = np.concatenate(list(chunks))
    assert rows.shape[0] == 480
    assert np.all(np.diff(rows[:, COL_T]) > 0)
    assert rows[-1, COL_T] == pytest.approx(4.0)


def test_pacer_follows_wall_time_and_resynchronises_after_a_stall():
    """Samples due = speed x wall time / dt; more than max_lag behind drops the backlog, once."""
    from octarm_app.live.pacing import Pacer

    dt = 1.0 / 1024  # binary fractions: the counts below are exact
    pacer = Pacer(dt=dt, max_lag=0.25, max_due=1000, window=1.0)
    assert pacer.due(100.0, 0, 2.0) == 0  # the first call sets the reference
    assert pacer.due(100.125, 0, 2.0) == 256  # 0.125 s of wall time at 2x
    assert pacer.due(100.125, 256, 2.0) == 0
    assert pacer.due(100.375, 256, 2.0) == 512  # 0.25 s behind at 2x: within the lag
    assert pacer.resyncs == 0
    assert pacer.due(100.75, 256, 2.0) == 0 and pacer.resyncs == 1  # 0.625 s behind: re-synchronise
    assert pacer.due(100.875, 256, 2.0) == 256  # paced again from the new reference
    assert pacer.due(0.0, 0, math.inf) == 1000  # unpaced: as much as allowed
    for wall, sim in ((10.0, 0.0), (10.5, 1.0), (11.0, 2.0)):
        pacer.record(wall, sim)
    assert pacer.realtime_factor() == pytest.approx(2.0)


def test_warm_up_compiles_everything_the_live_app_calls():
    """After `warm_up`, running every preset through the engine, its readouts, its drawing and its
    export compiles nothing more (a fresh interpreter: a compile there would stall the live engine
    for seconds on a first start)."""
    import subprocess
    import sys

    code = """
import json
from numba.core.registry import CPUDispatcher
import octarm_app.kernels.arm as arm, octarm_app.kernels.integrators as ki
import octarm_app.kernels.control as kc, octarm_app.kernels.kinematics as kk
from octarm_app.live import engine as eng
from octarm_app.io.presets import list_presets
from octarm_app.core.model import backbone, section_samples

def signatures():
    return {f"{m.__name__}.{n}": len(f.signatures) for m in (arm, ki, kc, kk) for n in dir(m)
            if isinstance(f := getattr(m, n), CPUDispatcher)}

eng.warm_up()
before = signatures()
for preset in list_presets():
    e = eng.SimEngine(preset)
    e._apply(eng.Step(0.02))
    e._apply(eng.SetInputSource("sliders"))
    e._apply(eng.UpdateParams({"mass": 2.0}))
    e._apply(eng.UpdateParams({"mass_distribution": "per_section", "section_masses": None}))
    e._apply(eng.Step(0.02))
    for mode in ("joint_pd", "computed_torque", "tip_impedance"):
        e._apply(eng.SetControlMode(mode))
        e._apply(eng.SetTarget(0.7, 0.2))
        e._apply(eng.SetControlGains(10.0, 0.8))
        e._apply(eng.Step(0.02))
    e._update_diagnostics(force=True)
    s = e.snapshot()
    backbone(s.q, 96)
    section_samples(s.q, 24)
    list(e.export()[1])
print(json.dumps({k: [before.get(k, 0), v] for k, v in signatures().items() if before.get(k, 0) != v}))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "{}", f"compiled after warm_up: {out.stdout}"
