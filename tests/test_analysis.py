"""Equilibria, linearization and modes (docs/analysis.md) against independent computations.

Equilibria against the end of a long damped run and against the closed form
q = q0 + K^-1 tau without gravity; (A, B) against central differences of
`forward_dynamics`; modes of a straight arm without gravity against
sqrt(eig(M^-1 K)) from `mass_matrix`, and against Rayleigh damping's closed
form; the LQR example's closed loop; the two commands.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pytest

from octarm_app import (
    ArmParams,
    NoEquilibriumError,
    cli,
    equilibrium,
    forward_dynamics,
    linearize,
    load_preset,
    mass_matrix,
    modes,
    simulate,
    static_stiffness,
)
from octarm_app.app.readouts import format_frequencies
from octarm_app.core.checks import diagnostics_at
from octarm_app.io.presets import preset_dir
from octarm_app.live.excitation import mode_excitation
from octarm_app.live.inputs import InvalidCommandError

SPRUNG = dict(
    mass=1.5, radius=0.03, stiffness=(100.0, 120.0, 90.0, 1.0, 0.4, 0.1),
    damping=(17.3, 13.1, 6.5, 0.233, 0.0687, 0.00726),
)  # fmt: skip
GRAVITY = ArmParams(**SPRUNG, gravity=(0.0, -9.81))
PER_SECTION = ArmParams(
    **{**SPRUNG, "mass": 1.2}, mass_distribution="per_section", section_masses=(0.6, 0.4, 0.2),
    gravity=(3.0, -9.81), rest_pose=(0.25, 0.3, 0.2, 0.5, -0.5, 1.0),
)  # fmt: skip
STATES = [  # (q, q', tau): bent, straight (the series branch at k = 0), strongly curled
    ([0.3, 0.25, 0.32, 0.5, -1.2, 2.0], [0.1, -0.2, 0.05, 0.3, 1.0, -2.0], [1.0, 2.0, 3.0, 0.1, 0.2, 0.05]),
    ([0.3, 0.3, 0.3, 0.0, 0.0, 0.0], [0.0, 0.1, -0.1, 0.5, 0.0, -0.5], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    ([0.2, 0.35, 0.28, 4.0, 6.0, -8.0], [0.3, 0.0, -0.2, -2.0, 3.0, 1.0], [-2.0, 1.0, 0.5, -0.3, 0.1, 0.02]),
]


# --------------------------------------------------------------------------- equilibrium


def test_equilibrium_without_gravity_is_q0_plus_tau_over_k():
    params = ArmParams(**SPRUNG)
    tau = np.array([2.0, -3.0, 1.5, 0.3, 0.2, 0.06])
    eq = equilibrium(params, tau)
    expected = np.asarray(params.rest_pose) + tau / np.asarray(params.stiffness)
    assert np.max(np.abs(eq.q - expected)) <= 1e-14
    assert eq.residual <= 1e-10
    assert eq.stable and np.allclose(np.sort(eq.stiffness_eigenvalues), np.sort(params.stiffness), rtol=1e-14)


@pytest.mark.parametrize("params", [GRAVITY, PER_SECTION], ids=["uniform", "per_section"])
def test_equilibrium_is_where_a_long_damped_run_ends(params):
    tau = np.array([1.0, -0.5, 2.0, 0.2, -0.1, 0.03])
    start = np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0])
    eq = equilibrium(params, tau, q_guess=start)
    forces = params.stiffness * (eq.q - np.asarray(params.rest_pose))
    assert eq.residual <= 1e-10 and eq.residual == pytest.approx(eq.residual)
    assert np.max(np.abs(forces)) > 0.1  # the balance is not trivial: springs and gravity both work
    traj = simulate(params, start, tau=tau, t_end=30.0, dt=0.05, method="adaptive", rtol=1e-11, atol=1e-13)
    assert np.max(np.abs(traj.q[-1] - eq.q)) <= 1e-8
    assert np.max(np.abs(traj.qd[-1])) <= 1e-8
    assert eq.stable


def test_equilibrium_of_the_upright_arm_with_soft_bending_springs_is_unstable():
    soft = ArmParams(
        mass=1.5, stiffness=(300.0, 300.0, 300.0, 0.2, 0.1, 0.05), damping=(1.0,) * 6, gravity=(-9.81, 0.0)
    )
    stiff = soft.replace(stiffness=(300.0, 300.0, 300.0, 5.0, 2.0, 1.0))
    eq = equilibrium(soft, np.zeros(6))
    assert np.all(eq.q[3:] == 0.0) and np.all(eq.q[:3] < 0.3)  # straight up, compressed by its weight
    assert eq.stability == "unstable" and eq.stiffness_eigenvalues[0] < 0
    assert np.isnan(modes(soft, eq.q).frequencies_hz[0])  # the direction it falls in has no frequency
    assert equilibrium(stiff, np.zeros(6)).stability == "stable"


def test_equilibrium_without_springs_or_gravity():
    with pytest.raises(NoEquilibriumError, match="no equilibrium found"):
        equilibrium(ArmParams(), [0.0, 0.0, 1e-4, 0.0, 0.0, 0.0])
    eq = equilibrium(ArmParams(), np.zeros(6))  # every pose is one: the guess, and nothing holds it
    assert eq.residual == 0.0 and eq.stability == "marginal"


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        (lambda: equilibrium("arm", np.zeros(6)), TypeError, "params must be an ArmParams"),
        (lambda: equilibrium(GRAVITY, np.zeros(5)), ValueError, r"tau must have shape \(6,\)"),
        (lambda: equilibrium(GRAVITY, [0, 0, np.nan, 0, 0, 0]), ValueError, "tau must be finite"),
        (lambda: equilibrium(GRAVITY, np.zeros(6), [0.3, 0.001, 0.3, 0, 0, 0]), ValueError, "q_guess"),
        (lambda: linearize(GRAVITY, np.ones(6), [0, np.inf, 0, 0, 0, 0], np.zeros(6)), ValueError, "qd"),
        (lambda: linearize(GRAVITY, np.ones(6), np.zeros(6), "x"), ValueError, "tau must be 6 numbers"),
        (lambda: linearize(GRAVITY, [0.3, 0.3, -1, 0, 0, 0], np.zeros(6), np.zeros(6)), ValueError, "q:"),
        (lambda: modes(GRAVITY, [0.3, 0.3, 0.3]), ValueError, r"q must have shape \(6,\)"),
        (lambda: static_stiffness(None, np.ones(6)), TypeError, "params"),
    ],
)
def test_bad_arguments_are_named(call, error, message):
    with pytest.raises(error, match=message):
        call()


# --------------------------------------------------------------------------- linearize


def _rhs(x, u, params):
    return np.concatenate([x[6:], forward_dynamics(x[:6], x[6:], u, params)])


def _central_differences(params, q, qd, tau):
    """(A, B) by central differences of the nonlinear x' = f(x, u), steps scaled to each entry."""
    x0 = np.concatenate([q, qd])
    A = np.empty((12, 12))
    B = np.empty((12, 6))
    for j in range(12):
        step = np.zeros(12)
        step[j] = 1e-6 * max(1.0, abs(x0[j]))
        A[:, j] = (_rhs(x0 + step, tau, params) - _rhs(x0 - step, tau, params)) / (2 * step[j])
    for j in range(6):
        step = np.zeros(6)
        step[j] = 1e-6 * max(1.0, abs(tau[j]))
        B[:, j] = (_rhs(x0, tau + step, params) - _rhs(x0, tau - step, params)) / (2 * step[j])
    return A, B


@pytest.mark.parametrize("params", [GRAVITY, PER_SECTION], ids=["uniform", "per_section"])
@pytest.mark.parametrize("state", range(len(STATES)))
def test_linearize_matches_central_differences(params, state):
    q, qd, tau = (np.array(v, dtype=float) for v in STATES[state])
    A, B = linearize(params, q, qd, tau)
    A_fd, B_fd = _central_differences(params, q, qd, tau)
    for exact, approx in ((A, A_fd), (B, B_fd)):  # column by column, relative to the column's size
        scale = np.max(np.abs(approx), axis=0)
        assert np.all(np.max(np.abs(exact - approx), axis=0) <= 1e-6 * np.where(scale > 0, scale, 1.0))
    assert np.array_equal(A[:6, 6:], np.eye(6)) and not A[:6, :6].any() and not B[:6].any()


def test_static_stiffness_is_the_jacobian_of_the_static_forces():
    q = np.array(STATES[0][0])
    Ks = static_stiffness(GRAVITY, q)
    A, _ = linearize(GRAVITY, q, np.zeros(6), np.zeros(6))
    assert np.max(np.abs(Ks - Ks.T)) <= 1e-12 * np.max(np.abs(Ks))  # G is a potential's gradient
    # At q' = 0 and q'' = 0 (the holding torque), dq''/dq = -M^-1 K_s.
    hold = modes(GRAVITY, q).tau_hold
    A_hold, _ = linearize(GRAVITY, q, np.zeros(6), hold)
    M = mass_matrix(q, GRAVITY)
    assert np.allclose(-M @ A_hold[6:, :6], Ks, rtol=0, atol=1e-12 * np.max(np.abs(Ks)))
    assert not np.allclose(A[6:, :6], A_hold[6:, :6])  # away from the balance, dM/dq q'' counts


# --------------------------------------------------------------------------- modes


STRAIGHT = np.array([0.3, 0.25, 0.2, 0.0, 0.0, 0.0])


def test_straight_arm_frequencies_are_those_of_m_and_k():
    params = ArmParams(
        mass=1.5, radius=0.03, rest_pose=tuple(STRAIGHT), stiffness=(100.0, 200.0, 50.0, 1.0, 0.4, 0.1),
        damping=(5.0, 3.0, 1.0, 0.1, 0.05, 0.01),
    )  # fmt: skip
    M = mass_matrix(STRAIGHT, params)
    expected = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M, np.diag(params.stiffness))).real))
    result = modes(params, STRAIGHT)
    assert np.allclose(result.frequencies_hz, expected / (2 * np.pi), rtol=1e-12, atol=0)
    shapes = result.shapes
    assert np.allclose(shapes.T @ M @ shapes, np.eye(6), atol=1e-12)  # M-orthonormal
    Ks = np.diag(params.stiffness)
    assert np.allclose(Ks @ shapes, M @ shapes * result.omega_squared, atol=1e-10)
    for i in range(6):
        assert result.energy_shares(i).sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("alpha", [0.02, 0.1])  # [s]: zeta 0.08-1.3 (one mode overdamped), 0.4-6.6 (four)
def test_rayleigh_damping_gives_the_closed_form_damping_ratios(alpha):
    """D = alpha K decouples the modes: poles at the undamped frequencies, zeta_i = alpha omega_i / 2."""
    stiffness = np.array([100.0, 200.0, 50.0, 1.0, 0.4, 0.1])
    params = ArmParams(
        mass=1.5, rest_pose=tuple(STRAIGHT), stiffness=tuple(stiffness), damping=tuple(alpha * stiffness)
    )
    result = modes(params, STRAIGHT)
    omega = 2 * np.pi * result.frequencies_hz
    assert np.allclose(result.pole_frequencies_hz, result.frequencies_hz, rtol=1e-9)
    assert np.allclose(result.damping_ratios, alpha * omega / 2, rtol=1e-9)
    assert result.damping_ratios.max() > 1  # an overdamped mode is paired too (two real poles)
    undamped = modes(params.replace(damping=(0.0,) * 6), STRAIGHT)
    assert np.allclose(undamped.damping_ratios, 0.0, atol=1e-12)


def test_modes_about_a_bent_pose_under_gravity_match_the_linearization():
    q = np.array(STATES[0][0])
    result = modes(GRAVITY, q)
    A, _ = linearize(GRAVITY, q, np.zeros(6), result.tau_hold)
    poles = np.sort_complex(result.poles.ravel())
    assert np.allclose(poles, np.sort_complex(np.linalg.eigvals(A)), rtol=1e-9)
    assert np.all(np.diff(result.frequencies_hz) >= 0)


# --------------------------------------------------------------------------- the LQR example


def _lqr_example():
    path = Path(__file__).resolve().parents[1] / "docs" / "lqr_example.py"
    spec = importlib.util.spec_from_file_location("lqr_example", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_lqr_example_holds_the_arm_where_the_open_loop_falls():
    example = _lqr_example()
    params = example.upright_arm()
    eq = equilibrium(params, np.zeros(6))
    assert eq.stability == "unstable"
    gain = example.design_lqr(params, eq)
    assert np.all(example.closed_loop_poles(params, eq, gain).real < 0)
    closed = example.run(params, eq, gain, t_end=3.0)
    open_ = example.run(params, eq, None, t_end=3.0)
    start = np.max(np.abs(example.PUSH))
    assert np.max(np.abs(closed.q[-1] - eq.q)) < 0.01 * start
    assert np.max(np.abs(open_.q[-1] - eq.q)) > start  # without the gain it falls over


# --------------------------------------------------------------------------- commands


def test_equilibrium_command_prints_the_pose(capsys):
    preset = load_preset("octarm_interactive")
    assert cli.main(["equilibrium", "octarm_interactive"]) == 0
    out = capsys.readouterr().out
    expected = np.asarray(preset.params.rest_pose) + preset.schedule(0.0) / np.asarray(
        preset.params.stiffness
    )
    lengths = [float(x) for x in out.split("d1 d2 d3 [m]:")[1].split("\n")[0].split()]
    curvatures = [float(x) for x in out.split("k1 k2 k3 [1/m]:")[1].split("\n")[0].split()]
    assert np.allclose(lengths + curvatures, expected, atol=1e-9)
    assert "stability: stable" in out and "residual" in out and "eigenvalues of K_s" in out


def test_modes_command_prints_a_table(capsys):
    preset = load_preset("vertical_gravity")
    assert cli.main(["modes", "vertical_gravity"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert [int(r[0]) for r in rows] == [1, 2, 3, 4, 5, 6]
    eq = equilibrium(preset.params, preset.schedule(0.0), preset.q0)
    expected = modes(preset.params, eq.q)
    assert np.allclose([float(r[1]) for r in rows], expected.frequencies_hz, atol=1e-4)
    assert all(r[4] in {"d1", "d2", "d3", "k1", "k2", "k3"} for r in rows)


def test_commands_without_an_equilibrium_exit_1(capsys):
    for command in ("equilibrium", "modes"):
        assert cli.main([command, "paper_step_extension"]) == 1
        assert "no equilibrium found" in capsys.readouterr().err


def test_commands_refuse_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    shipped = (preset_dir() / "octarm_interactive.toml").read_text()
    assert "\nmass = 1.5 " in shipped
    bad.write_text(shipped.replace("\nmass = 1.5 ", "\nmass = -1.5 "))
    for command in ("equilibrium", "modes"):
        assert cli.main([command, "no_such_preset"]) == 2
        assert "unknown preset" in capsys.readouterr().err
        assert cli.main([command, str(bad)]) == 2
        assert "params.mass" in capsys.readouterr().err
        assert cli.main([command, "--help"]) == 0
        assert capsys.readouterr().out.startswith("usage: octarm-app")


# --------------------------------------------------------------------------- the live app


def test_excited_mode_swings_in_its_shape_at_its_frequency():
    """From q_eq + a phi_i at rest, an undamped arm's modal coordinate i is a cos(omega_i t), the rest ~0.

    The shape is checked at the app's amplitude; the motion at 1 % of it, where the linear model holds
    to ~1e-3 (the app's amplitude, 0.2 rad of bending, shifts the frequency by a few per cent).
    """
    preset = load_preset("octarm_interactive")
    params = preset.params.replace(damping=(0.0,) * 6)
    tau = preset.schedule(0.0)
    eq = equilibrium(params, tau)
    result = modes(params, eq.q)
    for i in range(3):
        command = mode_excitation(params, preset.q0, tau, str(i + 1))
        offset = np.array(command.q) - eq.q
        assert command.qd == (0.0,) * 6
        modal = offset @ result.mass_matrix @ result.shapes  # eta_j = phi_j^T M (q - q_eq)
        assert np.allclose(np.delete(modal, i), 0.0, atol=1e-12 * abs(modal[i]))
        changes = (np.max(np.abs(offset[:3])) / 0.02, np.max(np.abs(offset[3:] * eq.q[:3])) / 0.2)
        assert max(changes) == pytest.approx(1.0, rel=1e-12)  # 2 cm of length or 0.2 rad of bending
        start = eq.q + 0.01 * offset
        traj = simulate(params, start, tau=tau, t_end=2.0, dt=1e-3, method="adaptive", rtol=1e-10, atol=1e-13)
        eta = (traj.q - eq.q) @ result.mass_matrix @ result.shapes
        amplitude = 0.01 * modal[i]
        omega = 2 * np.pi * result.frequencies_hz[i]
        assert np.max(np.abs(eta[:, i] - amplitude * np.cos(omega * traj.t))) < 0.01 * abs(amplitude)
        assert np.max(np.abs(np.delete(eta, i, axis=1))) < 0.01 * abs(amplitude)


def test_mode_excitation_refuses_what_it_cannot_do():
    preset = load_preset("octarm_interactive")
    for bad in ("4", "0", 1, None, "../1"):
        with pytest.raises(InvalidCommandError, match="excite_mode must be one of"):
            mode_excitation(preset.params, preset.q0, np.zeros(6), bad)
    paper = load_preset("paper_step_extension")
    with pytest.raises(InvalidCommandError, match="no mode to excite"):
        mode_excitation(paper.params, paper.q0, paper.schedule(0.0), "1")


def test_readouts_show_the_first_three_natural_frequencies():
    preset = load_preset("vertical_gravity")
    q = np.array([0.3, 0.28, 0.31, -0.5, -0.4, 0.2])
    diag = diagnostics_at(q, np.full(6, 0.1), preset.params)
    assert diag is not None
    assert diag.natural_frequencies == tuple(modes(preset.params, q).frequencies_hz[:3])
    assert format_frequencies((0.8, 1.25, float("nan"))) == "0.8 1.25 unstable"


def _readout_q(text: str) -> np.ndarray | None:
    """q [m, 1/m] from the readouts table ("| d1 d2 d3 [m] | ... |" and "| k1 k2 k3 [1/m] | ... |")."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0] in ("d1 d2 d3 [m]", "k1 k2 k3 [1/m]"):
            rows[cells[0]] = [float(x) for x in cells[1].split()]
    if len(rows) != 2:
        return None
    return np.array(rows["d1 d2 d3 [m]"] + rows["k1 k2 k3 [1/m]"])


def test_excite_button_puts_the_live_arm_in_the_chosen_shape(running_app):
    """Over the websocket, as a browser: Pause, choose mode 2, Excite: the readouts show q_eq + a phi_2."""
    from viser_ws import ViserClient

    preset = load_preset("octarm_interactive")  # the app's default preset, driven by its sliders
    tau = preset.schedule(0.0)
    expected = np.array(mode_excitation(preset.params, preset.q0, tau, "2").q)

    def shown(client):
        with client.lock:
            texts = [
                el.props.get("_markdown", "") for el in client.gui.values() if el.kind == "GuiMarkdownMessage"
            ]
        return next((q for q in map(_readout_q, texts) if q is not None), None)

    with ViserClient(running_app) as client:
        assert client.wait_for(lambda: shown(client) is not None, timeout=30)
        client.click("Pause")
        client.set_value("mode to excite", "2")
        time.sleep(0.3)
        client.click("Excite")
        reached = client.wait_for(
            lambda: (q := shown(client)) is not None and np.max(np.abs(q - expected)) <= 5e-5, timeout=10
        )
        assert reached, f"the readouts show q = {shown(client)}, expected {expected}"


def test_a_nearly_inextensible_arm_has_an_equilibrium():
    """Stiff length springs (2.4e6 N/m): the residual's floor is the rounding of K q, not of 1 N."""
    from octarm_app.core.model import generalized_forces

    params = ArmParams(
        gravity=(0.0, -9.81),
        stiffness=(2.36e6, 2.36e6, 2.36e6, 0.0119, 0.0119, 0.0119),
        mass=0.636,
        mass_distribution="per_section",
        section_masses=(0.212, 0.212, 0.212),
        radius=0.015,
    )
    eq = equilibrium(params, np.zeros(6))
    forces = generalized_forces(eq.q, np.zeros(6), params)
    assert np.max(np.abs(forces)) < 1e-9 * 2.36e6 * 0.3
    assert eq.q[3] < -1.0  # it really sags (the curvature springs are soft)
