"""The arm's world as data (docs/world.md): its dataclasses, their checks, where `to_vector` puts each
value, their round trips (dict, JSON sidecar, preset file), and the sweep keys that reach it."""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from octarm_app import ArmParams, simulate_preset, write_trajectory
from octarm_app.core.limits import FieldError
from octarm_app.core.world import (
    MAX_CONTACT_STIFFNESS,
    MAX_FORCE,
    MAX_PAYLOAD,
    MIN_DISC_RADIUS,
    ContactModel,
    Disc,
    Obstacle,
    Plane,
    PointForce,
)
from octarm_app.io.presets import PresetError, load_preset, parse_preset, preset_from_raw
from octarm_app.io.run_csv import sidecar_params
from octarm_app.io.world_tables import world_document
from octarm_app.kernels import layout
from octarm_app.sweeps import load_sweep
from octarm_app.sweeps.keys import set_value
from octarm_app.sweeps.plan import Plan, fast_inputs

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

WORLD_PRESET = Path(__file__).resolve().parent / "world_preset.toml"
WORLD = ArmParams(
    payload=0.3,
    loads=(PointForce(at=(2, 0.5), force=(1.5, -2.0)), PointForce(force=(0.0, 3.0))),
    obstacles=(Plane(point=(0.0, -0.15), normal=(0.0, 2.0)), Disc(center=(0.55, 0.12), radius=0.04)),
    contact=ContactModel(stiffness=5e4, damping=0.1, friction=0.8, slip_velocity=0.02, points_per_section=8),
)


# --------------------------------------------------------------------------- dataclasses


def test_defaults_and_tip():
    assert PointForce() == PointForce(at=(3, 1.0), force=(0.0, 0.0))
    assert PointForce(at="tip").at == (3, 1.0)  # type: ignore[arg-type]
    assert ContactModel() == ContactModel(2.0e4, 0.3, 0.4, 0.01, 16)
    p = ArmParams()
    assert (p.payload, p.loads, p.obstacles, p.contact) == (0.0, (), (), ContactModel())


def test_plane_normal_is_stored_normalized_and_a_unit_normal_is_kept():
    assert Plane(point=(0, 0), normal=(3.0, 4.0)).normal == (0.6, 0.8)
    unit = (math.cos(0.3), math.sin(0.3))
    assert Plane(point=(0, 0), normal=unit).normal == unit  # re-reading a written file changes nothing


@pytest.mark.parametrize(
    "make, field, words",
    [
        (lambda: PointForce(at=(0, 0.5)), "at", "section 1..3"),
        (lambda: PointForce(at=(4, 0.5)), "at", "section 1..3"),
        (lambda: PointForce(at=(1.5, 0.5)), "at", "section 1..3"),
        (lambda: PointForce(at=(2, 1.5)), "at", "u in [0, 1]"),
        (lambda: PointForce(at=(2, -0.1)), "at", "u in [0, 1]"),
        (lambda: PointForce(at="middle"), "at", "'tip'"),  # type: ignore[arg-type]
        (lambda: PointForce(force=(MAX_FORCE * 1.01, 0.0)), "force", "[-1000, 1000] N"),
        (lambda: PointForce(force=(0.0, math.nan)), "force", "finite"),
        (lambda: PointForce(force=(1.0,)), "force", "2 entries"),  # type: ignore[arg-type]
        (lambda: Plane(point=(0, 0), normal=(0.0, 0.0)), "normal", "must not be (0, 0)"),
        (lambda: Plane(point=(0, 0)), "normal", "needs point and normal"),
        (lambda: Plane(point=(0, 0), normal=(0, 1), radius=0.1), "radius", "has no radius"),
        (lambda: Plane(point=(math.inf, 0), normal=(0, 1)), "point", "finite"),
        (lambda: Disc(center=(0, 0), radius=MIN_DISC_RADIUS / 2), "radius", ">= 0.01 m"),
        (lambda: Disc(center=(0, 0)), "radius", "needs center and radius"),
        (lambda: Disc(center=(0, 0), radius=0.1, normal=(0, 1)), "normal", "has no normal"),
        (lambda: Obstacle(kind="box"), "kind", "one of ('plane', 'disc')"),  # type: ignore[arg-type]
        (lambda: ContactModel(stiffness=0.0), "stiffness", "> 0 and <= 1e+06 N/m"),
        (lambda: ContactModel(stiffness=MAX_CONTACT_STIFFNESS * 2), "stiffness", "<= 1e+06 N/m"),
        (lambda: ContactModel(damping=-0.1), "damping", ">= 0"),
        (lambda: ContactModel(friction=2.5), "friction", "in [0, 2]"),
        (lambda: ContactModel(friction=-0.1), "friction", "in [0, 2]"),
        (lambda: ContactModel(slip_velocity=0.0), "slip_velocity", "> 0"),
        (lambda: ContactModel(points_per_section=1), "points_per_section", "whole number in [2, 64]"),
        (lambda: ContactModel(points_per_section=65), "points_per_section", "whole number in [2, 64]"),
        (lambda: ContactModel(points_per_section=2.5), "points_per_section", "whole number"),  # type: ignore[arg-type]
        (lambda: ContactModel(points_per_section=True), "points_per_section", "whole number"),
        (lambda: ArmParams(payload=-0.1), "payload", "[0, 100] kg"),
        (lambda: ArmParams(payload=MAX_PAYLOAD * 1.01), "payload", "[0, 100] kg"),
        (lambda: ArmParams(payload=math.nan), "payload", "finite"),
        (lambda: ArmParams(loads=(PointForce(),) * (layout.MAX_LOADS + 1)), "loads", "at most 4"),
        (lambda: ArmParams(obstacles=(Disc(center=(0, 0), radius=1),) * 9), "obstacles", "at most 8"),
        (lambda: ArmParams(loads=({"at": [5, 0.5]},)), "loads", "loads[0]: at must be"),
        (
            lambda: ArmParams(obstacles=({"kind": "disc", "center": [0, 0]},)),
            "obstacles",
            "obstacles[0]: a disc",
        ),
        (lambda: ArmParams(contact="soft"), "contact", "ContactModel"),
        (lambda: ArmParams(contact={"stiffnes": 1.0}), "contact", "stiffnes"),
    ],
)
def test_bad_values_raise_a_field_error_naming_the_field_and_range(make, field, words):
    with pytest.raises(FieldError) as info:
        make()
    assert info.value.field == field
    assert words in str(info.value)


def test_good_values_at_the_limits_are_accepted():
    PointForce(at=(1, 0.0), force=(-MAX_FORCE, MAX_FORCE))
    Disc(center=(0, 0), radius=MIN_DISC_RADIUS)
    ContactModel(stiffness=MAX_CONTACT_STIFFNESS, damping=0.0, friction=2.0, points_per_section=64)
    ContactModel(friction=0.0, points_per_section=2.0)  # type: ignore[arg-type]
    ArmParams(payload=MAX_PAYLOAD, loads=(PointForce(),) * layout.MAX_LOADS)


# --------------------------------------------------------------------------- the parameter vector


def test_default_params_pack_zeros_into_the_world_part():
    v = ArmParams().to_vector()
    assert v.shape == (layout.P_SIZE,)
    assert np.all(v[layout.P_PAYLOAD :] == 0.0)


def test_to_vector_puts_each_value_at_its_layout_offset():
    v = WORLD.to_vector()
    assert v[layout.P_PAYLOAD] == 0.3
    assert v[layout.P_N_LOADS] == 2
    row = lambda r: v[layout.P_LOADS + r * layout.LOAD_SIZE :][: layout.LOAD_SIZE]  # noqa: E731
    assert row(0).tolist() == [1.0, 0.5, 1.5, -2.0, 1.5, -2.0]  # section 0-based; in effect, constant
    assert row(1).tolist() == [2.0, 1.0, 0.0, 3.0, 0.0, 3.0]
    assert np.all(v[layout.P_LOADS + 2 * layout.LOAD_SIZE : layout.P_N_OBSTACLES] == 0.0)
    assert v[layout.P_N_OBSTACLES] == 2
    obs = lambda r: v[layout.P_OBSTACLES + r * layout.OBSTACLE_SIZE :][: layout.OBSTACLE_SIZE]  # noqa: E731
    assert obs(0).tolist() == [layout.OBSTACLE_PLANE, 0.0, -0.15, 0.0, 1.0]  # the unit normal
    assert obs(1).tolist() == [layout.OBSTACLE_DISC, 0.55, 0.12, 0.04, 0.0]
    assert np.all(v[layout.P_OBSTACLES + 2 * layout.OBSTACLE_SIZE : layout.P_CONTACT_STIFFNESS] == 0.0)
    assert v[layout.P_CONTACT_STIFFNESS] == 5e4
    assert v[layout.P_CONTACT_DAMPING] == 0.1
    assert v[layout.P_FRICTION] == 0.8
    assert v[layout.P_SLIP_VELOCITY] == 0.02
    assert v[layout.P_CONTACT_POINTS] == 8
    assert np.array_equal(v[: layout.P_PAYLOAD], ArmParams().to_vector()[: layout.P_PAYLOAD])


def test_loads_without_obstacles_leave_the_contact_slots_zero():
    v = ArmParams(loads=(PointForce(),), contact=ContactModel(stiffness=1e5)).to_vector()
    assert np.all(v[layout.P_CONTACT_STIFFNESS :] == 0.0)


# --------------------------------------------------------------------------- round trips


def test_dict_json_and_replace_round_trips():
    d = WORLD.to_dict()
    assert d["loads"][0] == {"at": [2, 0.5], "force": [1.5, -2.0]}
    assert d["obstacles"][1] == {"kind": "disc", "center": [0.55, 0.12], "radius": 0.04}
    assert ArmParams(**d) == WORLD
    assert ArmParams(**json.loads(json.dumps(d))) == WORLD
    again = WORLD.replace(mass=2.0)
    assert (again.loads, again.obstacles, again.contact) == (WORLD.loads, WORLD.obstacles, WORLD.contact)
    assert WORLD.replace(obstacles=[{"kind": "plane", "point": [0, 0], "normal": [1, 0]}]).obstacles == (
        Plane(point=(0.0, 0.0), normal=(1.0, 0.0)),
    )
    assert hash(ArmParams(**d)) == hash(WORLD)


def test_csv_sidecar_round_trips_the_world(tmp_path):
    preset = load_preset(WORLD_PRESET)
    traj = simulate_preset(preset)
    path = write_trajectory(traj, tmp_path / "world.csv")
    assert sidecar_params(path) == preset.params


def test_preset_file_decodes_into_the_world():
    p = load_preset(WORLD_PRESET).params
    assert p.payload == 0.3
    assert p.loads == (PointForce(at=(3, 1.0), force=(0.0, -2.0)), PointForce(at=(2, 0.5), force=(1.5, 0.25)))
    assert p.obstacles == (
        Plane(point=(0.0, -0.15), normal=(0.0, 1.0)),
        Disc(center=(0.55, 0.12), radius=0.04),
    )
    assert p.contact == ContactModel(stiffness=2.0e4, damping=0.3, friction=0.4)
    assert p.gravity == (0.0, -9.81)


def test_preset_file_to_preset_to_file(tmp_path):
    """world_document writes the world back; the file it makes reads back to the same params."""
    raw = tomllib.loads(WORLD_PRESET.read_text())
    for params in (load_preset(WORLD_PRESET).params, WORLD, ArmParams()):
        doc = {k: v for k, v in raw.items() if k not in ("params", "loads", "obstacles", "contact")}
        doc.update(world_document(params))
        path = tmp_path / "back.toml"
        path.write_text(tomli_w.dumps(doc))
        assert load_preset(path).params == params


def test_payloads_sum():
    text = WORLD_PRESET.read_text().replace("mass = 1.0 ", "mass = 1.0\npayload = 0.2 ")
    text += '\n[[loads]]\nkind = "payload"\nmass = 0.5\n'
    assert parse_preset(text, "x.toml", "x").params.payload == pytest.approx(1.0)


# --------------------------------------------------------------------------- preset errors

_AT = (
    '"tip" (the default) or [section, u]: section a whole number 1..3, u in [0, 1]; [2, 0.5] is mid-section 2'
)


RADIUS = "(allowed: a disc's radius, a number >= 0.01 [m])"
MASS = "(allowed: a payload's mass in [0, 100] [kg])"
BAD_WORLD = [  # (old, new, the message after the file's name)
    ("radius = 0.04", "radius = 0.001",
     f"obstacles[1].radius: expected a number >= 0.01, got 0.001 {RADIUS}"),
    ("radius = 0.04", "radius = 0.04\npoint = [1.0, 2.0]",
     "obstacles[1].point: a disc has no point (it has center and radius) "
     "(allowed: a plane's point, 2 numbers (x, z) [m])"),
    ('kind = "disc"', 'kind = "box"',
     "obstacles[1].kind: expected an allowed value, got 'box' "
     "(allowed: the obstacle's shape, one of 'disc' or 'plane')"),
    ("normal = [0.0, 1.0]", "normal = [0.0, 0.0]",
     "obstacles[0].normal: normal must not be (0, 0): it points towards the free side "
     "(allowed: a plane's normal towards the free side, 2 numbers, not both 0)"),
    ("center = [0.55, 0.12]", "center = [0.55]",
     "obstacles[1].center: expected an array of 2 numbers, got an array of 1 "
     "(allowed: a disc's centre, 2 numbers (x, z) [m])"),
    ("at = [2, 0.5]", "at = [4, 0.5]",
     f"loads[2].at[0]: expected a number >= 1 <= 3, got 4 (allowed: {_AT})"),
    ("at = [2, 0.5]", "at = [2, 1.5]",
     f"loads[2].at[1]: expected a number >= 0 <= 1, got 1.5 (allowed: {_AT})"),
    ("at = [2, 0.5]", 'at = "middle"',
     f"loads[2].at: expected an allowed value or an array of 2 values, got 'middle' (allowed: {_AT})"),
    ("force = [1.5, 0.25]", "force = [1500.0, 0.25]",
     "loads[2].force[0]: expected a number >= -1000 <= 1000, got 1500.0 "
     "(allowed: a force's [F_x, F_z], each in [-1000, 1000] [N], or its schedule "
     "{x = [segments], z = [segments]})"),
    ("mass = 0.3 ", "mass = -0.3 ", f"loads[0].mass: expected a number >= 0 <= 100, got -0.3 {MASS}"),
    ("mass = 0.3 ", "force = [1.0, 1.0] ", f"loads[0].mass: a payload entry needs mass {MASS}"),
    ("at = [2, 0.5]", "mass = 1.0", f"loads[2].mass: a force entry has no mass (it has at and force) {MASS}"),
    ('kind = "payload"', 'kind = "weight"',
     "loads[0].kind: expected an allowed value, got 'weight' "
     "(allowed: a tip point mass, or a force on the arm, one of 'force' or 'payload')"),
    ("friction = 0.4", "friction = 3.0",
     "contact.friction: expected a number >= 0 <= 2, got 3.0 (allowed: Coulomb mu, a number in [0, 2])"),
    ("friction = 0.4", "points_per_section = 2.5",
     "contact.points_per_section: expected a number >= 2 <= 64, got 2.5 "
     "(allowed: a whole number in [2, 64])"),
    ("friction = 0.4", "slip_velocity = 0.0",
     "contact.slip_velocity: expected a number > 0, got 0.0 "
     "(allowed: the friction's regularization v_s, a number > 0 [m/s])"),
    ("friction = 0.4", "colour = 1",
     "contact.colour: unknown key "
     "(allowed: keys stiffness, damping, friction, slip_velocity, points_per_section)"),
    ("[params]", "[params]\ncontact = {stiffness = 1.0}",
     "params.contact: contact is a top-level [contact] table of the file, not a key of [params]"),
    ("[params]", "[params]\npayload = 99.9",
     "loads: params.payload and the payload entries sum to 100.2 kg "
     "(allowed: a total tip payload in [0, 100] kg)"),
    ("[[obstacles]]", '[[obstacles]]\nkind = "disc"\ncenter = [1, 1]\nradius = 0.1\n' * 7 + "[[obstacles]]",
     "obstacles[8]: more than 8 obstacles (allowed: at most 8 obstacles)"),
    ("[[loads]]", '[[loads]]\nkind = "force"\nforce = [1, 1]\n' * 3 + "[[loads]]",
     "loads[5]: more than 4 force entries (allowed: at most 4 entries with kind = 'force')"),
]  # fmt: skip


@pytest.mark.parametrize("old, new, message", BAD_WORLD)
def test_a_bad_world_table_names_file_key_and_allowed_values(tmp_path, old, new, message):
    text = WORLD_PRESET.read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(PresetError) as info:
        load_preset(path)
    assert str(info.value) == f"{path}: {message}"


# --------------------------------------------------------------------------- sweeps

SWEEP = """
base = "{base}"
[sweep]
method = "random"
samples = 60
seed = 3
{axes}
"""


def _sweep(tmp_path, keys: dict[str, tuple[float, float]], text: str | None = None):
    base = tmp_path / "base.toml"
    base.write_text(text or WORLD_PRESET.read_text())
    axes = "".join(f'[[sweep.axis]]\nkey = "{k}"\nrange = [{a}, {b}]\n' for k, (a, b) in keys.items())
    path = tmp_path / "s.toml"
    path.write_text(SWEEP.format(base="base.toml", axes=axes))
    return load_sweep(path)


FAST_KEYS = {
    "loads[0].mass": (-0.1, 0.9),
    "loads[1].force[1]": (-5.0, 5.0),
    "loads[2].force[0]": (-1100.0, 900.0),
    "loads[2].at[1]": (0.0, 1.1),
    "obstacles[0].point[1]": (-0.3, 0.0),
    "obstacles[1].center[0]": (0.3, 0.6),
    "obstacles[1].radius": (0.001, 0.1),
    "contact.stiffness": (1e3, 1e5),
    "contact.friction": (0.0, 2.2),
}


def test_world_keys_take_the_fast_path_and_agree_with_the_preset_reader(tmp_path):
    """Random values (some invalid): the fast path refuses the runs the preset reader refuses, and
    writes the others' values where ArmParams.to_vector puts them."""
    spec = _sweep(tmp_path, FAST_KEYS)
    assert all(k.target.kind == "param" for k in spec.keys)
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "rk4", None)
    assert plan.fast
    _, pvecs, _, problems = fast_inputs(plan, np.asarray(spec.values))
    refused = 0
    for r in range(spec.n_runs):
        raw = copy.deepcopy(spec.base_raw)
        for key, value in zip(spec.keys, spec.values[r]):
            set_value(raw, key.path, float(value))
        try:
            preset = preset_from_raw(raw, "x", "x")
        except PresetError:
            assert problems[r] is not None, r
            refused += 1
            continue
        assert problems[r] is None, (r, problems[r])
        assert np.array_equal(pvecs[r], preset.params.to_vector()), r
    assert 0 < refused < spec.n_runs


def test_points_per_section_is_a_whole_number_on_the_fast_path(tmp_path):
    spec = _sweep(tmp_path, {"contact.points_per_section": (2, 64)})
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "rk4", None)
    _, pvecs, _, problems = fast_inputs(plan, np.array([[8.0], [2.5], [65.0]]))
    assert pvecs[0, layout.P_CONTACT_POINTS] == 8.0 and problems[0] is None
    assert "contact.points_per_section: expected a number >= 2 <= 64, got 2.5" in str(problems[1])
    assert "got 65.0" in str(problems[2])


def test_params_payload_is_fast_as_the_only_payload(tmp_path):
    without = "\n".join(WORLD_PRESET.read_text().split('\n[[loads]]\nkind = "payload"')[0:1]) + "\n"
    spec = _sweep(tmp_path, {"params.payload": (0.0, 2.0)}, without)
    assert spec.keys[0].target.slot == layout.P_PAYLOAD
    plan = Plan.build(spec.keys, spec.base, spec.base_raw, "rk4", None)
    _, pvecs, _, _ = fast_inputs(plan, np.asarray(spec.values))
    assert np.array_equal(pvecs[:, layout.P_PAYLOAD], spec.values[:, 0])


@pytest.mark.parametrize(
    "key",
    ["params.payload", "obstacles[0].normal[1]", "loads[2].at[0]"],  # a payload summed, normalized, 0-based
)
def test_world_keys_the_vector_does_not_hold_as_they_are_are_generic(tmp_path, key):
    spec = _sweep(tmp_path, {key: (0.5, 1.0)})
    assert spec.keys[0].target.kind == "generic"


def test_contact_keys_without_obstacles_are_generic(tmp_path):
    text = WORLD_PRESET.read_text()
    text = text[: text.index("[[obstacles]]")] + text[text.index("[contact]") :]
    spec = _sweep(tmp_path, {"contact.stiffness": (1e3, 1e5)}, text)
    assert spec.keys[0].target.kind == "generic"


def test_world_keys_in_params_are_refused(tmp_path):
    from octarm_app.sweeps.spec import SweepError

    with pytest.raises(SweepError, match=r"params.contact.stiffness: the world is not in \[params\]"):
        _sweep(tmp_path, {"params.contact.stiffness": (1e3, 1e5)})


def test_a_fit_with_given_params_writes_their_world_in_place_of_the_base_one():
    from octarm_app.fitting.unknowns import base_document, with_params

    preset, raw = base_document(str(WORLD_PRESET))
    for params in (WORLD, ArmParams()):
        fitted, doc = with_params(preset, raw, params)
        assert fitted.params == params
        assert "loads" not in doc.get("params", {})
