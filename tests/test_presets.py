"""Preset files: the shipped scenarios and the schema that guards them."""

from __future__ import annotations

import math
import re
import sys
from dataclasses import fields
from pathlib import Path
from typing import get_type_hints

import numpy as np
import pytest

from octarm_app import ArmParams, Schedule, Segment, generalized_forces, simulate, simulate_preset
from octarm_app.core.checks import check_trajectory
from octarm_app.io.presets import (
    DEFAULT_PRESET,
    MAX_MAGNITUDE,
    Preset,
    PresetError,
    list_presets,
    load_preset,
    preset_dir,
    preset_names,
)
from octarm_app.sim.simulate import MAX_SAMPLES, _time_grid

SHIPPED = {
    "paper_step_extension",
    "paper_bend_extend",
    "octarm_interactive",
    "vertical_gravity",
    "straight_start",
    "control_tip_setpoint",
    "control_tip_circle",
    "world_payload_lift",
    "world_floor_rest",
    "world_disc_push",
    "world_tip_force_ramp",
}
MAX_SKEW = 1e-6
MAX_ENERGY_ERROR = 1e-3

_runs: dict[str, object] = {}


def run(name: str):
    """The preset's full run, computed once per test session."""
    if name not in _runs:
        _runs[name] = simulate_preset(load_preset(name))
    return _runs[name]


def test_shipped_presets_are_listed_and_sorted():
    names = preset_names()
    assert set(names) == SHIPPED
    assert names == sorted(names)
    assert [p.name for p in list_presets()] == names
    assert DEFAULT_PRESET in names


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_preset_loads_with_consistent_fields(name):
    p = load_preset(name)
    assert isinstance(p, Preset)
    assert p.name == name
    assert p.source == f"builtin:{name}"
    assert p.description and "\n" not in p.description
    assert isinstance(p.params, ArmParams)
    assert isinstance(p.schedule, Schedule)
    assert p.q0.shape == (6,) and p.qd0.shape == (6,)
    assert np.all(p.q0[:3] > p.params.min_length)
    assert p.method in ("rk4", "adaptive", "scipy")
    assert p.t_end > 0 and 0 < p.dt <= p.t_end
    assert len(p.tau_range) == 6 and all(x > 0 and math.isfinite(x) for x in p.tau_range)
    with pytest.raises(ValueError):
        p.q0[0] = 1.0  # read-only


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_preset_file_states_its_assumptions(name):
    text = (preset_dir() / f"{name}.toml").read_text()
    header = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        header.append(line)
    assert len(header) >= 5, "a preset starts with a header comment"
    assert "ssumption" in "\n".join(header)


def test_load_by_path_matches_load_by_name():
    path = preset_dir() / "paper_step_extension.toml"
    by_path = load_preset(path)
    by_str = load_preset(str(path))
    by_name = load_preset("paper_step_extension")
    assert by_path.source == str(path) == by_str.source
    assert by_path.params == by_name.params
    assert by_path.schedule == by_name.schedule
    assert np.array_equal(by_path.q0, by_name.q0)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_preset_runs_to_its_end_with_model_checks_in_range(name):
    p = load_preset(name)
    traj = run(name)
    n = round(p.t_end / p.dt) + 1
    assert len(traj) == n
    assert traj.t[-1] == pytest.approx(p.t_end, abs=1e-12)
    for a in (traj.q, traj.qd, traj.tau, traj.tip):
        assert np.all(np.isfinite(a))
    checks = check_trajectory(traj)
    assert checks.min_det_mass_matrix > 0
    assert checks.max_skew_residual < MAX_SKEW
    assert checks.energy_balance_error < MAX_ENERGY_ERROR
    assert checks.min_section_length > p.params.min_length


def test_paper_step_extension():
    p = load_preset("paper_step_extension")
    assert p.params.stiffness == (0.0,) * 6 and p.params.damping == (0.0,) * 6
    assert p.params.gravity == (0.0, 0.0) and p.params.mass_distribution == "uniform"
    traj = run("paper_step_extension")
    on = traj.t < 5.0
    assert np.all(traj.tau[on, 2] == 1e-4) and np.all(traj.tau[~on, 2] == 0.0)
    assert np.all(traj.tau[:, [0, 1, 3, 4, 5]] == 0.0)
    d3 = traj.q[:, 2]
    assert np.all(np.diff(d3) >= 0.0), "d3 extends monotonically"
    assert d3[-1] - d3[0] > 0.01
    theta = traj.q[:, 3:] * traj.q[:, :3]  # bending angles k_i d_i
    assert np.degrees(np.max(np.abs(theta - theta[0]))) < 1.0


def test_paper_bend_extend_ends_near_the_stated_radii():
    p = load_preset("paper_bend_extend")
    assert p.params.stiffness == (0.0,) * 6 and p.params.gravity == (0.0, 0.0)
    traj = run("paper_bend_extend")
    radii = 1.0 / traj.q[-1, 3:]
    assert radii == pytest.approx([10.0, 10.0, 0.85], rel=0.10)
    assert traj.q[-1, 2] > traj.q[0, 2] + 0.05, "section 3 extends"
    assert np.max(np.abs(traj.qd[-1])) < 1e-3, "the manoeuvre ends at rest"
    # sections 1 and 2 stay near a radius of 10 m all along
    assert np.all(np.abs(1.0 / traj.q[:, 3:5] - 10.0) < 2.5)


def test_octarm_interactive_constant_input_steady_pose_and_return_to_rest():
    p = load_preset("octarm_interactive")
    K = np.array(p.params.stiffness)
    rest = np.array(p.params.rest_pose)
    assert np.all(K > 0) and np.all(np.array(p.params.damping) > 0)
    assert p.params.gravity == (0.0, 0.0)
    tau = p.schedule(0.0)
    assert np.array_equal(p.schedule(7.3), tau), "constant inputs: the app drives it with sliders"
    held = run("octarm_interactive")
    np.testing.assert_allclose(held.q[-1], rest + tau / K, atol=1e-4)
    assert np.max(np.abs(held.qd[-1])) < 1e-3
    back = simulate(p.params, held.q[-1], held.qd[-1], tau=None, t_end=8.0, dt=p.dt)
    np.testing.assert_allclose(back.q[-1], rest, atol=1e-4)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_octarm_interactive_full_sliders_stay_valid(sign):
    """All sliders slammed to one end from rest: the run stays valid and settles where K says."""
    p = load_preset("octarm_interactive")
    tau = sign * np.array(p.tau_range)
    traj = simulate(p.params, p.params.rest_pose, tau=tau, t_end=6.0, dt=p.dt)
    assert traj.q[:, :3].min() > 0.15
    np.testing.assert_allclose(traj.q[-1], np.array(p.params.rest_pose) + tau / p.params.stiffness, atol=2e-3)


def test_vertical_gravity_sags_lifts_and_settles():
    p = load_preset("vertical_gravity")
    assert p.params.gravity[1] < 0 and min(p.params.stiffness) > 0
    traj = run("vertical_gravity")
    tip_z = traj.tip[:, 1]
    i_sag, i_lift = np.searchsorted(traj.t, [3.9, 8.4])
    assert tip_z[i_sag] < -0.1, "the arm sags under gravity"
    # the feedforward G(q_rest) (4 s - 9 s) makes the straight rest pose the equilibrium again
    np.testing.assert_allclose(traj.q[i_lift], p.params.rest_pose, atol=1e-4)
    assert tip_z[-1] < -0.1
    # the end is an equilibrium of springs and gravity
    residual = generalized_forces(traj.q[-1], np.zeros(6), p.params)
    assert np.max(np.abs(residual)) < 1e-2


def test_straight_start_starts_straight_and_crosses_it():
    p = load_preset("straight_start")
    assert np.all(p.q0[3:] == 0.0) and np.all(p.qd0 == 0.0)
    traj = run("straight_start")
    for j in (3, 4, 5):
        k = traj.q[1:, j]
        assert np.count_nonzero(np.diff(np.sign(k))) >= 4


# --------------------------------------------------------------------------- malformed files

BASE = (preset_dir() / "paper_step_extension.toml").read_text()
STEP = 'tau3 = [{kind = "step", value = 1e-4, start = 0.0, end = 5.0}]'


def _edit(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


MALFORMED = {
    "unknown key": (_edit("radius = 0.03", 'radius = 0.03\ncolour = "red"'), "params.colour", "mass"),
    "unknown table": (BASE + "\n[extras]\nx = 1\n", "extras", "params"),
    "unknown segment key": (
        _edit("value = 1e-4,", "value = 1e-4, vaule = 2.0,"),
        "inputs.tau3[0].vaule",
        "rise",
    ),
    "unknown channel": (_edit("tau3 = [", "tau7 = ["), "inputs.tau7", "tau6"),
    "wrong type": (_edit("mass = 1.5 ", 'mass = "heavy" '), "params.mass", "> 0"),
    "bool for number": (_edit("mass = 1.5 ", "mass = true "), "params.mass", "kg"),
    "wrong type kind": (_edit('kind = "step"', 'kind = "square"'), "inputs.tau3[0].kind", "smooth_pulse"),
    "wrong type method": (_edit('method = "rk4"', 'method = "euler"'), "run.method", "adaptive"),
    "wrong length q0": (
        _edit("q0 = [0.3, 0.3, 0.3, 0.1, 0.1, 0.1]", "q0 = [0.3, 0.3, 0.3, 0.1, 0.1]"),
        "initial.q0",
        "6 numbers",
    ),
    "wrong length stiffness": (
        _edit(
            "stiffness = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "stiffness = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"
        ),
        "params.stiffness",
        "6 numbers",
    ),
    "NaN": (
        _edit("stiffness = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "stiffness = [0.0, 0.0, nan, 0.0, 0.0, 0.0]"),
        "params.stiffness[2]",
        ">= 0",
    ),
    "NaN in q0": (
        _edit("q0 = [0.3, 0.3, 0.3, 0.1, 0.1, 0.1]", "q0 = [0.3, nan, 0.3, 0.1, 0.1, 0.1]"),
        "initial.q0[1]",
        "finite",
    ),
    "NaN in a segment": (_edit("value = 1e-4", "value = nan"), "inputs.tau3[0].value", "finite"),
    "infinite mass": (_edit("mass = 1.5 ", "mass = inf "), "params.mass", "> 0"),
    "negative mass": (_edit("mass = 1.5 ", "mass = -1.5 "), "params.mass", "> 0"),
    "negative stiffness": (
        _edit("stiffness = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "stiffness = [0.0, 0.0, 0.0, 0.0, -1.0, 0.0]"),
        "params.stiffness[4]",
        ">= 0",
    ),
    "overlapping schedule": (
        _edit(STEP, STEP[:-1] + ', {kind = "ramp", end_value = 1e-4, start = 4.0, end = 6.0}]'),
        "inputs.tau3[1]",
        "disjoint",
    ),
    "segment end before start": (_edit("end = 5.0", "end = -1.0"), "inputs.tau3[0].end", "> start"),
    "ramp without an end": (
        _edit(STEP, 'tau3 = [{kind = "ramp", value = 1e-4, end_value = 0.0}]'),
        "inputs.tau3[0].end",
        "not for ramp",
    ),
    "pulse rise too long": (
        _edit(STEP, 'tau3 = [{kind = "smooth_pulse", value = 1e-4, end = 5.0, rise = 3.0}]'),
        "inputs.tau3[0].rise",
        "(end - start) / 2",
    ),
    "section masses do not sum": (
        _edit(
            'mass_distribution = "uniform"',
            'mass_distribution = "per_section"\nsection_masses = [0.5, 0.5, 0.6]',
        ),
        "params.section_masses",
        "sum to params.mass",
    ),
    "q0 shorter than min_length": (
        _edit("q0 = [0.3, 0.3, 0.3,", "q0 = [0.3, 0.005, 0.3,"),
        "initial.q0[1]",
        "min_length",
    ),
    "t_end not a multiple of dt": (_edit("dt = 0.001 ", "dt = 0.003 "), "run.t_end", "multiple"),
    "missing required key": (_edit("t_end = 10.0", ""), "run.t_end", "> 0"),
    "zero slider range": (_edit("tau_range = [0.001,", "tau_range = [0.0,"), "sliders.tau_range[0]", "> 0"),
    "channel not an array": (
        _edit(STEP, 'tau3 = {kind = "step", value = 1e-4}'),
        "inputs.tau3",
        "array of segment tables",
    ),
    "huge slider range": (
        _edit("tau_range = [0.001,", "tau_range = [1e308,"),
        "sliders.tau_range[0]",
        "6 numbers > 0",
    ),
    "huge mass": (_edit("mass = 1.5 ", "mass = 1e308 "), "params.mass", "kg"),
    "huge gravity": (_edit("gravity = [0.0, 0.0]", "gravity = [1e308, 0.0]"), "params.gravity[0]", "g_x"),
    "huge negative gravity": (
        _edit("gravity = [0.0, 0.0]", "gravity = [0.0, -2e6]"),
        "params.gravity[1]",
        "2 numbers",
    ),
    "huge integer": (_edit("mass = 1.5 ", "mass = 1000001 "), "params.mass", "kg"),
    "huge segment end": (_edit("end = 5.0", "end = 1e300"), "inputs.tau3[0].end", "> start"),
    "too many samples": (_edit("t_end = 10.0 ", "t_end = 10000.0 "), "run.t_end", "5,000,000 samples"),
    "too many samples, tiny dt": (_edit("dt = 0.001 ", "dt = 1e-300 "), "run.t_end", "5,000,000 samples"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_preset_is_rejected_with_file_and_key_path(case, tmp_path):
    text, key_path, allowed = MALFORMED[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PresetError) as info:
        load_preset(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert re.search(rf"(^|: ){re.escape(key_path)}:", message), message
    assert allowed in message, message


def test_preset_error_is_a_value_error():
    assert issubclass(PresetError, ValueError)


def test_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(BASE.replace("mass = 1.5 ", "mass = = 1.5 ", 1))
    with pytest.raises(PresetError, match=r"broken\.toml: not valid TOML: .*line \d+"):
        load_preset(path)


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(PresetError, match=r"unknown preset 'no_such_preset'.*octarm_interactive"):
        load_preset("no_such_preset")
    missing = tmp_path / "missing.toml"
    with pytest.raises(PresetError, match=re.escape(f"{missing}: no such preset file")):
        load_preset(missing)


def test_infinite_segment_end_is_allowed(tmp_path):
    path = tmp_path / "forever.toml"
    path.write_text(_edit("end = 5.0", "end = inf"))
    seg = load_preset(path).schedule.channels[2][0]
    assert seg.end == math.inf


def test_minimal_file_uses_defaults(tmp_path):
    path = tmp_path / "minimal.toml"
    path.write_text(
        'description = "minimal"\n'
        "[initial]\nq0 = [0.3, 0.3, 0.3, 0.1, 0.1, 0.1]\n"
        "[run]\nt_end = 1.0\ndt = 0.01\n"
    )
    p = load_preset(path)
    assert p.params == ArmParams()
    assert p.method == "rk4" and np.all(p.qd0 == 0.0)
    assert p.schedule == Schedule()
    assert len(p.tau_range) == 6 and min(p.tau_range) > 0
    assert p.name == "minimal" and p.source == str(path)


def test_default_slider_ranges_cover_the_schedule(tmp_path):
    path = tmp_path / "no_sliders.toml"
    path.write_text(BASE.split("[sliders]")[0])
    p = load_preset(path)
    assert p.tau_range[2] == pytest.approx(2e-4)  # twice the step on tau3
    assert p.tau_range[0] == p.tau_range[1] == p.tau_range[2]  # filled from its group
    assert min(p.tau_range[3:]) > 0


def test_schedule_is_built_from_segments(tmp_path):
    path = tmp_path / "inputs.toml"
    path.write_text(
        _edit(
            STEP,
            'tau3 = [{kind = "ramp", value = 0.0, end_value = 2.0, start = 1.0, end = 3.0}]\n'
            'tau6 = [{kind = "sine", amplitude = 0.5, frequency = 2.0, phase = 0.25}]',
        )
    )
    p = load_preset(path)
    assert p.schedule.channels[2] == (Segment("ramp", 0.0, 1.0, 3.0, end_value=2.0),)
    assert p.schedule.channels[5] == (Segment("sine", amplitude=0.5, frequency=2.0, phase=0.25),)
    assert p.schedule(2.0)[2] == pytest.approx(1.0)


def test_segment_kind_defaults_to_constant(tmp_path):
    path = tmp_path / "no_kind.toml"
    path.write_text(_edit(STEP, "tau3 = [{value = 1e-4, end = 5.0}]"))
    assert load_preset(path).schedule.channels[2] == (Segment("constant", 1e-4, end=5.0),)


@pytest.mark.parametrize(
    "old, new, key, cls",
    [
        ("radius = 0.03", 'radius = 0.03\ncolour = "red"', "params.colour", ArmParams),
        ("value = 1e-4,", "value = 1e-4, vaule = 2.0,", "inputs.tau3[0].vaule", Segment),
    ],
)
def test_unknown_key_lists_the_fields_of_the_dataclass(tmp_path, old, new, key, cls):
    path = tmp_path / "unknown.toml"
    path.write_text(_edit(old, new))
    keys = ", ".join(f.name for f in fields(cls))
    with pytest.raises(PresetError) as info:
        load_preset(path)
    assert str(info.value) == f"{path}: {key}: unknown key (allowed: keys {keys})"


@pytest.mark.parametrize(
    "old, new, key, cls, name",
    [
        ("mass = 1.5 ", "mass = -1.5 ", "params.mass", ArmParams, "mass"),
        ("end = 5.0", "end = -1.0", "inputs.tau3[0].end", Segment, "end"),
    ],
)
def test_allowed_values_are_the_field_annotation(tmp_path, old, new, key, cls, name):
    """The text after "allowed:" is the description in the dataclass field's msgspec Meta."""
    path = tmp_path / "bad.toml"
    path.write_text(_edit(old, new))
    (meta,) = get_type_hints(cls, include_extras=True)[name].__metadata__
    with pytest.raises(PresetError) as info:
        load_preset(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: ")
    assert message.endswith(f"(allowed: {meta.description})")


def test_overlap_is_reported_by_the_schedule_with_both_segments(tmp_path):
    path = tmp_path / "overlap.toml"
    path.write_text(
        _edit(STEP, "tau5 = [{start = 2.0, end = 3.0}, {start = 0.0, end = 1.0}, {start = 0.5, end = 0.7}]")
    )
    with pytest.raises(PresetError) as info:
        load_preset(path)
    assert str(info.value).startswith(
        f"{path}: inputs.tau5[2]: overlaps inputs.tau5[1]: [0.5, 0.7) s and [0.0, 1.0) s (allowed: "
    )


def test_source_tree_and_package_data_agree():
    """preset_dir() is the installed package data if present, else the source tree's static_presets/."""
    folder = preset_dir()
    assert folder.is_dir()
    assert folder.name == "static_presets"
    src = Path(__file__).resolve().parents[1] / "static_presets"
    if src.is_dir() and folder != src:  # an installed copy: same files
        assert sorted(p.name for p in folder.glob("*.toml")) == sorted(p.name for p in src.glob("*.toml"))


# --------------------------------------------------------------------------- limits


def _load_text(tmp_path, text):
    path = tmp_path / "limits.toml"
    path.write_text(text)
    return path, load_preset(path)


def test_max_magnitude_is_documented_and_is_1e6():
    from octarm_app.io import presets

    assert MAX_MAGNITUDE == 1e6
    assert "MAX_MAGNITUDE" in presets.__doc__ and "1e6" in presets.__doc__


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("tau_range = [0.001,", "tau_range = [1e308,", "sliders.tau_range[0]"),
        ("mass = 1.5 ", "mass = 1e308 ", "params.mass"),
        ("gravity = [0.0, 0.0]", "gravity = [1e308, 0.0]", "params.gravity[0]"),
        ("mass = 1.5 ", "mass = 1_000_000.000001 ", "params.mass"),
        ("q0 = [0.3, 0.3, 0.3, 0.1, 0.1, 0.1]", "q0 = [0.3, 0.3, 0.3, 0.1, 0.1, -1e7]", "initial.q0[5]"),
        ("mass = 1.5 ", "mass = " + "9" * 400 + " ", "params.mass"),
    ],
)
def test_numbers_above_max_magnitude_are_refused(tmp_path, old, new, key):
    path = tmp_path / "huge.toml"
    path.write_text(_edit(old, new))
    with pytest.raises(PresetError) as info:
        load_preset(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: ")
    assert "too large, numbers must have magnitude <= 1e+06" in message
    assert "(allowed: " in message and "\n" not in message


def test_numbers_at_max_magnitude_and_an_infinite_end_are_accepted(tmp_path):
    text = _edit("tau_range = [0.001,", f"tau_range = [{MAX_MAGNITUDE!r},")
    text = text.replace("end = 5.0", "end = inf", 1)
    text = text.replace("gravity = [0.0, 0.0]", f"gravity = [-{MAX_MAGNITUDE!r}, 1000000]", 1)
    _, p = _load_text(tmp_path, text)
    assert p.tau_range[0] == 1e6
    assert p.params.gravity == (-1e6, 1e6)
    assert p.schedule.channels[2][0].end == math.inf


def test_an_integer_too_long_for_python_is_a_preset_error(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(_edit("mass = 1.5 ", "mass = " + "9" * 5000 + " "))
    with pytest.raises(PresetError, match=r"long\.toml: not valid TOML: "):
        load_preset(path)


def test_max_samples_is_5_million_and_documented():
    module = sys.modules["octarm_app.sim.simulate"]  # the package rebinds the name to the function

    assert MAX_SAMPLES == 5_000_000
    for doc in (module.__doc__, simulate.__doc__):
        assert "MAX_SAMPLES" in doc and "5,000,000" in doc


def test_time_grid_refuses_more_than_max_samples_naming_t_end_dt_and_the_limit():
    dt = 0.5  # exact in binary: (n - 1) * dt is exact, no rounding near the limit
    grid = _time_grid((MAX_SAMPLES - 1) * dt, dt)
    assert grid.shape == (MAX_SAMPLES,) and grid[-1] == (MAX_SAMPLES - 1) * dt
    del grid
    with pytest.raises(ValueError) as info:
        _time_grid(MAX_SAMPLES * dt, dt)
    message = str(info.value)
    assert f"t_end = {MAX_SAMPLES * dt} s" in message and "dt = 0.5 s" in message
    assert f"{MAX_SAMPLES + 1:,} samples" in message and "MAX_SAMPLES = 5,000,000" in message
    for t_end, dt in ((1.0, 1e-320), (1e6, 1e-300)):  # t_end / dt overflows or is astronomically large
        with pytest.raises(ValueError, match="MAX_SAMPLES"):
            _time_grid(t_end, dt)


def test_simulate_refuses_a_grid_beyond_max_samples():
    p = load_preset("paper_step_extension")
    with pytest.raises(ValueError, match="MAX_SAMPLES = 5,000,000"):
        simulate(p.params, p.q0, t_end=10_000.0, dt=1e-3)


def test_preset_at_the_sample_limit_loads_and_one_more_is_refused(tmp_path):
    at_limit = _edit("t_end = 10.0 ", f"t_end = {(MAX_SAMPLES - 1) * 0.002!r} ").replace(
        "dt = 0.001 ", "dt = 0.002 ", 1
    )
    _, p = _load_text(tmp_path, at_limit)
    assert round(p.t_end / p.dt) + 1 == MAX_SAMPLES
    over = _edit("t_end = 10.0 ", f"t_end = {MAX_SAMPLES * 0.002!r} ").replace(
        "dt = 0.001 ", "dt = 0.002 ", 1
    )
    path = tmp_path / "over.toml"
    path.write_text(over)
    with pytest.raises(PresetError) as info:
        load_preset(path)
    message = str(info.value)
    assert message.startswith(f"{path}: run.t_end: ")
    assert f"gives {MAX_SAMPLES + 1:,} samples, more than MAX_SAMPLES = 5,000,000" in message
