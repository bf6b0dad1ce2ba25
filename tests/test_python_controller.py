"""Your own controller: `simulate`'s control period, loading FILE.py:NAME, and the CLI's errors and files."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from octarm_app import cli, simulate
from octarm_app.core.model import tip_pose
from octarm_app.core.schedule import Schedule, constant_table
from octarm_app.core.user_controller import (
    BUDGET_FRACTION,
    BUDGET_WINDOW,
    CallBudget,
    ControllerError,
    UserController,
    checked_torque,
    saturate,
)
from octarm_app.io.controller_file import ControllerFileError, load_controller
from octarm_app.io.presets import load_preset
from octarm_app.io.trajectory_csv import read_trajectory_csv
from octarm_app.kernels.layout import CHANNEL_NAMES, STATE_NAMES

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "pd_controller.py"
DT = 2.0**-10  # [s] a dyadic spacing: every sample time, and every difference of two, is exact
GAINS = np.array([2.0, 2.0, 2.0, 0.02, 0.005, 0.0005])  # damping [N s/m x3, N m^3 s x3], stable when held


def damping_law(t, q, qd):
    """A stateless law of time and state: a pull toward a bent pose, and damping."""
    return np.array([1.0, -0.5, 0.5, 0.3, 0.2, -0.05]) * math.cos(3.0 * t) - GAINS * qd


@pytest.mark.parametrize("method", ["rk4", "adaptive"])
@pytest.mark.parametrize("every", [1, 4, 7])
def test_control_period_equals_a_loop_of_held_torque_runs(method, every):
    """simulate(tau=callable, control_period=k dt) is, bit for bit, k-sample runs of its held torque."""
    p = load_preset("octarm_interactive")
    n_periods = 12
    t_end = n_periods * every * DT
    traj = simulate(
        p.params, p.q0, tau=damping_law, t_end=t_end, dt=DT, method=method, control_period=every * DT
    )
    q, qd, t = p.q0.copy(), np.zeros(6), 0.0
    qs, taus = [q], []
    for _ in range(n_periods):
        tau = damping_law(t, q, qd)
        piece = simulate(p.params, q, qd, tau=tau, t_end=every * DT, dt=DT, method=method)
        qs += list(piece.q[1:])
        taus += [tau] * every
        q, qd, t = piece.q[-1], piece.qd[-1], t + every * DT
    assert traj.info["control_period"] == every * DT
    if method == "rk4":  # the same steps on the same (exact) times: the same bits
        np.testing.assert_array_equal(traj.q, np.array(qs))
        np.testing.assert_array_equal(traj.tau[:-1], np.array(taus))
    else:  # DP5(4) places its steps at t0 + h: from 0 or from the period's start, they round apart
        np.testing.assert_allclose(traj.q, np.array(qs), rtol=1e-12, atol=0)
        np.testing.assert_allclose(traj.tau[:-1], np.array(taus), rtol=1e-12, atol=1e-15)


def test_control_period_calls_the_controller_once_per_period():
    p = load_preset("octarm_interactive")
    calls = []

    def law(t, q, qd):
        calls.append(t)
        return -qd

    simulate(p.params, p.q0, tau=law, t_end=0.1, dt=1e-3, control_period=1e-2)
    # 10 periods, and the last sample's torque (as with control_period = dt)
    np.testing.assert_allclose(calls, np.arange(11) * 1e-2, rtol=0, atol=1e-12)


def test_default_control_period_is_dt():
    p = load_preset("octarm_interactive")
    a = simulate(p.params, p.q0, tau=damping_law, t_end=0.05, dt=1e-3)
    b = simulate(p.params, p.q0, tau=damping_law, t_end=0.05, dt=1e-3, control_period=1e-3)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.info["control_period"] == 1e-3


@pytest.mark.parametrize("period", [1.5e-3, 5e-4, 0.0, -1e-3, math.nan, math.inf, "1e-3", True])
def test_control_period_must_be_a_whole_multiple_of_dt(period):
    p = load_preset("octarm_interactive")
    with pytest.raises(ValueError, match=r"control_period .*whole multiple of dt"):
        simulate(p.params, p.q0, tau=damping_law, t_end=0.1, dt=1e-3, control_period=period)


@pytest.mark.parametrize("tau", [Schedule(), np.zeros(6), None])
def test_control_period_needs_a_callable(tau):
    p = load_preset("octarm_interactive")
    with pytest.raises(ValueError, match="control_period applies to a callable"):
        simulate(p.params, p.q0, tau=tau, t_end=0.1, dt=1e-3, control_period=1e-3)


# --------------------------------------------------------------------------- the controller's output


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ([1.0] * 5, r"shape \(5,\)"),
        (np.zeros((6, 1)), r"shape \(6, 1\)"),
        ([0, 0, math.nan, 0, 0, 0], r"non-finite torque: tau_3 = nan N"),
        ([0, 0, 0, 0, math.inf, 0], r"non-finite torque: tau_5 = inf N m\^2"),
        (None, r"shape \(\)"),
        ("abc", "not 6 numbers"),
        ({"a": 1}, r"shape \(\)|not 6 numbers"),
    ],
)
def test_a_bad_output_is_a_fault_naming_it(raw, message):
    with pytest.raises(ControllerError, match=message):
        checked_torque(raw)


def test_saturation_scales_the_whole_vector_like_the_builtin_laws():
    limits = np.array([8.0, 8.0, 8.0, 3.0, 1.2, 0.3])
    tau = np.array([4.0, -2.0, 1.0, 0.5, 0.1, -0.6])  # tau_6 is twice its limit
    out, saturated = saturate(tau, limits)
    assert saturated and np.all(np.abs(out) <= limits * (1 + 1e-15))
    np.testing.assert_allclose(out, tau / 2.0, rtol=1e-15)  # the direction is kept
    inside, saturated = saturate(tau / 4.0, limits)
    assert not saturated and np.array_equal(inside, tau / 4.0)


def test_budget_uses_the_median_so_one_stall_is_not_an_overrun():
    period = 1e-3
    budget = CallBudget(period)
    budget.calls.extend([0.1 * period] * (BUDGET_WINDOW - 1) + [40 * period])  # one 40 ms stall
    assert budget.overrun(40 * period) is None
    budget.calls.extend([(BUDGET_FRACTION + 0.1) * period] * BUDGET_WINDOW)
    assert "median" in (budget.overrun(0.0) or "")
    assert CallBudget(period).overrun(0.5) is None  # half a second once: a stall, not the controller
    assert "one call took 1500 ms (at most 1000 ms)" in (CallBudget(period).overrun(1.5) or "")


def test_a_controller_gets_copies_of_the_state():
    def meddler(t, q, qd, target):
        q[:] = 0.0
        qd[:] = 1.0
        return np.zeros(6)

    q, qd = np.ones(6), np.zeros(6)
    UserController(meddler, "m.py", "meddler").torque(0.0, q, qd, (0.5, 0.0))
    assert np.all(q == 1.0) and np.all(qd == 0.0)


# --------------------------------------------------------------------------- loading FILE.py:NAME


def write(tmp_path: Path, text: str, name: str = "ctl.py") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


BAD_FILES = {
    "no_name": ("def other(t, q, qd, target):\n    return [0] * 6\n", "has no 'law'.*other"),
    "not_callable": ("law = 3\n", "is a int, not callable"),
    "a_class": ("class law:\n    def __call__(self, t, q, qd, target):\n        return [0] * 6\n",
                "is a class"),
    "raises": ("raise RuntimeError('no hardware')\n", "importing it raised RuntimeError: no hardware"),
    "syntax": ("def law(:\n", "importing it raised SyntaxError"),
    "period_small": ("def law(t, q, qd, target):\n    return [0] * 6\nlaw.control_period = 1e-5\n",
                     r"control_period must be a number of seconds in \[0.0001, 1\]"),
    "period_text": ("def law(t, q, qd, target):\n    return [0] * 6\nlaw.control_period = '1 ms'\n",
                    "control_period must be a number"),
    "reset_not_callable": ("class C:\n    reset = 1\n    def __call__(self, *a):\n        return [0] * 6\n"
                           "law = C()\n",
                           "reset is not callable"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_bad_controller_file_is_a_clear_error(tmp_path, case):
    text, message = BAD_FILES[case]
    path = write(tmp_path, text)
    with pytest.raises(ControllerFileError, match=message):
        load_controller(f"{path}:law")


@pytest.mark.parametrize(
    ("spec", "message"),
    [("missing.py:law", "no such file"), ("ctl.txt:law", "must be a .py file"), ("ctl.py", "FILE.py:NAME"),
     ("ctl.py:", "FILE.py:NAME"), ("ctl.py:not-a-name", "not a Python name")],
)  # fmt: skip
def test_a_bad_controller_spec_is_a_clear_error(tmp_path, spec, message):
    (tmp_path / "ctl.txt").write_text("")
    with pytest.raises(ControllerFileError, match=message):
        load_controller(str(tmp_path / spec))


def test_the_example_loads_with_its_period_and_reset():
    controller = load_controller(f"{EXAMPLE}:tip_pd")
    assert controller.period == 1e-3 and controller.resets
    assert controller.describe() == {
        "kind": "python", "file": "pd_controller.py", "name": "tip_pd", "control_period": 1e-3
    }  # fmt: skip


def test_the_example_kinematics_match_the_model():
    """docs/pd_controller.py draws the tip with NumPy alone: it must agree with the model's tip_pose."""
    module = load_controller(f"{EXAMPLE}:tip_positions").function
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = np.concatenate([rng.uniform(0.05, 0.6, 3), rng.uniform(-8.0, 8.0, 3)])
        np.testing.assert_allclose(module(q), tip_pose(q)[:2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(module(np.array([0.3, 0.3, 0.3, 0, 0, 0])), [0.9, 0.0], atol=1e-15)


# --------------------------------------------------------------------------- the command line


@pytest.mark.parametrize(
    ("spec", "message"),
    [("missing.py:law", "no such file"), ("ctl.py:nope", "has no 'nope'"), ("ctl.py:law", "is a int")],
)
def test_simulate_controller_errors_exit_2_and_write_nothing(tmp_path, capsys, spec, message):
    write(tmp_path, "law = 3\n")
    out = tmp_path / "out.csv"
    code = cli.main(["simulate", "octarm_interactive", "-o", str(out), "--controller", str(tmp_path / spec)])
    assert code == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [tmp_path / "ctl.py"]


def test_simulate_controller_that_fails_mid_run_exits_2_and_writes_nothing(tmp_path, capsys):
    write(tmp_path, "def law(t, q, qd, target):\n    return [0.0] * (6 if t < 0.05 else 5)\n")
    out = tmp_path / "out.csv"
    code = cli.main(
        ["simulate", "octarm_interactive", "-o", str(out), "--controller", f"{tmp_path}/ctl.py:law"]
    )
    assert code == 2
    assert "shape (5,)" in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_simulate_with_a_controller_writes_what_it_applied(tmp_path):
    """The CSV's torques are the controller's, saturated at the sliders' ranges; the sidecar names it."""
    write(
        tmp_path,
        """
        import numpy as np
        def law(t, q, qd, target):
            return np.array([20.0, -1.0, 2.0, 0.5, -0.2, 0.1]) - np.array([5, 5, 5, 0.02, 0.005, 5e-4]) * qd
        law.control_period = 0.002
        """,
    )
    out = tmp_path / "out.csv"
    argv = ["simulate", "octarm_interactive", "-o", str(out), "--t-end", "0.2", "--no-progress"]
    assert cli.main([*argv, "--controller", f"{tmp_path}/ctl.py:law"]) == 0
    columns = read_trajectory_csv(out)
    qd = np.stack([columns[f"{name}_dot"] for name in STATE_NAMES], -1)
    tau = np.stack([columns[name] for name in CHANNEL_NAMES], -1)
    limits = load_preset("octarm_interactive").torque_limits
    for i in range(0, len(tau) - 1, 2):  # the controller's instants: every 2 samples of 1 ms
        raw = np.array([20.0, -1.0, 2.0, 0.5, -0.2, 0.1]) - np.array([5, 5, 5, 0.02, 0.005, 5e-4]) * qd[i]
        expected, saturated = saturate(raw, limits)
        assert saturated  # 20 N is beyond the 8 N slider
        np.testing.assert_allclose(tau[i], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(tau[i + 1], tau[i])  # held for the period
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["controller"] == {
        "kind": "python",
        "file": "ctl.py",
        "name": "law",
        "control_period": 0.002,
    }
    assert "np.array" not in out.with_suffix(".json").read_text()  # its name, not its code


def test_simulate_with_the_example_reaches_the_preset_target(tmp_path):
    out = tmp_path / "out.csv"
    argv = ["simulate", "control_tip_setpoint", "-o", str(out), "--t-end", "6", "--no-progress"]
    assert cli.main([*argv, "--controller", f"{EXAMPLE}:tip_pd"]) == 0
    columns = read_trajectory_csv(out)
    target = load_preset("control_tip_setpoint").controller.target  # pyright: ignore[reportOptionalMemberAccess]
    x, z, _ = tip_pose([columns[name][-1] for name in STATE_NAMES])
    assert math.hypot(x - target[0], z - target[1]) < 1e-3


def test_the_held_torque_table_is_the_constant_schedule_table():
    """The table a control step holds is, entry for entry, `Schedule.constant`'s (zeros left out)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        tau = rng.normal(size=6) * (rng.random(6) < 0.6)
        tau[rng.random(6) < 0.1] = -0.0
        expected = Schedule.constant(tau).table
        got = constant_table(tau)
        assert got.shape == expected.shape and np.array_equal(got, expected) and not got.flags.writeable


@pytest.fixture
def fake_serve(monkeypatch):
    """`octarm_app.app.serve` replaced: what the command line hands it, without a server."""
    import sys
    import types

    given: list = []
    module = types.ModuleType("octarm_app.app")
    module.serve = lambda **kw: given.append(kw)  # pyright: ignore[reportAttributeAccessIssue]
    monkeypatch.setitem(sys.modules, "octarm_app.app", module)
    return given


def test_serve_hands_the_loaded_controller_to_the_app(fake_serve):
    assert cli.main(["serve", "--controller", f"{EXAMPLE}:tip_pd", "--port", "0"]) == 0
    controller = fake_serve[0]["controller"]
    assert isinstance(controller, UserController) and controller.label == "pd_controller.py:tip_pd"
    assert cli.main(["--controller", f"{EXAMPLE}:tip_pd"]) == 0  # before the command word too
    assert fake_serve[1]["controller"].label == "pd_controller.py:tip_pd"
    assert cli.main(["serve"]) == 0 and fake_serve[2]["controller"] is None


@pytest.mark.parametrize(
    ("body", "spec", "message"),
    [
        ("law = 3\n", "missing.py:law", "no such file"),
        ("law = 3\n", "ctl.py:other", "has no 'other'"),
        ("law = 3\n", "ctl.py:law", "is a int, not callable"),
        ("def law(*a):\n    return [0] * 6\nlaw.control_period = 0.0025\n", "ctl.py:law",
         r"control_period = 0.0025 s must be a whole number of the live engine's 1 ms samples"),
    ],
)  # fmt: skip
def test_serve_controller_errors_exit_2_before_serving(tmp_path, capsys, fake_serve, body, spec, message):
    write(tmp_path, body)
    assert cli.main(["serve", "--controller", str(tmp_path / spec)]) == 2
    assert message in capsys.readouterr().err
    assert fake_serve == []
