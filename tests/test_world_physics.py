"""The arm's world through the public API: statics under loads, resting on a floor, the energy balance.

A long damped run must come to rest where the static solve (`equilibrium`, an
independent Newton-type solve of K (q - q0) + G(q) - J^T F = 0) puts it; an arm
let down onto a floor must come to rest on it, sinking no deeper than its
weight over the contact stiffness; the energy balance of `check_trajectory`
must close with contact damping and friction taking energy away.
"""

from __future__ import annotations

import numpy as np
import pytest

from octarm_app import ArmParams, equilibrium, linearize, simulate
from octarm_app.core.checks import check_trajectory
from octarm_app.core.model import forward_dynamics
from octarm_app.core.world import ContactModel, Plane, PointForce
from octarm_app.kernels import world
from octarm_app.kernels.layout import CONTACT_SUMMARY_SIZE

SPRINGS = (200.0, 200.0, 200.0, 2.0, 2.0, 2.0)
DAMPING = (20.0, 20.0, 20.0, 0.2, 0.2, 0.2)


@pytest.mark.parametrize(
    "world_params",
    [
        {"payload": 0.25},
        {"loads": (PointForce(at=(3, 1.0), force=(0.6, 1.2)),)},
        {
            "payload": 0.1,
            "loads": (PointForce(at=(2, 0.5), force=(-1.0, 0.4)), PointForce(force=(0.0, -0.5))),
        },
    ],
    ids=["payload", "tip force", "payload and two forces"],
)
def test_a_damped_run_comes_to_rest_at_the_static_solution(world_params):
    params = ArmParams(gravity=(0.0, -9.81), stiffness=SPRINGS, damping=DAMPING, **world_params)
    eq = equilibrium(params, np.zeros(6))
    assert eq.stable
    bare = equilibrium(ArmParams(gravity=(0.0, -9.81), stiffness=SPRINGS, damping=DAMPING), np.zeros(6))
    assert np.max(np.abs(eq.q - bare.q)) > 1e-3  # the loads really move the pose
    traj = simulate(params, params.rest_pose, t_end=30.0, dt=0.05, method="adaptive", rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(traj.qd[-1])) < 1e-9
    np.testing.assert_allclose(traj.q[-1], eq.q, rtol=0, atol=1e-6)


def test_linearization_includes_the_point_forces_stiffness():
    """A of `linearize` against central differences of the forward dynamics, with point forces."""
    params = ArmParams(
        gravity=(0.0, -9.81),
        stiffness=SPRINGS,
        payload=0.2,
        loads=(PointForce(at=(3, 1.0), force=(3.0, 4.0)), PointForce(at=(1, 0.3), force=(-2.0, 1.0))),
    )
    q = np.array([0.3, 0.28, 0.33, 0.7, -0.9, 1.4])
    qd = np.array([0.05, -0.1, 0.02, 0.3, 0.2, -0.4])
    tau = np.array([1.0, 0.0, -1.0, 0.1, 0.0, 0.05])
    A = linearize(params, q, qd, tau).A
    h = 1e-6
    for col in range(6):
        e = np.eye(6)[col] * h
        fd = (forward_dynamics(q + e, qd, tau, params) - forward_dynamics(q - e, qd, tau, params)) / (2 * h)
        np.testing.assert_allclose(A[6:, col], fd, rtol=1e-6, atol=1e-6 * np.abs(A[6:, :6]).max())


def test_equilibria_and_linearizations_refuse_obstacles_by_name():
    params = ArmParams(
        gravity=(0.0, -9.81), stiffness=SPRINGS, obstacles=(Plane(point=(0.0, -0.3), normal=(0.0, 1.0)),)
    )
    with pytest.raises(ValueError, match=r"params\.obstacles"):
        equilibrium(params, np.zeros(6))
    with pytest.raises(ValueError, match=r"params\.obstacles"):
        linearize(params, params.rest_pose, np.zeros(6), np.zeros(6))


def _lowest_point(q, radius):
    J = np.empty((2, 6))
    zs = [world.point_jacobian(q, i, u, J)[1] for i in range(3) for u in np.linspace(0.0, 1.0, 65)]
    return min(zs) - radius


def test_an_arm_let_down_onto_a_floor_comes_to_rest_on_it():
    """Soft curvature springs, gravity, a floor 12 cm below the base: the arm sags onto the floor and
    stops there, static, sunk no deeper than its weight over the contact stiffness, and the energy
    balance closes with the contact damping and friction (docs/world.md, Contact)."""
    contact = ContactModel(stiffness=2.0e4, damping=0.3, friction=0.4)
    params = ArmParams(
        gravity=(0.0, -9.81),
        stiffness=(300.0, 300.0, 300.0, 0.3, 0.3, 0.3),
        damping=(5.0, 5.0, 5.0, 0.05, 0.05, 0.05),
        payload=0.05,
        obstacles=(Plane(point=(0.0, -0.12), normal=(0.0, 1.0)),),
        contact=contact,
    )
    q0 = np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0])
    traj = simulate(params, q0, t_end=6.0, dt=0.002, method="adaptive", rtol=1e-8, atol=1e-10)
    q_end, qd_end = traj.q[-1], traj.qd[-1]
    touching = world.world_contacts(
        q_end, qd_end, params.to_vector(), np.zeros(6), np.empty((1, CONTACT_SUMMARY_SIZE))
    )
    assert touching > 0, "the arm does not rest on the floor"
    assert np.max(np.abs(qd_end)) < 1e-4
    assert np.max(np.abs(forward_dynamics(q_end, qd_end, np.zeros(6), params))) < 1e-2  # static
    depth = -0.12 - min(_lowest_point(q, params.radius) for q in traj.q[len(traj) // 2 :])
    bound = (params.mass + params.payload) * 9.81 / contact.stiffness
    assert 0.0 < depth <= bound
    # The balance closes: its error is the trapezoidal rule's, ~dt^2 (a missing term would not shrink).
    errors = [
        check_trajectory(
            simulate(params, q0, t_end=2.0, dt=dt, method="adaptive", rtol=1e-10, atol=1e-12)
        ).energy_balance_error
        for dt in (2e-3, 5e-4)
    ]
    assert errors[1] < errors[0] / 8 and errors[1] < 2e-3, errors


def test_the_payload_lift_feedforward_holds_the_straight_pose():
    """world_payload_lift's curvature inputs are the arm's gravity load plus the payload's, by hand:
    m_p g dz_tip/dk_i = m_p g (d_i^2 / 2 + d_i (d_(i+1) + ... + d_3)) at the straight pose; with
    them on, the arm rises to straight and stays there."""
    from octarm_app import load_preset, simulate_preset
    from octarm_app.core.model import generalized_forces

    preset = load_preset("world_payload_lift")
    params = preset.params
    q_rest = np.array(params.rest_pose)
    d = q_rest[:3]
    lever = np.array([d[i] ** 2 / 2 + d[i] * d[i + 1 :].sum() for i in range(3)])
    bare = generalized_forces(q_rest, np.zeros(6), params.replace(payload=0.0))
    by_hand = bare[3:] + params.payload * 9.81 * lever
    np.testing.assert_allclose(generalized_forces(q_rest, np.zeros(6), params)[3:], by_hand, rtol=1e-12)
    np.testing.assert_allclose(preset.schedule(5.0)[3:], by_hand, rtol=1e-6)  # the file's 6 digits
    traj = simulate_preset(preset, t_end=8.5)
    np.testing.assert_allclose(traj.q[-1], q_rest, atol=1e-4)


def test_the_implicit_method_converges_in_contact():
    """Rodas4 on the floor preset (contact, friction, damping) against scipy's DOP853 at rtol 1e-12:
    its error falls with its tolerance."""
    from octarm_app import load_preset, simulate_preset

    preset = load_preset("world_floor_rest")
    ref = simulate_preset(preset, t_end=2.0, method="scipy", rtol=1e-12, atol=1e-14)
    errors = []
    for rtol in (1e-5, 1e-8):
        traj = simulate_preset(preset, t_end=2.0, method="implicit", rtol=rtol, atol=rtol * 1e-2)
        errors.append(float(np.abs(traj.q - ref.q).max()))
    assert errors[1] < errors[0] / 30 and errors[1] < 1e-6, errors


def test_the_csv_records_each_load_and_each_obstacles_contact(tmp_path):
    """A world run's CSV appends load{r}_fx/_fz and contact{o}_fx/_fz/_points, with units in the sidecar."""
    import dataclasses
    import json

    from octarm_app import load_preset, simulate_preset, write_trajectory

    preset = load_preset("world_floor_rest")
    params = preset.params.replace(loads=(PointForce(at=(2, 0.5), force=(0.25, -0.5)),))
    traj = simulate_preset(dataclasses.replace(preset, params=params), t_end=3.0)
    out = tmp_path / "floor.csv"
    write_trajectory(traj, out)
    header = out.read_text().splitlines()[0].split(",")
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    world_names = ["load1_fx", "load1_fz", "contact1_fx", "contact1_fz", "contact1_points"]
    assert header[-5:] == world_names
    units = {c["name"]: c["unit"] for c in json.loads(out.with_suffix(".json").read_text())["columns"]}
    assert [units[n] for n in world_names] == ["N", "N", "N", "N", "1"]
    np.testing.assert_array_equal(table[:, -5:-3], np.tile([0.25, -0.5], (len(table), 1)))
    points, fz = table[:, -1], table[:, -2]
    assert np.all((points == 0) == (fz == 0)) and points.max() > 0
    weight = (params.mass + params.payload) * 9.81
    resting = table[len(table) // 2 :]
    assert np.all(resting[:, -2] > 0) and np.all(resting[:, -2] < weight)  # the floor carries part of it
