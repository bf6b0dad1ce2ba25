"""The arm's world in the kernels: tip payload, point forces and penalty contact (docs/world.md).

Checked against independent computations: the tip payload against a point
mass added by hand through the complex-step Jacobian of `reference.positions`
(plain NumPy geometry), the point Jacobian against the same, energy
conservation of frictionless, undamped contact over a bounce (scipy DOP853 on
the package's right-hand side), and the skew symmetry of M' - 2V with a payload.
The world is written into the parameter vector by hand here, at the layout's
offsets, so these tests do not depend on how `ArmParams` packs it.
"""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref
from scipy.integrate import solve_ivp

from octarm_app.core.params import ArmParams
from octarm_app.kernels import arm, world
from octarm_app.kernels import layout as L  # noqa: N812 (the layout's constants read as L.P_*)

Q = np.array([0.31, 0.24, 0.2, 0.9, -1.3, 2.1])
QD = np.array([0.1, -0.2, 0.05, 0.6, 0.4, -0.9])


def world_pvec(
    params: ArmParams | None = None,
    payload: float = 0.0,
    loads=(),
    obstacles=(),
    stiffness: float = 2.0e4,
    damping: float = 0.0,
    friction: float = 0.0,
    slip_velocity: float = 0.01,
    points: int = 16,
) -> np.ndarray:
    """``params``' vector with a world: loads (section 0-based, u, fx, fz); obstacles ("plane", x, z,
    nx, nz) or ("disc", x, z, radius)."""
    p = (params or ArmParams()).to_vector()
    p[L.P_PAYLOAD] = payload
    p[L.P_N_LOADS] = len(loads)
    for r, load in enumerate(loads):
        p[L.P_LOADS + r * L.LOAD_SIZE : L.P_LOADS + (r + 1) * L.LOAD_SIZE] = (*load, *load[2:])  # + constant
    p[L.P_N_OBSTACLES] = len(obstacles)
    for o, (kind, *values) in enumerate(obstacles):
        row = L.P_OBSTACLES + o * L.OBSTACLE_SIZE
        p[row] = L.OBSTACLE_PLANE if kind == "plane" else L.OBSTACLE_DISC
        if kind == "plane":
            n = np.array(values[2:4], dtype=float)
            values = [*values[:2], *(n / np.linalg.norm(n))]
        p[row + 1 : row + 1 + len(values)] = values
    p[L.P_CONTACT_STIFFNESS] = stiffness
    p[L.P_CONTACT_DAMPING] = damping
    p[L.P_FRICTION] = friction
    p[L.P_SLIP_VELOCITY] = slip_velocity
    p[L.P_CONTACT_POINTS] = points
    return p


def _summary():
    return np.empty((1, L.CONTACT_SUMMARY_SIZE))


def terms(q, qd, pvec):
    M, h, G = np.empty((6, 6)), np.empty(6), np.empty(6)
    potential = arm.arm_terms(q, qd, pvec, M, h, G)
    return M, h, G, potential


def ref_point_jacobian(q, section, u):
    return ref.complex_step_jacobian(lambda qc: ref.positions(qc, section, [u])[0], q)


def ref_point_velocity_and_bias(q, qd, section, u):
    """(v, J' q') of a material point, from complex-step derivatives of the NumPy geometry."""
    J = ref_point_jacobian(q, section, u)
    h = 1e-6  # J' q' = d/ds [J(q + s q') q'] at s = 0, central difference (J is smooth in q)
    Jp = ref_point_jacobian(q + h * qd, section, u)
    Jm = ref_point_jacobian(q - h * qd, section, u)
    return J @ qd, ((Jp - Jm) / (2 * h)) @ qd


@pytest.mark.parametrize("uniform", [True, False])
def test_tip_payload_is_a_point_mass_added_through_the_tip_jacobian(uniform):
    params = ArmParams(
        gravity=(1.2, -9.81),
        mass_distribution="uniform" if uniform else "per_section",
        section_masses=None if uniform else (0.5, 0.3, 0.2),
    )
    m_p = 0.37
    M0, h0, G0, U0 = terms(Q, QD, world_pvec(params))
    M1, h1, G1, U1 = terms(Q, QD, world_pvec(params, payload=m_p))
    J = ref_point_jacobian(Q, 2, 1.0)
    _, bias = ref_point_velocity_and_bias(Q, QD, 2, 1.0)
    g = np.array(params.gravity)
    tip = ref.positions(Q, 2, [1.0])[0]
    scale = np.abs(M0).max()
    np.testing.assert_allclose(M1 - M0, m_p * J.T @ J, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(h1 - h0, m_p * J.T @ bias, rtol=0, atol=1e-7)
    np.testing.assert_allclose(G1 - G0, -m_p * J.T @ g, rtol=0, atol=1e-12)
    assert U1 - U0 == pytest.approx(-m_p * g @ tip, rel=1e-12)  # noqa: SIM300
    kinetic0, _ = arm.energy_kernel(Q, QD, world_pvec(params))
    kinetic1, _ = arm.energy_kernel(Q, QD, world_pvec(params, payload=m_p))
    v = J @ QD
    assert kinetic1 - kinetic0 == pytest.approx(0.5 * m_p * v @ v, rel=1e-12)


def test_skew_symmetry_and_bias_with_a_payload():
    """M' - 2V is skew-symmetric and V q' equals the bias h (MODEL.md, Energy), payload included."""
    pvec = world_pvec(ArmParams(radius=0.04), payload=0.6)
    dM = np.empty((6, 6, 6))
    arm.mass_matrix_derivatives(Q, pvec, dM)
    V = np.empty((6, 6))
    arm.coriolis_kernel(Q, QD, pvec, V)
    N = np.tensordot(QD, dM, axes=1) - 2 * V
    scale = np.abs(N).max()
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-12 * scale)
    _, h, _, _ = terms(Q, QD, pvec)
    np.testing.assert_allclose(V @ QD, h, rtol=1e-10, atol=1e-12 * np.abs(h).max())


@pytest.mark.parametrize(
    "q", [Q, np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0]), np.array([0.2, 0.4, 0.1, 1e-9, -3.0, 0.0])]
)
@pytest.mark.parametrize(("section", "u"), [(0, 0.3), (1, 1.0), (2, 0.5), (2, 1.0), (1, 0.0)])
def test_point_jacobian_matches_the_complex_step_of_the_reference_geometry(q, section, u):
    J = np.empty((2, 6))
    x, z = world.point_jacobian(q, section, u, J)
    np.testing.assert_allclose((x, z), ref.positions(q, section, [u])[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(J, ref_point_jacobian(q, section, u), rtol=0, atol=1e-14)
    assert np.all(J[:, [c for c in range(3) if c > section] + [3 + c for c in range(3) if c > section]] == 0)


def test_point_forces_act_as_the_jacobian_transpose_and_have_the_potential_minus_f_dot_p():
    loads = [(2, 1.0, 0.5, -2.0), (1, 0.4, -1.5, 0.7)]
    pvec = world_pvec(loads=loads)
    out = np.zeros(6)
    world.world_force(Q, QD, pvec, out)
    expected = sum(ref_point_jacobian(Q, int(s), u).T @ np.array([fx, fz]) for s, u, fx, fz in loads)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13)
    # The generalized force is minus the gradient of the potential (central differences).
    step = 1e-6
    grad = np.array(
        [
            (world.world_potential(Q + step * e, pvec) - world.world_potential(Q - step * e, pvec))
            / (2 * step)
            for e in np.eye(6)
        ]
    )
    np.testing.assert_allclose(-grad, out, rtol=1e-7, atol=1e-9)


def _straight_down_arm():
    """q with the arm's tip about 3 cm below z = 0 after the base (a floor there is penetrated)."""
    return np.array([0.3, 0.3, 0.3, -0.8, -0.6, -0.2])


def test_contact_force_is_normal_elastic_and_the_gradient_of_its_potential():
    q = _straight_down_arm()
    tip = ref.positions(q, 2, [1.0])[0]
    floor = ("plane", 0.0, tip[1] + 0.01, 0.0, 1.0)  # the tip sinks 1 cm (+ the radius) into it
    pvec = world_pvec(obstacles=[floor])
    out = np.zeros(6)
    summary = _summary()
    touching = world.world_contacts(q, np.zeros(6), pvec, out, summary)
    assert touching >= 1 and summary[0, 2] == touching
    assert summary[0, 0] == pytest.approx(0.0, abs=1e-12) and summary[0, 1] > 0  # straight up, no friction
    step = 1e-7
    grad = np.array(
        [
            (world.world_potential(q + step * e, pvec) - world.world_potential(q - step * e, pvec))
            / (2 * step)
            for e in np.eye(6)
        ]
    )
    np.testing.assert_allclose(-grad, out, rtol=1e-5, atol=1e-6 * np.abs(out).max())


def test_a_disc_pushes_along_its_normal_and_friction_opposes_sliding():
    q = _straight_down_arm()
    tip = ref.positions(q, 2, [1.0])[0]
    r = ArmParams().radius
    disc = ("disc", tip[0] + 0.05, tip[1], 0.05 - r + 0.004)  # 4 mm into the tip's tube
    J = ref_point_jacobian(q, 2, 1.0)
    qd = np.linalg.lstsq(J, np.array([0.0, 0.2]), rcond=None)[0]  # the tip slides up, along the disc
    summary = _summary()
    no_friction = np.zeros(6)
    # points=2: the sections' ends only, so that the tip is the one point in contact
    assert world.world_contacts(q, qd, world_pvec(obstacles=[disc], points=2), no_friction, summary) == 1
    f0 = summary[0, :2].copy()
    np.testing.assert_allclose(f0, [-2.0e4 * 0.004, 0.0], rtol=1e-9, atol=1e-9)  # k_c delta, from the centre
    with_friction = np.zeros(6)
    world.world_contacts(q, qd, world_pvec(obstacles=[disc], friction=0.5, points=2), with_friction, summary)
    friction_force = summary[0, :2] - f0
    assert friction_force[1] < 0  # against the upward slip
    assert abs(friction_force[1]) == pytest.approx(0.5 * abs(f0[0]) * np.tanh(0.2 / 0.01), rel=1e-6)


def _rhs(pvec):
    def f(t, y):
        qdd = np.empty(6)
        assert arm.forward_dynamics_kernel(y[:6], y[6:], np.zeros(6), pvec, qdd)
        return np.concatenate([y[6:], qdd])

    return f


def _energy(pvec, y):
    kinetic, potential = arm.energy_kernel(y[:6], y[6:], pvec)
    return kinetic + potential


def test_frictionless_undamped_contact_conserves_energy_over_a_bounce():
    """The arm falls onto a floor under gravity, bounces off it and rises again."""
    params = ArmParams(gravity=(0.0, -9.81), stiffness=(50.0, 50.0, 50.0, 0.5, 0.5, 0.5))
    q0 = np.array([0.3, 0.3, 0.3, -0.5, -0.5, -0.5])
    low = min(ref.positions(q0, i, np.linspace(0, 1, 50))[:, 1].min() for i in range(3))
    floor = ("plane", 0.0, low - params.radius - 0.01, 0.0, 1.0)  # 1 cm below the lowest point
    pvec = world_pvec(params, payload=0.1, obstacles=[floor], stiffness=5.0e3)
    y0 = np.concatenate([q0, np.zeros(6)])
    sol = solve_ivp(_rhs(pvec), (0.0, 0.6), y0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.status == 0, sol.message
    ts = np.linspace(0.0, 0.6, 600)
    touching = [
        world.world_contacts(sol.sol(t)[:6], sol.sol(t)[6:], pvec, np.zeros(6), _summary()) for t in ts
    ]
    touched = [i for i, n in enumerate(touching) if n > 0]
    assert touched, "the arm never reached the floor"
    assert any(n == 0 for n in touching[touched[0] :]), "no bounce: the arm never left the floor again"
    energies = np.array([_energy(pvec, sol.sol(t)) for t in ts])
    swing = np.ptp([arm.energy_kernel(sol.sol(t)[:6], sol.sol(t)[6:], pvec)[0] for t in ts])
    assert swing > 0.01  # the kinetic energy really changes
    assert np.ptp(energies) < 1e-6 * swing


def test_contact_damping_and_friction_only_take_energy_away():
    """d/dt (K + U) = q'^T Q_dissipative <= 0 for Hunt-Crossley damping and friction."""
    q = _straight_down_arm()
    tip = ref.positions(q, 2, [1.0])[0]
    floor = ("plane", 0.0, tip[1] + 0.01, 0.0, 1.0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        qd = rng.normal(size=6) * np.array([0.1, 0.1, 0.1, 1.0, 1.0, 1.0])
        elastic = np.zeros(6)
        world.world_contacts(q, qd, world_pvec(obstacles=[floor]), elastic, _summary())
        full = np.zeros(6)
        world.world_contacts(
            q, qd, world_pvec(obstacles=[floor], damping=0.5, friction=0.6), full, _summary()
        )
        assert qd @ (full - elastic) <= 1e-12


@pytest.mark.parametrize("cap", [1e6, 0.5])
def test_a_pull_is_a_capped_spring_from_a_material_point_to_its_anchor(cap):
    pvec = world_pvec()
    section, u, anchor, k = 1, 0.6, np.array([0.7, 0.4]), 30.0
    pvec[L.P_PULL : L.P_PULL + 7] = [1.0, section, u, *anchor, k, cap]
    out = np.zeros(6)
    world.world_force(Q, QD, pvec, out)
    force = k * (anchor - ref.positions(Q, section, [u])[0])
    if np.linalg.norm(force) > cap:
        force *= cap / np.linalg.norm(force)
    np.testing.assert_allclose(out, ref_point_jacobian(Q, section, u).T @ force, rtol=1e-12, atol=1e-13)
    pvec[L.P_PULL] = 0.0  # released
    released = np.zeros(6)
    world.world_force(Q, QD, pvec, released)
    assert np.all(released == 0.0)
