"""Point forces that follow a schedule (docs/world.md, "Point forces"): every integrator applies them,
the closed loop and the live engine too, the energy balance counts their work, the CSV records the
force in effect, and a preset's schedule is checked like the torques'."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from octarm_app import ArmParams, simulate
from octarm_app.core.checks import check_trajectory, energy_balance_error
from octarm_app.core.control import Controller
from octarm_app.core.limits import FieldError
from octarm_app.core.schedule import Schedule, Segment
from octarm_app.core.world import PointForce
from octarm_app.io.presets import PresetError, load_preset, parse_preset
from octarm_app.io.trajectory_csv import trajectory_columns, trajectory_table
from octarm_app.io.world_tables import world_document
from octarm_app.kernels import layout
from octarm_app.kernels.arm import forward_dynamics_kernel

ARM = ArmParams(
    mass=1.5,
    radius=0.03,
    stiffness=(150.0, 150.0, 150.0, 2.5, 1.0, 0.25),
    rest_pose=(0.3, 0.3, 0.3, 0.0, 0.0, 0.0),
    damping=(21.2, 16.0, 8.0, 0.368, 0.109, 0.0115),
)
Q0 = np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0])
RAMP = (
    Segment("ramp", value=0.0, end_value=-2.0, start=0.0, end=1.0),
    Segment("constant", value=-2.0, start=1.0),
)
SINE = (Segment("sine", value=0.5, amplitude=1.0, frequency=1.5, start=0.2, end=1.7),)


def ramp(t: float) -> float:
    """RAMP by hand [N]."""
    return -2.0 * min(t, 1.0)


def sine(t: float) -> float:
    """SINE by hand [N]."""
    return 0.5 + np.sin(2 * np.pi * 1.5 * (t - 0.2)) if 0.2 <= t < 1.7 else 0.0


SCHEDULED = ARM.replace(
    loads=(PointForce(at=(2, 0.5), schedule=(SINE, ())), PointForce(at="tip", schedule=((), RAMP)))
)


def reference(t_eval: np.ndarray) -> np.ndarray:
    """DOP853 on a right-hand side that rebuilds the arm with constant forces F(t) at every call."""

    def rhs(t, y):
        loads = (PointForce(at=(2, 0.5), force=(sine(t), 0.0)), PointForce(at="tip", force=(0.0, ramp(t))))
        qdd = np.empty(6)
        forward_dynamics_kernel(
            y[:6].copy(), y[6:].copy(), np.zeros(6), ARM.replace(loads=loads).to_vector(), qdd
        )
        return np.concatenate([y[6:], qdd])

    y0 = np.concatenate([Q0, np.zeros(6)])
    ref = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t_eval,
                    first_step=1e-4)  # fmt: skip
    assert ref.success
    return ref.y[:6].T


@pytest.fixture(scope="module")
def expected():
    return reference(np.linspace(0.0, 2.0, 41))


@pytest.mark.parametrize(
    "method, bound", [("adaptive", 1e-9), ("implicit", 1e-9), ("scipy", 1e-9), ("rk4", 1e-8)]
)
def test_every_integrator_follows_the_scheduled_forces(expected, method, bound):
    """A sine at mid-section 2 and a ramp at the tip, against an independent right-hand side (the
    forces evaluated by hand and packed as constants at each call)."""
    traj = simulate(SCHEDULED, q0=Q0, t_end=2.0, dt=0.001, method=method, rtol=1e-11, atol=1e-13)
    error = np.max(np.abs(traj.q[::50] - expected))
    assert error < bound, error
    assert np.max(np.abs(traj.q[::50] - Q0)) > 0.05  # the forces moved the arm


def test_a_schedule_of_one_constant_segment_is_the_constant_force_to_the_bit():
    constant = ARM.replace(loads=(PointForce(force=(0.3, -1.2)),))
    scheduled = ARM.replace(
        loads=(PointForce(schedule=((Segment("constant", 0.3),), (Segment("constant", -1.2),))),)
    )
    a = simulate(constant, q0=Q0, t_end=1.0, dt=0.001, method="adaptive")
    b = simulate(scheduled, q0=Q0, t_end=1.0, dt=0.001, method="adaptive")
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
    # The constant force is a potential, the scheduled one an input: both balances close (to the
    # trapezoid rule's error on the power at dt = 1 ms).
    assert energy_balance_error(a) < 1e-4
    assert energy_balance_error(b) < 1e-4
    assert not np.allclose(a.potential_energy, b.potential_energy)


def test_the_energy_balance_counts_the_scheduled_forces_work():
    """Continuous schedules (a ramp, three whole periods of a sine): the balance's only error is the
    trapezoid rule's on the power, second order in dt. Without the forces' work it would not shrink."""
    smooth = ARM.replace(
        loads=(
            PointForce(
                at=(2, 0.5),
                schedule=((Segment("sine", amplitude=1.0, frequency=2.0, start=0.2, end=1.7),), ()),
            ),
            PointForce(at="tip", schedule=((), RAMP)),
        )
    )
    errors = [
        check_trajectory(simulate(smooth, q0=Q0, t_end=2.0, dt=dt, method="adaptive", rtol=1e-10, atol=1e-12))
        .energy_balance_error
        for dt in (1e-3, 5e-4)
    ]  # fmt: skip
    assert errors[0] < 1e-4, errors
    assert errors[1] < errors[0] / 3, errors


def test_the_csv_records_the_force_in_effect_at_each_sample():
    traj = simulate(SCHEDULED, q0=Q0, t_end=2.0, dt=0.001, method="adaptive")
    columns = trajectory_columns(traj)
    table = trajectory_table(traj)
    assert np.array_equal(table[:, columns.index("load1_fx")], [sine(t) for t in traj.t])
    assert np.allclose(table[:, columns.index("load2_fz")], [ramp(t) for t in traj.t], rtol=0, atol=1e-15)
    assert np.all(table[:, columns.index("load1_fz")] == 0.0)


@pytest.mark.parametrize("method", ["rk4", "adaptive", "implicit"])
def test_the_closed_loop_applies_the_scheduled_forces(method):
    """Joint PD holding the rest pose against a tip load scheduled as one constant segment: the same
    bits as with the constant force (the held-torque table carries the load's rows), and not the
    unloaded run."""
    law = Controller(kind="joint_pd", q_target=tuple(Q0), omega=20.0)
    held = ARM.replace(
        loads=(PointForce(schedule=((), (Segment("constant", -2.0, start=0.0, end=np.inf),))),)
    )
    a = simulate(held, tau=law, q0=Q0, t_end=1.0, dt=0.001, method=method)
    b = simulate(ARM.replace(loads=(PointForce(force=(0.0, -2.0)),)), tau=law, q0=Q0, t_end=1.0, dt=0.001,
                 method=method)  # fmt: skip
    assert np.array_equal(a.q, b.q)
    free = simulate(ARM, tau=law, q0=Q0, t_end=1.0, dt=0.001, method=method)
    assert np.max(np.abs(a.q - free.q)) > 1e-3  # the load acted


def test_a_python_controller_run_applies_the_scheduled_forces(expected):
    traj = simulate(SCHEDULED, tau=lambda t, q, qd: np.zeros(6), control_period=0.01, q0=Q0, t_end=2.0,
                    dt=0.001, method="adaptive", rtol=1e-11, atol=1e-13)  # fmt: skip
    assert np.max(np.abs(traj.q[::50] - expected)) < 1e-9


def test_inputs_at_writes_constant_part_plus_segments_and_tau_skips_the_load_rows():
    from octarm_app.core.loads import scheduled_inputs
    from octarm_app.kernels.inputs import inputs_at, tau_at

    params = ARM.replace(loads=(PointForce(force=(0.25, 0.0)), PointForce(schedule=((), RAMP))))
    torques = Schedule.constant([0.0, 0.0, 1.0, 0.0, 0.0, 0.5])
    table, _ = scheduled_inputs(torques.table, np.empty(0), params.loads)
    pvec = params.to_vector()
    tau = np.empty(6)
    tau_at(0.5, table, tau, False)
    assert tau.tolist() == [0.0, 0.0, 1.0, 0.0, 0.0, 0.5]
    inputs_at(0.5, table, tau, False, pvec)
    assert tau.tolist() == [0.0, 0.0, 1.0, 0.0, 0.0, 0.5]
    row = lambda r: pvec[layout.P_LOADS + r * layout.LOAD_SIZE :][: layout.LOAD_SIZE]  # noqa: E731
    assert row(0)[layout.LOAD_FORCE :].tolist() == [0.25, 0.0, 0.25, 0.0]
    assert row(1)[layout.LOAD_FORCE :].tolist() == [0.0, -1.0, 0.0, 0.0]  # in effect; constant part 0


def test_the_adaptive_method_ends_steps_on_the_forces_breakpoints():
    from octarm_app.core.loads import scheduled_inputs

    _, breaks = scheduled_inputs(Schedule().table, np.empty(0), SCHEDULED.loads, 2.0)
    assert breaks.tolist() == [0.2, 1.0, 1.7]


# --------------------------------------------------------------------------- presets and data

PRESET = """
description = "scheduled force"
[initial]
q0 = [0.3, 0.3, 0.3, 0.0, 0.0, 0.0]
[run]
t_end = 1.0
dt = 0.001
[[loads]]
kind = "force"
at = [2, 0.5]
force = {FORCE}
"""


def test_a_preset_schedule_decodes_and_writes_back():
    text = PRESET.replace("{FORCE}", '{z = [{kind = "ramp", end_value = -2.0, end = 1.0}]}')
    preset = parse_preset(text, "x.toml", "x")
    (load,) = preset.params.loads
    assert load.at == (2, 0.5) and load.force == (0.0, 0.0)
    assert load.schedule == ((), (Segment("ramp", end_value=-2.0, end=1.0),))
    assert world_document(preset.params)["loads"] == [
        {"kind": "force", "at": [2, 0.5], "force": {"z": [{"kind": "ramp", "end": 1.0, "end_value": -2.0}]}}
    ]
    assert ArmParams(**preset.params.to_dict()) == preset.params  # the sidecar's dict reads back


BAD_SCHEDULES = [
    ('{z = [{kind = "constant", value = 1.0, end = 2.0}, {kind = "constant", value = 2.0, start = 1.0}]}',
     "loads[0].force.z[1]: force.z[1] overlaps segment 0 of the same component"),
    ('{x = [{kind = "sine", value = 600.0, amplitude = 500.0, frequency = 1.0}]}',
     "loads[0].force.x[0]: force.x[0] reaches 1100 N; a force component must stay in [-1000, 1000] N"),
    ('{y = []}', "loads[0].force.y: unknown key (allowed: keys x, z)"),
    ('{z = [{kind = "ramp", end_value = 1.0}]}', "loads[0].force.z[0].end: a ramp needs a finite end [s]"),
]  # fmt: skip


@pytest.mark.parametrize("force, message", BAD_SCHEDULES)
def test_a_bad_force_schedule_names_the_file_and_key(force, message):
    with pytest.raises(PresetError) as info:
        parse_preset(PRESET.replace("{FORCE}", force), "bad.toml", "bad")
    assert str(info.value).startswith(f"bad.toml: {message}")


def test_a_force_is_constant_or_scheduled_not_both():
    with pytest.raises(FieldError, match=r"constant .* or scheduled .*, not both") as info:
        PointForce(force=(1.0, 0.0), schedule=((), RAMP))
    assert info.value.field == "force"


def test_the_shipped_ramp_preset_bends_and_stretches_the_arm_and_balances_its_energy():
    preset = load_preset("world_tip_force_ramp")
    from octarm_app import simulate_preset

    traj = simulate_preset(preset)
    at = lambda t: round(t / preset.dt)  # noqa: E731
    assert traj.tip[at(5.0), 1] > 0.15  # bent towards +z by the 2 N load
    assert abs(traj.tip[at(6.4), 1]) < 0.05  # and back once it is off
    # 5 N outwards on three 100 N/m length springs in series: 5 cm each, at the pulse's plateau.
    assert np.allclose(traj.q[at(9.0), :3], 0.35, atol=2e-3)
    assert check_trajectory(traj).energy_balance_error < 1e-4


def test_live_engine_applies_a_presets_scheduled_force():
    from octarm_app.core.model import tip_pose
    from octarm_app.live import engine as eng

    engine = eng.SimEngine(load_preset("world_tip_force_ramp"), recorder_capacity=2000)
    for _ in range(3):  # the sliders drive the torques (zero); the load follows its schedule
        engine._apply(eng.Step(1.0))
    snap = engine.snapshot()
    assert snap.failure is None and snap.t == pytest.approx(3.0)
    assert engine._state.pvec[layout.P_LOADS + layout.LOAD_FORCE + 1] == 2.0  # the plateau, in effect
    assert tip_pose(snap.q)[1] > 0.15  # bent towards +z as in the preset's own run


def test_the_live_download_records_the_scheduled_force_at_each_row():
    from test_engine_export import _download

    from octarm_app.live import engine as eng

    engine = eng.SimEngine(load_preset("world_tip_force_ramp"), recorder_capacity=4000)
    for _ in range(3):
        engine._apply(eng.Step(1.0))
    cols, _ = _download(engine)
    t = cols["t"]
    by_hand = np.where(t < 0.5, 0.0, np.where(t < 2.5, 2.0 * (t - 0.5) / 2.0, 2.0))
    assert t[-1] > 2.9
    np.testing.assert_allclose(cols["load1_fz"], by_hand, rtol=0, atol=1e-12)
    assert np.all(cols["load1_fx"] == 0.0)
