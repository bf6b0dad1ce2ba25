"""Controllers: the tip Jacobian against numerical derivatives, and the closed loops against their claims.

Kinematics: J(q) and J'(q) q' (`kernels.kinematics`) against 4th-order
central differences of the tip pose and of J q', over random states that
include the straight arm. Closed loops (`octarm_app.core.control`, run through
`simulate`): convergence to random reachable targets, the Lyapunov function
of joint PD, torque limits, targets out of reach, tracking of a circle, and
independence of how the run is chunked or integrated: RK4, DP5(4) and
Rodas4 against each other and against DOP853 integrating the same held-torque
loop (the kernel's law called from Python at each sample).
"""

from __future__ import annotations

import numpy as np
import pytest

from octarm_app import simulate, tip_pose
from octarm_app.core.control import (
    Circle,
    ComputedTorque,
    Controller,
    JointPD,
    TipImpedance,
    control_vector,
    default_length_range,
)
from octarm_app.core.model import mass_matrix
from octarm_app.core.params import FieldError
from octarm_app.io.presets import load_preset, preset_dir, preset_names
from octarm_app.kernels import layout
from octarm_app.kernels.kinematics import tip_bias_acceleration, tip_jacobian
from octarm_app.sim.simulate import preset_inputs, simulate_preset

LAWS = (JointPD, ComputedTorque, TipImpedance)
FD_STEP = 1e-4


def jacobian(q) -> np.ndarray:
    J = np.empty((3, 6))
    tip_jacobian(np.asarray(q, dtype=float), J)
    return J


def tip(q) -> np.ndarray:
    return np.array(tip_pose(np.asarray(q, dtype=float)))


def central_difference(f, x, direction, h=FD_STEP):
    """4th-order central difference of f along ``direction`` at x (error ~h^4 f^(5))."""
    return (-f(x + 2 * h * direction) + 8 * f(x + h * direction) - 8 * f(x - h * direction)
            + f(x - 2 * h * direction)) / (12 * h)  # fmt: skip


def random_states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for i in range(n):
        q = np.r_[rng.uniform(0.05, 0.6, 3), rng.uniform(-6.0, 6.0, 3)]
        if i % 4 == 0:
            q[3:] = 0.0  # exactly straight: the series branch of the arc functions
        elif i % 4 == 1:
            q[3 + i % 3] = 0.0  # one straight section
        yield q, rng.normal(size=6)


@pytest.mark.parametrize("case", range(12))
def test_tip_jacobian_matches_numerical_derivatives(case):
    q, _ = list(random_states(12, seed=7))[case]
    J = jacobian(q)
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        np.testing.assert_allclose(J[:, j], central_difference(tip, q, e), rtol=0, atol=1e-9)
    assert tuple(tip(q)) == pytest.approx(tip_jacobian(q, np.empty((3, 6))), abs=1e-15)


@pytest.mark.parametrize("case", range(12))
def test_tip_bias_acceleration_is_the_derivative_of_j_along_qdot(case):
    q, qd = list(random_states(12, seed=11))[case]
    bias = np.empty(3)
    tip_bias_acceleration(q, qd, bias)
    expected = central_difference(lambda x: jacobian(x) @ qd, q, qd)  # d/dt (J q') at q'' = 0
    np.testing.assert_allclose(bias, expected, rtol=0, atol=1e-8 * max(1.0, np.abs(expected).max()))


def test_straight_arm_jacobian_by_hand():
    """Straight along +x: lengths push the tip along x; bending section i lifts it by its lever."""
    q = np.array([0.3, 0.2, 0.1, 0.0, 0.0, 0.0])
    J = jacobian(q)
    np.testing.assert_allclose(J[0], [1, 1, 1, 0, 0, 0], atol=1e-15)
    # dz/dk_i = d_i^2 / 2 (the section's own arc) + d_i * (length beyond it)
    beyond = np.array([0.3, 0.1, 0.0])
    np.testing.assert_allclose(J[1, 3:], q[:3] ** 2 / 2 + q[:3] * beyond, atol=1e-15)
    np.testing.assert_allclose(J[2], [0, 0, 0, 0.3, 0.2, 0.1], atol=1e-15)


# --------------------------------------------------------------------------- closed loops

ARM = load_preset("octarm_interactive")


def reachable_targets(n: int, seed: int):
    """Tip positions of random poses inside the reference's bounds: reachable by construction."""
    rng = np.random.default_rng(seed)
    lo, hi = default_length_range(ARM.params, ARM.q0)
    for _ in range(n):
        q = np.r_[rng.uniform(lo + 0.03, hi - 0.05, 3), rng.uniform(-1.5, 1.5, 3)]
        yield tuple(tip(q)[:2])


@pytest.mark.parametrize("law", LAWS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("target", list(reachable_targets(4, seed=3)), ids=lambda t: f"{t[0]:.2f},{t[1]:.2f}")
def test_closed_loop_reaches_random_reachable_targets(law, target):
    traj = simulate(ARM.params, ARM.q0, tau=law(target=target, tau_limit=ARM.tau_range), t_end=4.0)
    error = np.linalg.norm(traj.tip[:, :2] - np.asarray(target), axis=1)
    assert error[-1] < 1e-3, f"tip {1e3 * error[-1]:.2f} mm from the target after 4 s"
    assert traj.control is not None
    np.testing.assert_allclose(traj.control[:, layout.K_TIP_ERROR], error, rtol=0, atol=1e-12)
    assert traj.control[-1, layout.K_OUT_OF_REACH] == 0.0


@pytest.mark.parametrize("preset", ["paper_step_extension", "vertical_gravity"])
def test_joint_pd_lyapunov_function_decreases(preset):
    """V = 1/2 q'^T M q' + 1/2 e^T Kp e is non-increasing along joint PD runs (docs/control.md).

    With D q' + K (q - q_rest) + G compensated, V' = -q'^T Kd q' <= 0 by the
    skew-symmetry of M' - 2V; sampled at 1 kHz the decrease holds to O(dt^2).
    """
    p = load_preset(preset)
    q_target = p.q0 + np.array([0.04, -0.03, 0.05, 0.4, -0.6, 0.9])
    law = JointPD(q_target=tuple(q_target))
    traj = simulate(p.params, p.q0, tau=law, t_end=6.0, dt=1e-3)
    Kp = law.omega**2 * mass_matrix(p.q0, p.params)  # constant: M at the posture (the run's q0)
    e = q_target - traj.q
    V = np.array(
        [
            0.5 * qd @ mass_matrix(q, p.params) @ qd + 0.5 * ei @ Kp @ ei
            for q, qd, ei in zip(traj.q, traj.qd, e)
        ]
    )
    increase = np.max(np.diff(V))
    assert increase <= 1e-6 * V[0], f"V grew by {increase:.3g} (V(0) = {V[0]:.3g})"
    assert V[-1] < 1e-3 * V[0]


@pytest.mark.parametrize("law", LAWS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("preset", ["paper_step_extension", "vertical_gravity", "octarm_interactive"])
def test_torques_stay_within_their_limits(law, preset):
    p = load_preset(preset)
    limit = np.asarray(p.tau_range)
    traj = simulate(p.params, p.q0, tau=law(target=(0.5, 0.4), tau_limit=p.tau_range), t_end=3.0, dt=1e-3)
    assert np.all(np.abs(traj.tau) <= limit * (1 + 1e-12))
    saturated = traj.control[:, layout.K_SATURATED] == 1.0
    at_limit = np.any(np.abs(traj.tau) >= limit * (1 - 1e-12), axis=1)
    np.testing.assert_array_equal(saturated, at_limit)  # the flag says exactly when a limit binds
    if preset.startswith("paper"):
        assert saturated.mean() > 0.5, "the paper's tiny slider ranges must bind for this target"


@pytest.mark.parametrize("law", LAWS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("target", [(2.0, 0.5), (0.05, 0.0), (-0.3, 0.2)], ids=["far", "at-base", "behind"])
def test_target_out_of_reach_settles_and_says_so(law, target):
    """Beyond the reference's bounds, or beyond what the torque limits hold: the arm settles, flagged.

    Saturated, the torque vector is scaled down as a whole, so the channel at its
    limit paces the others: joint PD creeps for up to ~16 s to a target behind the base.
    """
    traj = simulate(ARM.params, ARM.q0, tau=law(target=target, tau_limit=ARM.tau_range), t_end=20.0)
    assert traj.info["status"] == "ok"
    assert traj.control[-1, layout.K_OUT_OF_REACH] == 1.0
    assert np.abs(traj.qd[-1]).max() < 0.05, "the arm holds a pose"
    start = np.linalg.norm(traj.tip[0, :2] - target)
    assert np.linalg.norm(traj.tip[-1, :2] - target) < start, "it got nearer the target"
    assert traj.q[:, :3].min() > ARM.params.min_length


@pytest.mark.parametrize("preset", ["paper_step_extension", "paper_bend_extend", "vertical_gravity"])
def test_every_shipped_arm_survives_every_law_on_hard_targets(preset):
    """Tiny torque limits (the paper's), gravity, targets behind the base: no run leaves the domain."""
    p = load_preset(preset)
    for law in LAWS:
        for target in ((2.0, 0.5), (-0.3, 0.2), (0.05, 0.0)):
            traj = simulate(p.params, p.q0, tau=law(target=target, tau_limit=p.tau_range), t_end=6.0)
            assert traj.info["status"] == "ok"


def test_tip_circle_is_tracked_to_a_fraction_of_a_millimetre():
    circle = Circle(center=(0.8, 0.15), radius=0.05, period=5.0)
    for law in (ComputedTorque, TipImpedance):
        traj = simulate(ARM.params, ARM.q0, tau=law(path=circle, tau_limit=ARM.tau_range), t_end=10.0)
        after = traj.t >= circle.period
        error = np.linalg.norm(traj.tip[after, :2] - circle.at(traj.t[after]), axis=1)
        assert np.sqrt(np.mean(error**2)) < 2e-3
        np.testing.assert_allclose(traj.control[:, :2], circle.at(traj.t), rtol=0, atol=1e-12)


def test_chunked_run_equals_one_piece_and_rk4_agrees_with_adaptive():
    law = TipImpedance(path=Circle(center=(0.8, 0.15), radius=0.05, period=5.0), tau_limit=ARM.tau_range)
    whole = simulate(ARM.params, ARM.q0, tau=law, t_end=2.0)
    chunked = simulate(ARM.params, ARM.q0, tau=law, t_end=2.0, progress=lambda done, total: None)
    for a in ("q", "qd", "tau", "control"):
        np.testing.assert_array_equal(getattr(whole, a), getattr(chunked, a))
    # The closed loop is one system whatever integrates it between samples: two adaptive
    # tolerances agree closely, and fixed-step RK4 (1 ms) to its truncation error.
    tight = simulate(ARM.params, ARM.q0, tau=law, t_end=2.0, method="adaptive", rtol=1e-11, atol=1e-13)
    loose = simulate(ARM.params, ARM.q0, tau=law, t_end=2.0, method="adaptive", rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(loose.q, tight.q, rtol=0, atol=1e-7)
    np.testing.assert_allclose(whole.q, tight.q, rtol=0, atol=1e-4)
    assert np.abs(whole.q - tight.q).max() > np.abs(loose.q - tight.q).max()


def test_controller_refuses_scipy_and_bad_specs():
    with pytest.raises(ValueError, match="a controller runs with method 'rk4', 'adaptive' or 'implicit'"):
        simulate(ARM.params, ARM.q0, tau=TipImpedance(target=(0.7, 0.2)), method="scipy")
    with pytest.raises(FieldError, match="exactly one of target or path"):
        TipImpedance()
    with pytest.raises(FieldError, match="not q_target"):
        TipImpedance(q_target=(0.3,) * 3 + (0.0,) * 3)
    with pytest.raises(FieldError, match="omega"):
        JointPD(target=(0.7, 0.2), omega=float("nan"))
    with pytest.raises(FieldError, match="tau_limit"):
        JointPD(target=(0.7, 0.2), tau_limit=(1.0, 1.0, 1.0, 1.0, 1.0, 0.0))
    with pytest.raises(FieldError, match="length_range"):
        JointPD(target=(0.7, 0.2), length_range=(0.3, 0.2))
    with pytest.raises(FieldError, match="posture"):
        control_vector(JointPD(target=(0.7, 0.2), posture=(0.001,) * 3 + (0.0,) * 3), ARM.params, ARM.q0)


def test_preset_controller_drives_the_run_and_the_csv(tmp_path):
    from octarm_app.io.trajectory_csv import CONTROLLED_COLUMNS, read_trajectory_csv, write_trajectory

    preset = load_preset("control_tip_circle")
    controller = preset_inputs(preset)
    assert isinstance(controller, Controller) and controller.tau_limit == preset.tau_range
    traj = simulate_preset(preset, t_end=6.0)
    path = write_trajectory(traj, tmp_path / "run.csv")
    data = read_trajectory_csv(path)
    assert tuple(data) == CONTROLLED_COLUMNS
    assert preset.controller is not None and preset.controller.path is not None
    np.testing.assert_allclose(
        np.c_[data["target_x"], data["target_z"]], preset.controller.path.at(data["t"]), atol=1e-12
    )
    tip_error = np.hypot(data["tip_x"] - data["target_x"], data["tip_z"] - data["target_z"])
    np.testing.assert_allclose(data["tip_error"], tip_error, atol=1e-12)
    import json

    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["controller"]["kind"] == "tip_impedance"
    assert sidecar["controller"]["tau_limit"] == list(preset.tau_range)


@pytest.mark.parametrize("preset", preset_names())
def test_every_gain_the_app_offers_keeps_every_shipped_arm_in_its_domain(preset):
    """The corners of the Control folder's sliders (bandwidth 1-100 rad/s, damping ratio 0.1-3)."""
    from octarm_app.live.inputs import CONTROL_OMEGA, CONTROL_ZETA

    p = load_preset(preset)
    for law in LAWS:
        for omega in (CONTROL_OMEGA.min, CONTROL_OMEGA.max):
            for zeta in (CONTROL_ZETA.min, CONTROL_ZETA.max):
                controller = law(target=(0.7, 0.3), omega=omega, zeta=zeta, tau_limit=p.tau_range)
                traj = simulate(p.params, p.q0, tau=controller, t_end=3.0)
                assert traj.info["status"] == "ok"
                assert np.all(np.isfinite(traj.q))


def test_reference_lengths_keep_one_floor_above_min_length():
    """The reference never gives a section less than `reference_length_floor` (2 x min_length): the
    default range keeps it, and an explicit length_range below it is refused, not silently raised."""
    from octarm_app.core.control import REFERENCE_LENGTH_MARGIN, reference_length_floor

    floor = reference_length_floor(ARM.params.min_length)
    assert floor == REFERENCE_LENGTH_MARGIN * ARM.params.min_length > ARM.params.min_length
    short = (0.02,) * 3 + (0.0,) * 3  # a posture whose half-lengths fall below the floor
    assert default_length_range(ARM.params, short)[0] == floor
    at_floor = control_vector(JointPD(target=(0.7, 0.2), length_range=(floor, 0.5)), ARM.params, ARM.q0)
    assert at_floor[layout.C_LENGTH_MIN] == floor
    below = JointPD(target=(0.7, 0.2), length_range=(0.99 * floor, 0.5))
    with pytest.raises(FieldError, match=r"length_range\[0\].*min_length") as info:
        control_vector(below, ARM.params, ARM.q0)
    assert info.value.field == "length_range"


@pytest.mark.parametrize("omega, zeta", [(10.0, 1.0), (20.0, 1.0), (50.0, 1.0), (20.0, 2.0)])
def test_joint_pd_set_point_has_the_advertised_time_constant_on_every_coordinate(omega, zeta):
    """Near the posture joint PD makes each coordinate e'' + 2 zeta omega e' + omega^2 e = 0
    (docs/control.md), so from rest the error's integral is 2 zeta / omega times the step (integrate
    the equation once).

    The arm's own damping must be cancelled for this: on the default arm D_kk / M_kk (15-40 1/s) exceeds
    2 zeta omega for the light modes, which left alone settle at ~D / (omega^2 M), seconds. What is left is
    the 1 kHz sampling and M(q) != M(posture) along the motion: a few percent, within 15 %.
    """
    step = np.array([0.002, -0.001, 0.003, 0.03, -0.02, 0.04])  # [m x3, 1/m x3]: near the posture
    q_target = ARM.q0 + step
    law = JointPD(q_target=tuple(q_target), omega=omega, zeta=zeta, tau_limit=ARM.tau_range)
    expected = 2.0 * zeta / omega  # [s]
    traj = simulate(ARM.params, ARM.q0, tau=law, t_end=25.0 * expected)
    assert not traj.control[:, layout.K_SATURATED].any()
    relative = (q_target - traj.q) / step
    time_constant = np.trapezoid(relative, traj.t, axis=0)  # [s], per coordinate
    np.testing.assert_allclose(time_constant, expected, rtol=0.15)
    assert np.abs(relative[-1]).max() < 1e-3, "settled on the set point"


def test_preset_with_a_length_range_below_the_floor_is_refused_with_its_key(tmp_path):
    """The preset reader names controller.length_range[0] and the floor, as for every other bad key."""
    from octarm_app.core.control import reference_length_floor
    from octarm_app.io.presets import PresetError, preset_dir

    text = (preset_dir() / "control_tip_setpoint.toml").read_text()
    floor = reference_length_floor(ARM.params.min_length)
    bad = tmp_path / "low.toml"
    bad.write_text(text.replace("[controller]", f"[controller]\nlength_range = [{0.9 * floor}, 0.5]", 1))
    with pytest.raises(PresetError, match=r"low\.toml: controller\.length_range\[0\]: .*min_length"):
        load_preset(str(bad))


# The closed loop with Rodas4 ("implicit", `kernels.control.controlled_advance_implicit`).
TIGHT = dict(rtol=1e-11, atol=1e-13)
CIRCLE_LAW = TipImpedance(path=Circle(center=(0.8, 0.15), radius=0.05, period=5.0), tau_limit=ARM.tau_range)


def held_torque_law(law: Controller, params, q0):
    """``tau(t, q, qd)``: the kernel's law (`kernels.control.control_torque`) with a state of its own, for
    `simulate` to sample and hold through its callable path, which any method integrates."""
    from octarm_app.core.control import new_state
    from octarm_app.kernels import control as kc

    cvec = control_vector(law, params, np.asarray(q0, dtype=float))
    cstate = new_state()
    pvec = params.to_vector()
    tau = np.empty(6)
    row = np.empty(layout.N_CONTROL_COLUMNS)

    def tau_of(t, q, qd):
        kc.control_torque(t, np.r_[q, qd], pvec, cvec, cstate, tau, row)
        return tau.copy()

    return tau_of


def test_implicit_closed_loop_equals_adaptive_and_dop853():
    # Three integrators of one held-torque loop at tight tolerances (rtol 1e-11 of states of order
    # 0.3 m and 1/m, rates of order 1). The loop is stable, so their errors stay of the order of the
    # tolerance instead of growing over the 1000 intervals: 1e-10 on q and 1e-9 on q' and tau allow
    # 10 and 100 tolerances (measured: 1.2e-12, 5.9e-12, 5.4e-12 against both).
    implicit = simulate(ARM.params, ARM.q0, tau=CIRCLE_LAW, t_end=1.0, method="implicit", **TIGHT)
    adaptive = simulate(ARM.params, ARM.q0, tau=CIRCLE_LAW, t_end=1.0, method="adaptive", **TIGHT)
    dop853 = simulate(
        ARM.params, ARM.q0, tau=held_torque_law(CIRCLE_LAW, ARM.params, ARM.q0), t_end=1.0, method="scipy",
        rtol=1e-12, atol=1e-14,
    )  # fmt: skip
    assert np.abs(implicit.q - ARM.q0).max() > 0.01  # the arm moved: the comparison means something
    for other in (adaptive, dop853):
        np.testing.assert_allclose(implicit.q, other.q, rtol=0, atol=1e-10)
        np.testing.assert_allclose(implicit.qd, other.qd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(implicit.tau, other.tau, rtol=0, atol=1e-9)
    loose = simulate(ARM.params, ARM.q0, tau=CIRCLE_LAW, t_end=1.0, method="implicit")
    assert np.abs(loose.q - dop853.q).max() > 10 * np.abs(implicit.q - dop853.q).max()


def _rhs_count(info: dict, intervals: int) -> int:
    """What Rodas4 should have counted: 12 differences per Jacobian, 5 stages per try, the end rate of
    each accepted step, and y' afresh at each sample (its torque changed)."""
    tries = info["steps"] + info["rejected_steps"]
    return 12 * info["jacobians"] + 5 * tries + info["steps"] + intervals


@pytest.mark.parametrize("law", LAWS, ids=lambda c: c.__name__)
def test_every_law_runs_with_implicit_and_agrees_with_adaptive(law):
    target = (0.75, 0.25)
    controller = law(target=target, tau_limit=ARM.tau_range)
    run = {
        m: simulate(ARM.params, ARM.q0, tau=controller, t_end=2.0, method=m) for m in ("adaptive", "implicit")
    }
    implicit = run["implicit"]
    assert implicit.info["status"] == "ok" and implicit.info["method"] == "implicit"
    # Both at the default tolerances (rtol 1e-8, atol 1e-10), each within about 1e-9 of the exact loop
    # (the circle's Rodas4 run at these tolerances: 1.2e-9 from DOP853 at 1e-12; measured here 2.1e-9
    # between the two): 2e-8 allows ten times that.
    np.testing.assert_allclose(implicit.q, run["adaptive"].q, rtol=0, atol=2e-8)
    assert implicit.control is not None
    np.testing.assert_array_equal(implicit.control[:, :2], np.tile(target, (len(implicit.t), 1)))
    # A fresh Jacobian for every accepted step (`kernels.control.CONTROL_JACOBIAN_REUSE` = 0).
    assert implicit.info["jacobians"] == implicit.info["steps"] > 0
    assert implicit.info["rhs_evaluations"] == _rhs_count(implicit.info, len(implicit.t) - 1)
    assert "jacobians" not in run["adaptive"].info


def test_implicit_closed_loop_in_chunks_takes_the_same_steps():
    whole = simulate(ARM.params, ARM.q0, tau=CIRCLE_LAW, t_end=1.2, method="implicit")
    chunked = simulate(
        ARM.params, ARM.q0, tau=CIRCLE_LAW, t_end=1.2, method="implicit", progress=lambda *a: None
    )
    for a in ("q", "qd", "tau", "control"):
        np.testing.assert_array_equal(getattr(whole, a), getattr(chunked, a))
    for key in ("steps", "rejected_steps", "rhs_evaluations", "jacobians"):
        assert whole.info[key] == chunked.info[key]


def test_disc_push_preset_runs_implicit_and_agrees_with_its_adaptive_run(tmp_path):
    from octarm_app.kernels.world import world_contacts

    text = (preset_dir() / "world_disc_push.toml").read_text()
    assert 'method = "adaptive"' in text
    path = tmp_path / "world_disc_push_implicit.toml"
    path.write_text(text.replace('method = "adaptive"', 'method = "implicit"'))
    preset = load_preset(str(path))
    assert preset.method == "implicit"
    implicit = simulate_preset(preset)
    adaptive = simulate_preset(load_preset("world_disc_push"))
    assert implicit.info["method"] == "implicit" and implicit.info["jacobians"] > 0
    # The arm presses on the disc at the end: contact is what this run is about.
    summary = np.zeros((1, layout.CONTACT_SUMMARY_SIZE))
    pvec = preset.params.to_vector()
    assert world_contacts(implicit.q[-1], implicit.qd[-1], pvec, np.zeros(6), summary) > 0
    # Against a tight DP5(4) run, each at the default tolerances (rtol 1e-8): Rodas4 measured 3.9e-9 on
    # q, DP5(4) 3.4e-7 (in contact DP5(4)'s error dominates their difference). Bounds: 10x Rodas4's
    # and 3x DP5(4)'s, which is the looser because it is the less accurate in contact.
    tight = simulate_preset(load_preset("world_disc_push"), rtol=1e-12, atol=1e-14)
    assert np.abs(implicit.q - tight.q).max() < 4e-8
    np.testing.assert_allclose(implicit.q, adaptive.q, rtol=0, atol=1e-6)


@pytest.mark.parametrize("method", ["adaptive", "implicit"])
def test_implicit_closed_loop_reports_its_stops_like_adaptive(method):
    from octarm_app.core.trajectory import SimulationError

    law = CIRCLE_LAW
    with pytest.raises(SimulationError) as budget:
        simulate(ARM.params, ARM.q0, tau=law, t_end=1.0, method=method, max_steps=700)
    traj = budget.value.trajectory
    assert budget.value.status == layout.STATUS_STEP_BUDGET
    assert traj.info["steps"] + traj.info["rejected_steps"] == 700
    assert "step budget (max_steps)" in str(budget.value) and 0.0 < traj.t[-1] < 1.0
    # A section driven into min_length faster than the torque limits can stop it.
    q0 = np.array([0.3, 0.05, 0.3, 0.0, 0.0, 0.0])
    weak = JointPD(q_target=(0.3,) * 3 + (0.0,) * 3, tau_limit=(1e-3,) * 6)
    with pytest.raises(SimulationError) as short:
        simulate(ARM.params, q0, qd0=[0, -20, 0, 0, 0, 0], tau=weak, t_end=0.2, method=method)
    assert short.value.status == layout.STATUS_MIN_LENGTH
    assert "d2 reached the minimum length 0.01 m at t = 0.003 s" in str(short.value)
    assert len(short.value.trajectory.t) == 3
