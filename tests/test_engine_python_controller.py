"""The live engine with a Python controller from a file: it reaches the dragged target; a controller that
raises, is slow, returns NaN or the wrong shape is switched off with a notice, and the app stays driveable."""

from __future__ import annotations

import collections.abc
import dataclasses
import math
import textwrap
import time
import typing
from pathlib import Path

import numpy as np
import pytest

from octarm_app.core.model import tip_pose
from octarm_app.io.controller_file import load_controller
from octarm_app.io.presets import load_preset
from octarm_app.kernels.layout import K_TIP_ERROR
from octarm_app.live import commands
from octarm_app.live import engine as eng
from octarm_app.live.inputs import CONTROL_MODE, PYTHON_MODE, InvalidCommandError

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "pd_controller.py"
TARGET = (0.75, 0.25)  # [m] reachable within the default preset's torque limits


def apply(engine: eng.SimEngine, *commands_) -> None:
    for command in commands_:
        assert engine.wait_applied(engine.post(command), timeout=60)


@pytest.fixture
def running():
    """An engine factory; every engine made is stopped at the end."""
    made = []

    def make(controller=None, preset="octarm_interactive") -> eng.SimEngine:
        engine = eng.SimEngine(load_preset(preset), controller=controller)
        engine.start()
        made.append(engine)
        return engine

    yield make
    for engine in made:
        engine.stop()


def test_the_example_controller_reaches_the_dragged_target(running):
    engine = running(load_controller(f"{EXAMPLE}:tip_pd"))
    apply(engine, eng.SetControlMode(PYTHON_MODE), eng.SetTarget(*TARGET), eng.Step(1.0), eng.Step(1.0))
    apply(engine, eng.Step(1.0), eng.Step(1.0))
    snap = engine.snapshot()
    assert snap.control_mode == PYTHON_MODE and snap.notice is None
    assert snap.target == TARGET and snap.python_controller == "pd_controller.py:tip_pd"
    x, z, _ = tip_pose(snap.q)
    error = math.hypot(x - TARGET[0], z - TARGET[1])
    assert error < 1e-3, f"tip {1e3 * error:.2f} mm from the target after 4 s"
    assert snap.control is not None
    # the Control folder's tip error: from the sample where the controller was last called
    assert abs(snap.control[K_TIP_ERROR] - error) < 1e-4
    # the tip follows a second drag too, and the torque stays within the sliders' ranges
    apply(engine, eng.SetTarget(0.8, -0.2), eng.Step(1.0), eng.Step(1.0), eng.Step(1.0))
    snap = engine.snapshot()
    x, z, _ = tip_pose(snap.q)
    assert math.hypot(x - 0.8, z + 0.2) < 2e-3
    limits = engine.preset.torque_limits
    assert np.all(np.abs(engine.trajectory().tau) <= np.asarray(limits) * (1 + 1e-12))


def test_a_session_records_what_the_controller_applied_and_names_it(running):
    engine = running(load_controller(f"{EXAMPLE}:tip_pd"))
    apply(engine, eng.SetControlMode(PYTHON_MODE), eng.SetTarget(*TARGET), eng.Step(0.5))
    export, chunks = engine.export()
    described = {"kind": "python", "file": "pd_controller.py", "name": "tip_pd", "control_period": 1e-3}
    assert export.info["controller"] == described and export.info["python_controller"] == described
    assert export.info["controlled"] and "target_x" in export.columns
    rows = np.concatenate(list(chunks))
    traj = engine.trajectory()
    assert rows.shape[0] == len(traj) > 50
    assert traj.control is not None
    after = traj.t > 0.0  # the rows since the first call: its target, its saturated torque
    np.testing.assert_array_equal(traj.control[after, :2], np.broadcast_to(TARGET, (int(after.sum()), 2)))
    assert np.all(np.abs(traj.tau) <= np.asarray(engine.preset.torque_limits) * (1 + 1e-12))
    assert np.all(np.isnan(traj.control[after, 2:8]))  # no reference: a Python controller has none


def write(tmp_path: Path, body: str) -> str:
    path = tmp_path / "bad.py"
    path.write_text(textwrap.dedent(body))
    return f"{path}:law"


BAD = {
    "raises": (
        """
        def law(t, q, qd, target):
            if t > 0.05:
                raise RuntimeError("sensor unplugged")
            return [0.0, 0.0, 3.0, 0.2, 0.1, 0.05]
        """,
        "it raised RuntimeError: sensor unplugged",
    ),
    "nan": (
        """
        def law(t, q, qd, target):
            return [0.0, 0.0, 3.0, 0.2, 0.1, float("nan") if t > 0.05 else 0.05]
        """,
        "non-finite torque: tau_6 = nan",
    ),
    "shape": (
        """
        def law(t, q, qd, target):
            return [0.0, 0.0, 3.0, 0.2, 0.1, 0.05][: 6 if t < 0.05 else 4]
        """,
        r"shape (4,)",
    ),
    "slow": (
        """
        import time
        def law(t, q, qd, target):
            time.sleep(0.002)  # twice its 1 ms period
            return [0.0, 0.0, 3.0, 0.2, 0.1, 0.05]
        """,
        "more than 50 % of its 1 ms control period",
    ),
    "reset_raises": (
        """
        class Law:
            def reset(self):
                raise OSError("no device")
            def __call__(self, t, q, qd, target):
                return [0.0] * 6
        law = Law()
        """,
        "reset() raised OSError: no device",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_failing_controller_is_switched_off_and_the_app_stays_driveable(running, tmp_path, case):
    body, message = BAD[case]
    engine = running(load_controller(write(tmp_path, body)))
    apply(engine, eng.SetControlMode(PYTHON_MODE), eng.Step(0.3))
    snap = engine.snapshot()
    assert snap.control_mode == "manual", f"{case}: still {snap.control_mode}"
    assert snap.notice is not None and message in snap.notice and "bad.py:law switched off" in snap.notice
    assert snap.notice_command == 0  # no browser's command: every browser is told
    assert snap.failure is None  # the simulation goes on
    held = snap.tau_sliders.copy()
    if case not in ("reset_raises",):  # its last valid torque is held by the sliders
        np.testing.assert_allclose(held, [0.0, 0.0, 3.0, 0.2, 0.1, 0.05], rtol=0, atol=1e-12)
    t_off = snap.t
    apply(engine, eng.SetTau(3, 0.5), eng.Step(0.1))  # the sliders drive
    snap = engine.snapshot()
    assert snap.tau_sliders[3] == 0.5 and snap.tau[3] == 0.5 and snap.t > t_off
    assert any(e["event"] == "control mode" and "reason" in e for e in engine.export()[0].info["events"])
    # it can be switched on again (and fails again the same way), the server keeps going
    apply(engine, eng.SetControlMode(PYTHON_MODE), eng.Step(0.3))
    assert engine.snapshot().control_mode == "manual" and engine.alive


def test_python_mode_without_a_controller_is_a_notice(running):
    engine = running()
    seq = engine.post(eng.SetControlMode(PYTHON_MODE))
    assert engine.wait_applied(seq)
    snap = engine.snapshot()
    assert snap.notice_command == seq and "--controller FILE.py:NAME" in (snap.notice or "")
    assert snap.control_mode == "manual" and snap.python_controller is None


def test_a_period_off_the_engine_grid_is_refused(tmp_path):
    path = tmp_path / "c.py"
    path.write_text("def law(t, q, qd, target):\n    return [0.0] * 6\nlaw.control_period = 0.0015\n")
    with pytest.raises(InvalidCommandError, match=r"control_period = 0.0015 s .*whole number of .*1 ms"):
        eng.SimEngine(load_preset("octarm_interactive"), controller=load_controller(f"{path}:law"))


def test_a_slower_period_holds_the_torque_between_calls(running, tmp_path):
    path = tmp_path / "c.py"
    path.write_text(
        "calls = []\n"
        "def law(t, q, qd, target):\n    calls.append(t)\n    return [0.0, 0.0, 0.1 * len(calls), 0, 0, 0]\n"
        "law.control_period = 0.005\n"
    )
    controller = load_controller(f"{path}:law")
    engine = running(controller)
    apply(engine, eng.SetControlMode(PYTHON_MODE), *[eng.Step(0.013)] * 8)  # ticks that end mid-period
    calls = controller.function.__globals__["calls"]
    np.testing.assert_allclose(np.diff(calls), 0.005, rtol=0, atol=1e-12)
    tau3 = engine.trajectory().tau[:, 2]  # recorded at 200 Hz: one row per 5 ms period
    assert len(calls) >= 20  # the torque of the k-th call, 0.1 k N, held over its whole period
    np.testing.assert_allclose(np.diff(tau3[1:]), 0.1, rtol=1e-12)


def test_no_command_or_choice_carries_a_path_or_code():
    """A browser chooses among declared modes; a command carries numbers, declared strings or a Preset."""
    assert PYTHON_MODE in CONTROL_MODE.options
    for command in commands.COMMAND_TYPES:
        hints = typing.get_type_hints(command)
        for f in dataclasses.fields(command):
            assert not any(word in f.name for word in ("path", "file", "module", "code", "source_text"))
            assert hints[f.name] in (
                int,
                float,
                str,
                bool,
                tuple[float, ...],
                collections.abc.Mapping,
                commands.Preset,
            )
    for forged in ("docs/pd_controller.py:tip_pd", "python:evil.py", "__import__('os')", "Python"):
        with pytest.raises(InvalidCommandError, match="control_mode must be one of"):
            eng.SetControlMode(forged)


@pytest.mark.slow
def test_box_corners_under_the_python_controller_have_no_numerical_failure():
    """The box test's corners (tests/test_engine_box.py) with the example driving: its torque saturated
    at the sliders' ranges, the closed loop may be slow or stop physically, never fail numerically."""
    from test_engine_box import CORNERS, SIM_SECONDS, WALL_SECONDS, _corner_params

    preset = load_preset("octarm_interactive")
    controller = load_controller(f"{EXAMPLE}:tip_pd")
    stops = []
    for corner in CORNERS:
        params = _corner_params(preset, *corner)
        engine = eng.SimEngine(dataclasses.replace(preset, params=params), 1000, controller)
        engine._apply(eng.SetControlMode(PYTHON_MODE))
        engine._apply(eng.SetTarget(0.7, 0.3))
        started = time.monotonic()
        while time.monotonic() - started < WALL_SECONDS / 2:
            snap = engine.snapshot()
            if snap.failure is not None or snap.t >= SIM_SECONDS / 2 - 1e-9:
                break
            engine._apply(eng.Step(0.05))
        snap = engine.snapshot()
        if snap.failure is not None:
            assert "minimum length" in snap.failure, f"{corner}: {snap.failure}"
            stops.append(corner)
        assert snap.control_mode == PYTHON_MODE, f"{corner}: switched off: {snap.notice}"
        assert np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.qd))
        assert np.all(np.abs(engine.trajectory().tau) <= np.asarray(preset.torque_limits) * (1 + 1e-12))
    print(f"\npython: {len(CORNERS)} corners, {len(stops)} physical stops: {stops}")
