"""A sweep's rows against the same runs done one by one through `simulate`, bit for bit: the fast
path (RK4, adaptive, trajectories), the generic path, runs that stop early and runs that are refused,
and the fast path's checks against the preset reader."""

from __future__ import annotations

import copy
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from octarm_app import SimulationError, simulate_preset
from octarm_app.io.presets import PresetError, preset_from_raw
from octarm_app.sweeps import load_sweep, run_sweep
from octarm_app.sweeps.keys import set_value
from octarm_app.sweeps.plan import SUMMARY_NUMBERS, Plan, fast_inputs

STATE = ["d1", "d2", "d3", "k1", "k2", "k3"]
FINAL = STATE + [f"{s}_dot" for s in STATE]


def spec_file(tmp_path, body: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return load_sweep(path)


def alone(spec, values, method):
    """The run with these values, on its own: the base document edited, read, simulated."""
    raw = copy.deepcopy(spec.base_raw)
    for key, value in zip(spec.keys, values):
        set_value(raw, key.path, float(value))
    preset = preset_from_raw(raw, "alone", "alone")
    try:
        return simulate_preset(preset, method=method), "ok"
    except SimulationError as exc:
        return exc.trajectory, str(exc)


def expected_row(traj) -> dict:
    lengths = traj.q[:, :3].min(axis=1)
    i = int(np.argmin(lengths))
    row = dict(zip(FINAL, np.r_[traj.q[-1], traj.qd[-1]]))
    row |= dict(zip(("tip_x", "tip_z", "tip_angle"), traj.tip[-1]))
    row |= {
        "t_final": traj.t[-1],
        "kinetic_energy": traj.kinetic_energy[-1],
        "potential_energy": traj.potential_energy[-1],
        "min_section_length": lengths[i],
        "t_min_section_length": traj.t[i],
        "rhs_evaluations": traj.info["rhs_evaluations"],
    }
    return row


def assert_rows_equal_alone(spec, table, method, runs):
    df = table.to_pandas()
    assert df["run"].tolist() == list(range(spec.n_runs))
    for r in runs:
        traj, status = alone(spec, spec.values[r], method)
        row = df.iloc[r]
        assert row["status"] == status
        for j, key in enumerate(spec.keys):
            assert row[key.text] == spec.values[r, j]
        for column, value in expected_row(traj).items():
            assert row[column] == value, (r, column, row[column], value)  # bit for bit


MIXED = """
base = "paper_step_extension"
[run]
t_end = 2.0
[sweep]
method = "random"
samples = 24
seed = 4
[[sweep.axis]]
key = "params.mass"
range = [0.8, 2.0]
[[sweep.axis]]
key = "inputs.tau3[0].value"
range = [-0.05, 2e-4]
[[sweep.axis]]
key = "initial.qd0[5]"
range = [-0.5, 0.5]
[[sweep.axis]]
key = "params.stiffness[1]"
range = [0.0, 2.0]
"""


@pytest.mark.parametrize("method", ["adaptive", "rk4"])
def test_fast_path_rows_equal_single_simulate_runs(tmp_path, method):
    spec = spec_file(
        tmp_path, MIXED.replace("samples = 24", "samples = 8" if method == "rk4" else "samples = 24")
    )
    table = run_sweep(spec, method=method, workers=2)
    status = table.column("status").to_pylist()
    assert "ok" in status and any("minimum length" in s for s in status)  # both kinds are covered
    assert_rows_equal_alone(spec, table, method, range(spec.n_runs))


def test_trajectories_are_every_kth_sample_of_simulate(tmp_path):
    body = MIXED.replace("samples = 24", "samples = 6") + "[outputs]\ntrajectory_every = 0.25\n"
    spec = spec_file(tmp_path, body)
    out = tmp_path / "out"
    run_sweep(spec, out, method="adaptive")
    import pandas as pd

    traj_df = pd.read_parquet(out / "trajectories")
    for r in range(spec.n_runs):
        traj, _ = alone(spec, spec.values[r], "adaptive")
        got = traj_df[traj_df["run"] == r].sort_values("t")
        k = 250  # 0.25 s / 1 ms
        assert np.array_equal(got["t"].to_numpy(), traj.t[::k])
        assert np.array_equal(got[FINAL].to_numpy(), np.hstack([traj.q, traj.qd])[::k])
        assert np.array_equal(got[[f"tau{i}" for i in range(1, 7)]].to_numpy(), traj.tau[::k])
        assert np.array_equal(got[["tip_x", "tip_z", "tip_angle"]].to_numpy(), traj.tip[::k])


def test_generic_path_rows_equal_single_simulate_runs(tmp_path):
    """run.t_end and sliders.tau_range[2] have no fast-path target: each run's document is edited and
    read by the preset reader, as a [controller] key will be."""
    spec = spec_file(
        tmp_path,
        """
        base = "paper_step_extension"
        [sweep]
        method = "grid"
        [[sweep.axis]]
        key = "run.t_end"
        values = [0.5, 1.25, 0.0015]
        [[sweep.axis]]
        key = "sliders.tau_range[2]"
        values = [0.002, -1.0]
        [[sweep.axis]]
        key = "params.mass"
        values = [1.0]
        """,
    )
    assert [k.target.kind for k in spec.keys] == ["generic", "generic", "param"]
    table = run_sweep(spec, method="adaptive")
    df = table.to_pandas()
    assert df.loc[0, "t_final"] == 0.5 and df.loc[2, "t_final"] == 1.25
    assert_rows_equal_alone(spec, table, "adaptive", [0, 2])
    for r, where in ((1, "sliders.tau_range[2]"), (3, "sliders.tau_range[2]"), (4, "run.t_end")):
        assert df.loc[r, "status"].startswith("invalid: ") and where in df.loc[r, "status"]
        assert np.isnan(df.loc[r, "d3"])


def test_fast_and_generic_paths_agree(tmp_path):
    fast = spec_file(tmp_path, MIXED.replace("samples = 24", "samples = 10"), "a.toml")
    table = run_sweep(fast, method="adaptive")
    plan = Plan.build(fast.keys, fast.base, fast.base_raw, "adaptive", None)
    generic = replace(plan, fast=False)
    from octarm_app.sweeps.plan import run_chunk

    slow = run_chunk(generic, 0, 0, fast.values)
    df = table.to_pandas()
    assert list(df["status"]) == list(slow.status)
    assert np.array_equal(df[list(SUMMARY_NUMBERS)].to_numpy(), slow.numbers, equal_nan=True)


def test_refused_runs_are_rows_naming_key_and_reason(tmp_path):
    spec = spec_file(
        tmp_path,
        """
        base = "paper_step_extension"
        [run]
        t_end = 0.5
        [sweep]
        method = "grid"
        [[sweep.axis]]
        key = "params.mass"
        values = [1.0, -1.0]
        [[sweep.axis]]
        key = "initial.q0[1]"
        values = [0.3, 0.005]
        """,
    )
    df = run_sweep(spec, method="rk4").to_pandas()
    assert df.loc[0, "status"] == "ok"
    assert df.loc[1, "status"].startswith("invalid: paper_step_extension: initial.q0[1]: section length d2")
    assert "params.mass: expected a number > 0, got -1.0" in df.loc[2, "status"]
    assert df.loc[1:, "d1"].isna().all()


def test_fast_checks_match_the_preset_reader(tmp_path):
    """Random values (many invalid) through the fast path's checks and through preset_from_raw: the
    same runs are refused, and valid runs get the same parameter vector, state and schedule."""
    spec = spec_file(
        tmp_path,
        """
        base = "paper_step_extension"
        [sweep]
        method = "random"
        samples = 300
        seed = 9
        [[sweep.axis]]
        key = "params.mass"
        range = [-0.5, 2.0]
        [[sweep.axis]]
        key = "params.min_length"
        range = [-0.01, 0.4]
        [[sweep.axis]]
        key = "initial.q0[0]"
        range = [0.0, 0.5]
        [[sweep.axis]]
        key = "params.rest_pose[2]"
        range = [0.0, 0.5]
        [[sweep.axis]]
        key = "params.radius"
        range = [-0.01, 0.05]
        [[sweep.axis]]
        key = "inputs.tau3[0].value"
        range = [-1.0, 1.0]
        """,
    )
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", None)
    y0s, pvecs, tables, problems = fast_inputs(plan, np.asarray(spec.values))
    n_refused = 0
    for r in range(spec.n_runs):
        raw = copy.deepcopy(spec.base_raw)
        for key, value in zip(spec.keys, spec.values[r]):
            set_value(raw, key.path, float(value))
        try:
            preset = preset_from_raw(raw, "x", "x")
        except PresetError:
            assert problems[r] is not None, r
            n_refused += 1
            continue
        assert problems[r] is None, (r, problems[r])
        assert np.array_equal(pvecs[r], preset.params.to_vector())
        assert np.array_equal(y0s[r], np.r_[preset.q0, preset.qd0])
        assert np.array_equal(tables[r], preset.schedule.table)
    assert 30 < n_refused < 270


def test_section_masses_must_still_sum_to_the_mass(tmp_path):
    text = tmp_path / "base.toml"
    from octarm_app.io.presets import preset_dir

    base = (preset_dir() / "paper_step_extension.toml").read_text()
    base = base.replace(
        'mass_distribution = "uniform"', 'mass_distribution = "per_section"\nsection_masses = [0.5, 0.5, 0.5]'
    )
    text.write_text(base)
    spec = spec_file(
        tmp_path,
        """
        base = "base.toml"
        [run]
        t_end = 0.01
        [sweep]
        method = "grid"
        [[sweep.axis]]
        key = "params.section_masses[0]"
        values = [0.5, 0.7]
        """,
    )
    df = run_sweep(spec).to_pandas()
    assert df.loc[0, "status"] == "ok"
    assert "params.section_masses: section_masses sum to 1.7 kg but mass is 1.5 kg" in df.loc[1, "status"]


def test_local_strategies_give_the_same_rows(tmp_path):
    spec = spec_file(tmp_path, MIXED.replace("samples = 24", "samples = 40"))
    tables = {
        (s, w): run_sweep(spec, method="adaptive", workers=w, strategy=s).drop_columns(["wall_time"])
        for s, w in (("threads", 1), ("threads", 2), ("prange", 2), ("processes", 2))
    }
    first = next(iter(tables.values()))
    for key, table in tables.items():
        assert table.equals(first), key


def test_a_base_with_a_table_the_fast_path_does_not_know_takes_the_generic_path(tmp_path):
    """E.g. a [controller] table: the batch kernel would ignore it, simulate_preset runs it."""
    spec = spec_file(tmp_path, MIXED)
    assert Plan.build(spec.keys, spec.base, spec.base_raw, "adaptive", None).fast
    raw = dict(spec.base_raw, controller={"target": [0.3, 0.3, 0.35, 0.0, 0.0, 0.0]})
    assert not Plan.build(spec.keys, spec.base, raw, "adaptive", None).fast


def test_controller_targets_and_gains_sweep_like_single_closed_loop_runs(tmp_path):
    """A closed-loop base (`[controller]`): its target and gains are keys like any other, and each
    row is the closed loop `simulate_preset` runs for the edited preset."""
    spec = spec_file(
        tmp_path,
        """
        base = "control_tip_setpoint"
        [run]
        t_end = 0.5
        [sweep]
        method = "grid"
        [[sweep.axis]]
        key = "controller.target[0]"
        values = [0.7, 0.8]
        [[sweep.axis]]
        key = "controller.omega"
        values = [10.0, 0.0]
        """,
    )
    assert [k.target.kind for k in spec.keys] == ["generic", "generic"]
    table = run_sweep(spec, method="rk4")
    df = table.to_pandas()
    assert_rows_equal_alone(spec, table, "rk4", [0, 2])
    for r in (1, 3):  # omega = 0 is refused by the controller's schema, naming the key
        assert df.loc[r, "status"].startswith("invalid: ") and "controller.omega" in df.loc[r, "status"]
    assert df.loc[2, "tip_x"] > df.loc[0, "tip_x"], "the farther target pulls the tip farther"
