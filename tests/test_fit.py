"""Fitting to a recorded run: synthetic recovery within the stated standard errors, their coverage,
identifiability, the record's inputs and noise level, the Jacobian, and the command's refusals."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from octarm_app import cli, load_preset, simulate_preset
from octarm_app.fitting import FitInputError, fit
from octarm_app.fitting import model as fit_model
from octarm_app.fitting.record import estimate_noise, held_schedule
from octarm_app.fitting.unknowns import base_document, resolve_unknowns

NOISE = (5e-4, 0.01)  # [m], [1/m]: the measurement noise of the lengths and of the curvatures
KEYS = ["params.stiffness[0]", "params.stiffness[3]", "params.damping[0]", "params.mass"]
BASE = """
description = "fit test arm: springs, damping, a step on every channel"

[params]
mass = 1.5
radius = 0.03
stiffness = [100.0, 100.0, 100.0, 1.0, 0.4, 0.1]
rest_pose = [0.3, 0.3, 0.3, 0.0, 0.0, 0.0]
damping = [17.3, 13.1, 6.5, 0.233, 0.0687, 0.00726]

[initial]
q0 = [0.3, 0.3, 0.3, 0.0, 0.0, 0.0]

[run]
t_end = 4.0
dt = 0.01
method = "adaptive"

[inputs]
tau1 = [{kind = "step", value = 3.0, start = 0.2, end = 2.0}]
tau2 = [{kind = "step", value = -2.0, start = 0.5, end = 2.5}]
tau3 = [{kind = "step", value = 2.0, start = 0.1, end = 3.0}]
tau4 = [{kind = "step", value = 0.3, start = 1.0, end = 3.2}]
tau5 = [{kind = "step", value = 0.2, start = 1.5, end = 3.5}]
tau6 = [{kind = "step", value = 0.06, start = 2.0, end = 3.8}]
"""


def write_csv(path, t, q, tau=None) -> None:
    names = ["t", "d1", "d2", "d3", "k1", "k2", "k3"] + (
        [f"tau{i}" for i in range(1, 7)] if tau is not None else []
    )
    table = np.column_stack([t, q] + ([tau] if tau is not None else []))
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def measured(truth, seed: int, noise=NOISE):
    """The truth's q with white noise of the given levels (seeded)."""
    rng = np.random.default_rng(seed)
    scale = np.repeat(np.asarray(noise, dtype=float), 3)
    return truth.q + rng.normal(0.0, 1.0, truth.q.shape) * scale


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """The base preset file and the truth's trajectory (its own schedule, 100 Hz)."""
    folder = tmp_path_factory.mktemp("fit")
    base = folder / "arm.toml"
    base.write_text(textwrap.dedent(BASE))
    return base, simulate_preset(load_preset(base))


def true_value(preset, key: str) -> float:
    name, _, index = key.removeprefix("params.").partition("[")
    value = getattr(preset.params, name)
    return float(value[int(index[:-1])] if index else value)


def thirty_percent_off(preset, keys) -> dict[str, float]:
    return {k: true_value(preset, k) * (1.3 if i % 2 == 0 else 0.7) for i, k in enumerate(keys)}


def test_recovers_each_parameter_within_three_standard_errors(arm, tmp_path):
    base, truth = arm
    preset = load_preset(base)
    data = tmp_path / "measured.csv"
    write_csv(data, truth.t, measured(truth, seed=10), truth.tau)
    result = fit(data, base, KEYS, start=thirty_percent_off(preset, KEYS))
    assert result.converged and not result.interrupted and result.unidentifiable == ()
    errors = (result.values - [true_value(preset, k) for k in KEYS]) / result.standard_errors
    assert np.all(np.abs(errors) < 3.0), dict(zip(KEYS, errors))
    assert np.all(result.standard_errors < 0.05 * np.abs(result.values))  # the data do see them
    sigma = np.repeat(NOISE, 3)
    assert np.all(np.abs(result.rms_after / sigma - 1.0) < 0.1)  # what is left is the noise
    assert np.all(result.rms_before[[0, 3]] > 2.0 * sigma[[0, 3]])  # the start was visibly off
    assert np.all(np.abs(result.sigma / sigma - 1.0) < 0.1)  # the noise estimated from the data
    assert np.allclose(np.diag(result.correlation), 1.0) and np.all(np.abs(result.correlation) <= 1 + 1e-12)


def test_missing_samples_and_uneven_steps(arm, tmp_path):
    """A record with a third of its samples dropped at random is fitted at its own times."""
    base, truth = arm
    preset = load_preset(base)
    keep = np.sort(np.random.default_rng(7).choice(len(truth), size=2 * len(truth) // 3, replace=False))
    keep[0] = 0
    data = tmp_path / "gappy.csv"
    write_csv(data, truth.t[keep], measured(truth, seed=2)[keep])  # no tau columns: the base's schedule
    keys = ["params.stiffness[3]", "params.damping[0]"]
    result = fit(data, base, keys, start=thirty_percent_off(preset, keys), noise=NOISE)
    assert result.noise_source == "given" and len(result.t) == keep.size
    errors = (result.values - [true_value(preset, k) for k in keys]) / result.standard_errors
    assert np.all(np.abs(errors) < 3.0), errors


@pytest.mark.slow
def test_stated_intervals_hold_about_as_often_as_they_claim(arm, tmp_path):
    """Over many noise draws, |error| < 1.96 standard errors about 95 % of the time, and the squared
    errors in standard errors average about 1 (chi-squared with one degree of freedom)."""
    base, truth = arm
    preset = load_preset(base)
    z = []
    for seed in range(24):
        data = tmp_path / f"m{seed}.csv"
        write_csv(data, truth.t, measured(truth, seed=100 + seed), truth.tau)
        result = fit(data, base, KEYS, start=thirty_percent_off(preset, KEYS))
        z.append((result.values - [true_value(preset, k) for k in KEYS]) / result.standard_errors)
    z = np.array(z)
    inside = float(np.mean(np.abs(z) < 1.96))
    assert 0.85 <= inside <= 1.0, (inside, z)
    assert 0.5 < float(np.mean(z**2)) < 1.6, z


def test_a_coordinate_that_never_moves_leaves_its_damping_unidentifiable(tmp_path):
    """A straight arm pushed only along its lengths stays straight: nothing in the record depends on
    the damping of a curvature, and the fit names it."""
    base = tmp_path / "straight.toml"
    text = textwrap.dedent(BASE).split("[inputs]")[0] + "[inputs]\n"
    text += 'tau1 = [{kind = "step", value = 3.0, start = 0.2, end = 2.0}]\n'
    text += 'tau3 = [{kind = "step", value = 2.0, start = 0.1, end = 3.0}]\n'
    base.write_text(text)
    truth = simulate_preset(load_preset(base))
    assert np.all(truth.q[:, 3:] == 0.0)
    data = tmp_path / "straight.csv"
    write_csv(data, truth.t, measured(truth, seed=3), truth.tau)
    result = fit(data, base, ["params.damping[0]", "params.damping[3]"], start={"params.damping[0]": 20.0})
    assert result.unidentifiable == ("params.damping[3]",)
    assert result.rank == 1
    assert np.isinf(result.standard_errors[1]) and np.isfinite(result.standard_errors[0])
    assert "the data cannot identify: params.damping[3]" in result.summary()


def test_jacobian_matches_central_differences(arm, tmp_path):
    """The forward-difference Jacobian against central differences with a 10x larger step."""
    base, truth = arm
    data = tmp_path / "m.csv"
    write_csv(data, truth.t, measured(truth, seed=4), truth.tau)
    preset, raw = base_document(base)
    from octarm_app.fitting.record import read_record  # the record as `fit` reads it

    record = read_record(data, preset.params)
    unknowns = resolve_unknowns(KEYS, preset, raw)
    schedule = held_schedule(record.t, record.tau)
    model = fit_model.RecordModel(
        unknowns, record.t, record.q, np.repeat(NOISE, 3), np.concatenate([preset.q0, preset.qd0]),
        preset.params.to_vector(), np.array(schedule.table), schedule.breakpoints(record.t[-1]), True,
        preset.params,
    )  # fmt: skip
    values = np.array([u.start for u in unknowns]) * 1.1
    jac, _ = model.jacobian(values)
    for j in range(len(unknowns)):
        h = 1e-4 * values[j]
        up, down = values.copy(), values.copy()
        up[j] += h
        down[j] -= h
        q, ok = model.simulate(np.array([up, down]))
        assert ok.all()
        central = (model.residuals(q[0]) - model.residuals(q[1])) / (2 * h)
        assert np.linalg.norm(jac[:, j] - central) < 1e-3 * np.linalg.norm(central), unknowns[j].name


def test_held_inputs_reproduce_the_samples():
    t = np.array([0.0, 0.1, 0.25, 0.3, 0.5, 0.7])
    tau = np.zeros((6, 6))
    tau[2:4, 0] = 1.5  # a step on at 0.25, off at 0.5
    tau[:, 4] = np.linspace(0.0, 1.0, 6)  # a ramp, sampled
    schedule = held_schedule(t, tau)
    for i in range(len(t) - 1):
        for s in (t[i], 0.5 * (t[i] + t[i + 1])):  # at each sample and until the next
            assert np.array_equal(schedule(s), tau[i])
    assert len(schedule.channels[0]) == 1 and schedule.channels[1] == ()  # equal runs merge, zeros go
    assert np.array_equal(schedule(10.0), tau[-1])


def test_noise_estimate_of_white_noise_on_a_smooth_signal():
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 10.0, 3000))  # uneven steps
    smooth = np.column_stack(
        [0.3 + 0.01 * np.sin(t + j) for j in range(3)] + [np.cos(0.5 * t + j) for j in range(3)]
    )
    q = smooth + rng.normal(0.0, 1.0, smooth.shape) * np.repeat([2e-4, 0.02], 3)
    sigma = estimate_noise(t, q)
    assert np.allclose(sigma[:3], 2e-4, rtol=0.06) and np.allclose(sigma[3:], 0.02, rtol=0.06)


def test_array_keys_expand_and_bounds_are_checked(arm):
    base, _ = arm
    preset, raw = base_document(base)
    unknowns = resolve_unknowns(["params.damping"], preset, raw, bounds={"params.damping": (0.0, 50.0)})
    assert [u.name for u in unknowns] == [f"params.damping[{i}]" for i in range(6)]
    assert all((u.lower, u.upper) == (0.0, 50.0) for u in unknowns)
    with pytest.raises(FitInputError, match=r"params.stiffness\[0\]: bounds \[-1.0, 5.0\] are not inside"):
        resolve_unknowns(["params.stiffness[0]"], preset, raw, bounds={"params.stiffness[0]": (-1.0, 5.0)})
    with pytest.raises(FitInputError, match=r"params.mass: start value 9.0 is outside its bounds"):
        resolve_unknowns(
            ["params.mass"], preset, raw, start={"params.mass": 9.0}, bounds={"params.mass": (1, 2)}
        )
    with pytest.raises(FitInputError, match=r"params.mas: unknown key \(allowed: keys mass, radius"):
        resolve_unknowns(["params.mas"], preset, raw)
    with pytest.raises(FitInputError, match=r"run.t_end: not one of the simulator's parameters"):
        resolve_unknowns(["run.t_end"], preset, raw)
    with pytest.raises(FitInputError, match=r"initial.q0\[1\]: start value 0.005 is outside"):
        resolve_unknowns(["initial.q0[1]"], preset, raw, start={"initial.q0[1]": 0.005})  # min_length 0.01


def test_a_closed_loop_base_needs_the_recorded_torques(tmp_path):
    """Without tau columns the model would run the preset's schedule open loop, not its controller."""
    preset = load_preset("control_tip_setpoint")
    truth = simulate_preset(preset, t_end=0.5)
    data = tmp_path / "closed_loop.csv"
    write_csv(data, truth.t, truth.q)
    with pytest.raises(FitInputError, match=r"has a \[controller\].*tau1 .. tau6 columns"):
        fit(data, "control_tip_setpoint", ["params.mass"])


def test_stop_keeps_the_best_values_so_far(arm, tmp_path):
    base, truth = arm
    preset = load_preset(base)
    data = tmp_path / "m.csv"
    write_csv(data, truth.t, measured(truth, seed=6), truth.tau)
    seen: list[float] = []
    result = fit(
        data, base, KEYS, start=thirty_percent_off(preset, KEYS),
        on_progress=lambda n, most, cost: seen.append(cost), should_stop=lambda: len(seen) >= 3,
    )  # fmt: skip
    assert result.interrupted and not result.converged and result.evaluations == 3
    assert 0.5 * np.sum(((result.fitted - result.measured) / result.sigma) ** 2) == pytest.approx(min(seen))


# --------------------------------------------------------------------------- the command


@pytest.fixture
def record_csv(arm, tmp_path):
    base, truth = arm
    data = tmp_path / "measured.csv"
    write_csv(data, truth.t, measured(truth, seed=8), truth.tau)
    return base, data


def test_cli_writes_a_preset_that_loads_and_simulates(record_csv, tmp_path, capsys):
    base, data = record_csv
    out, plot = tmp_path / "fitted.toml", tmp_path / "fit.png"
    argv = ["fit", str(data), "--base", str(base), "--fit", "params.stiffness[3],params.mass", "-o", str(out)]
    assert cli.main([*argv, "--start", "params.mass=1.9", "--plot", str(plot), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "params.mass" in printed and "residual RMS" in printed and f"wrote {out}" in printed
    fitted = load_preset(out)
    assert plot.stat().st_size > 10_000
    assert fitted.params.mass == pytest.approx(1.5, rel=0.05) and fitted.params.mass != 1.5
    run = simulate_preset(fitted)  # the fitted preset replays the record's inputs, the whole record
    assert run.t[-1] == pytest.approx(4.0) and np.array_equal(run.tau[-1], np.zeros(6))
    assert cli.main(["simulate", str(out), "-o", str(tmp_path / "again.csv"), "--no-progress"]) == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fit", "params.mas"], "params.mas: unknown key (allowed: keys mass, radius"),
        (
            ["--fit", "params.mass", "--bound", "params.mass=-1:3"],
            "params.mass: bounds [-1.0, 3.0] are not inside",
        ),
        (["--fit", "params.damping[0]", "--start", "params.damping[0]=-2"], "start value -2.0 is outside"),
        (["--fit", "params.mass", "--noise", "0.001"], "expected 2 (or 6) numbers"),
    ],
)
def test_cli_refuses_bad_input_and_writes_nothing(record_csv, tmp_path, capsys, args, message):
    base, data = record_csv
    out = tmp_path / "fitted.toml"
    assert cli.main(["fit", str(data), "--base", str(base), "-o", str(out), "--no-progress", *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_cli_refuses_a_bad_csv(arm, tmp_path, capsys):
    base, _ = arm
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "t,d1,d2,d3,k1,k2,k3\n0,0.3,0.3,0.3,0,0,0\n0.01,0.3,oops,0.3,0,0,0\n0.02,0.3,0.3,0.3,0,0,0\n"
    )
    out = tmp_path / "fitted.toml"
    assert cli.main(["fit", str(bad), "--base", str(base), "--fit", "params.mass", "-o", str(out)]) == 2
    assert "bad.csv: line 3, column d2: 'oops' is not a number" in capsys.readouterr().err
    assert not out.exists()


def test_cli_a_fit_that_does_not_converge_writes_nothing(record_csv, tmp_path, capsys):
    base, data = record_csv
    out = tmp_path / "fitted.toml"
    argv = ["fit", str(data), "--base", str(base), "--fit", ",".join(KEYS), "-o", str(out), "--no-progress"]
    assert cli.main([*argv, "--start", "params.mass=2.5", "--max-evaluations", "2"]) == 1
    err = capsys.readouterr().err
    assert "did not converge after 2 evaluations" in err and "nothing written" in err
    assert not out.exists()


def test_cli_ctrl_c_writes_the_best_fit_so_far(record_csv, tmp_path, capsys, monkeypatch):
    base, data = record_csv
    out = tmp_path / "fitted.toml"
    calls = {"n": 0}
    run_one = fit_model.RecordModel.run_one

    def interrupted_on_the_third(self, values):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return run_one(self, values)

    monkeypatch.setattr(fit_model.RecordModel, "run_one", interrupted_on_the_third)
    argv = ["fit", str(data), "--base", str(base), "--fit", ",".join(KEYS), "-o", str(out), "--no-progress"]
    assert cli.main([*argv, "--start", "params.mass=2.0"]) == 130
    assert "interrupted: wrote the best fit so far" in capsys.readouterr().err
    assert load_preset(out).params.mass != 2.0  # the second evaluation's, better than the start


def test_cli_plot_without_matplotlib_is_refused_before_fitting(record_csv, tmp_path, capsys, monkeypatch):
    from octarm_app.cli import fit as fit_command  # the module whose check is replaced

    base, data = record_csv
    monkeypatch.setattr(fit_command, "have_matplotlib", lambda: False)
    out = tmp_path / "fitted.toml"
    argv = ["fit", str(data), "--base", str(base), "--fit", "params.mass", "-o", str(out)]
    assert cli.main([*argv, "--plot", str(tmp_path / "p.png")]) == 2
    assert 'plotting needs matplotlib: pip install "octarm_app[docs]"' in capsys.readouterr().err
    assert not out.exists()
