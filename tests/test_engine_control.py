"""The live engine's control modes: commands checked, the same closed loop as `simulate`, exports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from octarm_app import simulate
from octarm_app.core.control import TipImpedance
from octarm_app.core.model import tip_pose
from octarm_app.io.presets import load_preset
from octarm_app.io.trajectory_csv import CONTROLLED_COLUMNS
from octarm_app.kernels import layout
from octarm_app.live.engine import (
    LIVE_ATOL,
    LIVE_RTOL,
    InvalidCommandError,
    LoadPreset,
    Reset,
    SetControlGains,
    SetControlMode,
    SetTarget,
    SimEngine,
    Step,
)


@pytest.mark.parametrize(
    "build",
    [
        lambda: SetControlMode("pid"),
        lambda: SetControlMode(None),
        lambda: SetTarget(math.nan, 0.2),
        lambda: SetTarget(0.5, math.inf),
        lambda: SetTarget(6.0, 0.0),
        lambda: SetTarget("0.5", 0.2),
        lambda: SetTarget(True, 0.2),
        lambda: SetControlGains(0.0, 1.0),
        lambda: SetControlGains(20.0, 5.0),
        lambda: SetControlGains(20.0, math.nan),
    ],
)
def test_control_commands_check_themselves(build):
    with pytest.raises(InvalidCommandError, match=r"control_mode|target_[xz]|omega|zeta"):
        build()


def test_target_without_a_controller_is_a_notice_not_a_change():
    engine = SimEngine(load_preset("octarm_interactive"))
    engine.start()
    try:
        seq = engine.post(SetTarget(0.7, 0.2))
        assert engine.wait_applied(seq)
        snap = engine.snapshot()
        assert snap.notice_command == seq and "no controller" in (snap.notice or "")
        assert snap.control_mode == "manual" and snap.target is None
    finally:
        engine.stop()


def test_engine_runs_the_same_closed_loop_as_simulate():
    """The engine's ticks (DP5(4), rtol 1e-7) and one `simulate` call give the same samples."""
    preset = load_preset("octarm_interactive")
    engine = SimEngine(preset)
    engine._apply(SetControlMode("tip_impedance"))
    engine._apply(SetTarget(0.7, 0.3))
    for _ in range(3):
        engine._apply(Step(0.5))  # three engine calls, each ending with a control step
    live = engine.trajectory()
    law = TipImpedance(target=(0.7, 0.3), tau_limit=preset.tau_range)
    run = simulate(
        preset.params, preset.q0, tau=law, t_end=1.5, method="adaptive", rtol=LIVE_RTOL, atol=LIVE_ATOL
    )
    keep = np.searchsorted(run.t, live.t)
    np.testing.assert_allclose(live.q, run.q[keep], rtol=0, atol=1e-12)
    # Row 0 was recorded at the reset, before the controller was switched on (slider torques).
    np.testing.assert_allclose(live.tau[1:], run.tau[keep][1:], rtol=0, atol=1e-9)
    assert live.control is not None
    np.testing.assert_allclose(live.control[1:], run.control[keep][1:], rtol=0, atol=1e-9)


def test_manual_after_control_holds_the_pose_and_exports_carry_the_controller():
    engine = SimEngine(load_preset("octarm_interactive"))
    engine._apply(SetControlMode("computed_torque"))
    engine._apply(SetTarget(0.7, 0.3))
    for _ in range(3):
        engine._apply(Step(1.0))
    held = engine.snapshot()
    assert held.control is not None and held.control[layout.K_TIP_ERROR] < 1e-3
    engine._apply(SetControlMode("manual"))
    np.testing.assert_allclose(engine.snapshot().tau_sliders, held.tau, rtol=0, atol=1e-12)
    engine._apply(Step(1.0))
    after = engine.snapshot()
    x, z, _ = tip_pose(after.q)
    assert math.hypot(x - 0.7, z - 0.3) < 2e-3, "the sliders took over the controller's last torques"
    export, chunks = engine.export()
    rows = np.concatenate(list(chunks))
    assert export.columns == CONTROLLED_COLUMNS and rows.shape[1] == len(CONTROLLED_COLUMNS)
    control = rows[:, len(CONTROLLED_COLUMNS) - layout.N_CONTROL_COLUMNS :]
    controlled = np.isfinite(control[:, 0])
    assert controlled.any() and not controlled.all(), "NaN where the sliders drove the arm"
    assert export.info["controller"] is None and export.info["controlled"] is True


def test_gains_follow_and_preset_controller_returns_on_reset():
    engine = SimEngine(load_preset("octarm_interactive"))
    engine._apply(LoadPreset(load_preset("control_tip_circle")))
    snap = engine.snapshot()
    assert snap.control_mode == "tip_impedance"
    engine._apply(Step(1.0))
    circle = engine.preset.controller.path
    np.testing.assert_allclose(engine.snapshot().target, circle.at(1.0), atol=1e-12)
    engine._apply(SetControlGains(10.0, 0.7))
    engine._apply(SetTarget(0.75, 0.25))  # a drag ends the path
    assert engine.snapshot().control_gains == (10.0, 0.7)
    engine._apply(Step(0.5))
    assert engine.snapshot().target == (0.75, 0.25)
    engine._apply(Reset())
    snap = engine.snapshot()
    assert snap.control_mode == "tip_impedance" and snap.control_gains == (20.0, 1.0)
    np.testing.assert_allclose(snap.target, circle.at(0.0), atol=1e-12)


def test_choosing_a_law_while_the_controllers_compile_is_a_notice():
    """The app compiles the controllers after the arm is live; a law chosen meanwhile waits, with a notice."""
    from octarm_app.live import engine as eng

    engine = SimEngine(load_preset("octarm_interactive"))
    eng.CONTROLLERS_COMPILING.set()
    try:
        with pytest.raises(InvalidCommandError, match="still being compiled"):
            engine._apply(SetControlMode("joint_pd"))
        assert engine.snapshot().control_mode == "manual"
        assert engine.snapshot().controllers_compiling
        engine._apply(SetControlMode("manual"))  # manual is always allowed
    finally:
        eng.CONTROLLERS_COMPILING.clear()
    engine._apply(SetControlMode("joint_pd"))
    assert engine.snapshot().control_mode == "joint_pd"


@pytest.mark.parametrize(
    "q, qd, match",
    [
        ((0.3, 0.3, 0.3, 0.0, 0.0), (0.0,) * 6, "q must be 6"),
        ((0.3, 0.3, math.nan, 0.0, 0.0, 0.0), (0.0,) * 6, "finite"),
        ((0.3,) * 6, (0.0, 0.0, 0.0, 0.0, 0.0, 1e9), "magnitude"),
        ((0.3,) * 6, "abcdef", "qd must be 6"),
    ],
)
def test_set_state_checks_itself(q, qd, match):
    from octarm_app.live.engine import SetState

    with pytest.raises(InvalidCommandError, match=match):
        SetState(q, qd)


def test_set_state_below_min_length_is_refused_and_a_good_one_clears_a_stop():
    from octarm_app.live.engine import SetState

    engine = SimEngine(load_preset("octarm_interactive"))
    with pytest.raises(InvalidCommandError, match="min_length"):
        engine._apply(SetState((0.3, 0.005, 0.3, 0.0, 0.0, 0.0), (0.0,) * 6))
    engine._fail("a test stop")
    engine._apply(SetState((0.25, 0.3, 0.35, 0.5, -0.5, 1.0), (0.0, 0.01, 0.0, 0.0, 0.0, 0.0)))
    snap = engine.snapshot()
    assert snap.failure is None
    np.testing.assert_array_equal(snap.q, [0.25, 0.3, 0.35, 0.5, -0.5, 1.0])
    engine._apply(Step(0.1))
    t = engine.trajectory().t
    assert np.all(np.diff(t) > 0), "the recording's times still increase"


@pytest.mark.parametrize(
    "old, new, key, allowed",
    [
        ("omega = 20.0 ", "omega = 200.0 ", "controller.omega", "[1, 100] rad/s"),
        ("zeta = 1.0 ", "zeta = 5.0 ", "controller.zeta", "[0.1, 3]"),
    ],
)
def test_preset_gains_outside_the_sliders_are_refused_by_the_app(tmp_path, old, new, key, allowed):
    """A preset may carry gains the GUI's sliders cannot show (omega <= 1000, zeta <= 10); the app refuses it
    by name, since editing the other slider would post that value again and be refused every time."""
    from octarm_app.io.presets import preset_dir
    from octarm_app.live.inputs import check_preset_fits

    text = (preset_dir() / "control_tip_circle.toml").read_text()
    assert old in text
    path = tmp_path / "fast_gains.toml"
    path.write_text(text.replace(old, new, 1))
    preset = load_preset(path)  # a valid preset: simulate and the CLI run it
    with pytest.raises(InvalidCommandError) as info:
        check_preset_fits(preset)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and f"{key}:" in message and allowed in message, message


def test_a_preset_controller_the_app_accepts_takes_edits_of_either_gain_slider():
    from octarm_app.live.inputs import CONTROL_OMEGA, CONTROL_ZETA, check_preset_fits

    preset = load_preset("control_tip_circle")
    check_preset_fits(preset)
    engine = SimEngine(preset)
    omega, zeta = engine.snapshot().control_gains
    engine._apply(SetControlGains(CONTROL_OMEGA.max, zeta))  # the bandwidth slider moved
    engine._apply(SetControlGains(omega, CONTROL_ZETA.min))  # the damping slider moved
    assert engine.snapshot().control_gains == (omega, CONTROL_ZETA.min)


def test_a_controller_with_its_own_torque_limits_hands_its_torques_to_the_sliders():
    """A preset whose controller sets wider torque limits than its sliders: the sliders are drawn over
    the limits, so switching to manual hands them the controller's torques unclipped, and a law chosen
    in the app saturates at the same limits as the preset's own."""
    import dataclasses

    from octarm_app.sim.simulate import preset_inputs

    circle = load_preset("control_tip_circle")
    own = circle.tau_range
    narrow = dataclasses.replace(
        circle, tau_range=tuple(x / 10 for x in own), controller=circle.controller.replace(tau_limit=own)
    )
    assert narrow.torque_limits == own and circle.torque_limits == circle.tau_range
    assert preset_inputs(narrow).tau_limit == own and preset_inputs(circle).tau_limit == circle.tau_range
    engine = SimEngine(narrow)
    for spec, limit in zip(engine.snapshot().tau_inputs, own):
        assert spec.min <= -limit and spec.max >= limit
    engine._apply(Step(0.3))  # the approach to the circle: beyond a tenth of the limits
    held = engine.snapshot()
    assert np.any(np.abs(held.tau) > np.array(narrow.tau_range))
    engine._apply(SetControlMode("manual"))
    np.testing.assert_array_equal(engine.snapshot().tau_sliders, held.tau)
    engine._apply(SetControlMode("joint_pd"))  # a law made in the app, without limits of its own
    engine._apply(SetTarget(0.6, 0.3))
    engine._apply(Step(0.1))
    assert np.any(np.abs(engine.snapshot().tau) > np.array(narrow.tau_range))
