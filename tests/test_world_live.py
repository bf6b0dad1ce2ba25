"""The world in the live engine: declared world inputs, the pull commands, contact summaries, placements.

Commands check themselves (a bad value is refused naming the field and its
range); the engine applies them to its parameters and parameter vector; the
snapshot carries what the contact and the pull do (computed by the engine,
drawn by the app: tests/test_browser_world.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from octarm_app.core.world import Disc, Plane
from octarm_app.io.presets import load_preset
from octarm_app.kernels import layout
from octarm_app.live import engine as eng
from octarm_app.live import inputs
from octarm_app.live.world import clear_obstacle, moved_obstacle, nearest_point, world_readout
from octarm_app.live.world_inputs import PULL_MAX_FORCE, check_world_fits


@pytest.fixture(scope="module")
def warm():
    eng.warm_up()


def _engine(name: str = "octarm_interactive") -> eng.SimEngine:
    return eng.SimEngine(load_preset(name), recorder_capacity=2000)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"payload": 1.5}, ("payload", "[0, 1] kg")),
        ({"payload": math.nan}, ("payload", "finite")),
        ({"contact": {"stiffness": 1e6}}, ("contact.stiffness", "[1000, 50000] N/m")),
        ({"contact": {"damping": -1.0}}, ("damping",)),
        ({"contact": {"friction": 1.5}}, ("contact.friction", "[0, 1]")),
        ({"contact": "hard"}, ("contact",)),
        ({"obstacles": (Disc(center=(3.0, 0.0), radius=0.05),)}, ("obstacles[0].center", "[-2, 2] m")),
        ({"obstacles": (Disc(center=(0.5, 0.0), radius=0.9),)}, ("obstacles[0].radius", "[0.01, 0.5] m")),
        ({"obstacles": ({"kind": "plane", "point": (0.0, math.inf), "normal": (0, 1)},)}, ("obstacles[0]",)),
        ({"obstacles": ({"kind": "cube"},)}, ("obstacles[0]", "kind")),
        ({"obstacles": (Disc(center=(0.5, 0.0), radius=0.05),) * 9}, ("at most 8",)),
        ({"obstacles": "floor"}, ("obstacles",)),
    ],
)
def test_bad_world_changes_are_refused_with_the_field_and_range(changes, words):
    with pytest.raises(inputs.InvalidCommandError) as info:
        eng.UpdateParams(changes)
    for word in words:
        assert word in str(info.value), str(info.value)


@pytest.mark.parametrize(
    ("build", "words"),
    [
        (lambda: eng.StartPull(3, 0.5, 0.5, 0.0), ("section", "0..2")),
        (lambda: eng.StartPull(True, 0.5, 0.5, 0.0), ("section",)),
        (lambda: eng.StartPull(1, 1.5, 0.5, 0.0), ("u", "[0, 1]")),
        (lambda: eng.StartPull(1, math.nan, 0.5, 0.0), ("u",)),
        (lambda: eng.StartPull(1, 0.5, math.inf, 0.0), ("target_x",)),
        (lambda: eng.StartPull(1, 0.5, 0.5, 6.0), ("target_z", "[-5, 5] m")),
        (lambda: eng.MovePull(-9.0, 0.0), ("target_x", "[-5, 5] m")),
        (lambda: eng.MovePull(0.0, "1"), ("target_z", "number")),
        (lambda: eng.SetPullStiffness(500.0), ("pull_stiffness", "[1, 200] N/m")),
        (lambda: eng.SetPullStiffness(math.nan), ("pull_stiffness",)),
    ],
)
def test_bad_pull_commands_are_refused_with_the_field_and_range(build, words):
    with pytest.raises(inputs.InvalidCommandError) as info:
        build()
    for word in words:
        assert word in str(info.value), str(info.value)


def test_world_inputs_are_declared_and_described():
    keys = {d["key"] for d in inputs.describe(())}
    assert {"payload", "contact.stiffness", "contact.damping", "contact.friction", "pull_stiffness"} <= keys
    assert inputs.PARAM_INPUTS["payload"].max == 1.0


def test_shipped_world_presets_fit_the_app():
    for name in ("world_payload_lift", "world_floor_rest", "world_disc_push", "world_tip_force_ramp"):
        preset = load_preset(name)
        inputs.check_preset_fits(preset)
        check_world_fits(preset.params)


def test_preset_with_a_world_outside_the_folder_is_refused():
    import dataclasses

    preset = load_preset("world_floor_rest")
    far = dataclasses.replace(preset, params=preset.params.replace(contact={"stiffness": 2e5}))
    with pytest.raises(inputs.InvalidCommandError, match=r"contact\.stiffness"):
        inputs.check_preset_fits(far)


def test_world_changes_apply_and_events_are_plain_data(warm):
    engine = _engine()
    engine._apply(eng.UpdateParams({"payload": 0.25, "contact": {"stiffness": 1e4, "friction": 0.2}}))
    floor = Plane(point=(0.0, -0.2), normal=(0.0, 1.0))
    engine._apply(eng.UpdateParams({"obstacles": (floor,)}))
    snap = engine.snapshot()
    assert snap.params.payload == 0.25 and snap.params.obstacles == (floor,)
    assert snap.params.contact.stiffness == 1e4 and snap.params.contact.friction == 0.2
    assert snap.world.contact.shape == (1, layout.CONTACT_SUMMARY_SIZE)
    json.dumps(list(engine._state.events))  # the sidecar's events stay JSON


def test_a_disc_in_the_arms_way_pushes_and_is_summarised(warm):
    engine = _engine()
    disc = Disc(center=(0.6, 0.06), radius=0.05)  # overlaps the straight arm's tube (radius 0.03)
    engine._apply(eng.UpdateParams({"obstacles": (disc,)}))
    snap = engine.snapshot()
    row = snap.world.contact[0]
    assert row[2] > 0 and row[1] < 0.0, row  # points in contact, pushed down (away from the disc)
    centre = snap.world.centre(0)
    assert centre is not None and abs(centre[0] - 0.6) < 0.05 and abs(centre[1]) < 0.01
    engine._apply(eng.Step(1.0))
    snap = engine.snapshot()
    assert snap.failure is None and np.all(np.isfinite(snap.q))


def test_a_pull_moves_the_tip_toward_the_anchor_and_its_force_is_capped(warm):
    engine = _engine()
    engine._apply(eng.SetPullStiffness(30.0))
    engine._apply(eng.StartPull(2, 1.0, 0.6, 0.4))
    snap = engine.snapshot()
    pull = snap.world.pull
    assert pull is not None and pull.anchor == (0.6, 0.4)
    assert np.allclose(pull.force, 30.0 * (np.array(pull.anchor) - pull.point))  # 15 N: below the cap
    assert engine._state.pvec[layout.P_PULL] == 1.0
    before = math.dist(pull.point, pull.anchor)
    engine._apply(eng.Step(1.0))
    after = engine.snapshot().world.pull
    assert after is not None and math.dist(after.point, after.anchor) < 0.5 * before
    engine._apply(eng.MovePull(5.0, 5.0))  # far away: the spring would pull ~ 700 N
    assert engine.snapshot().world.pull.magnitude == pytest.approx(PULL_MAX_FORCE)  # type: ignore[union-attr]
    engine._apply(eng.Step(0.5))
    assert engine.snapshot().failure is None
    engine._apply(eng.UpdateParams({"mass": 2.0}))  # a new parameter vector keeps the pull
    assert engine._state.pvec[layout.P_PULL] == 1.0
    engine._apply(eng.EndPull())
    assert engine.snapshot().world.pull is None and engine._state.pvec[layout.P_PULL] == 0.0
    engine._apply(eng.StartPull(0, 0.5, 0.1, 0.1))
    engine._apply(eng.Reset())  # a reset lets go
    assert engine.snapshot().world.pull is None
    events = [e["event"] for e in engine._state.events]
    assert events == [], events  # the reset started a new recording


def test_moving_without_a_pull_is_a_notice(warm):
    engine = _engine()
    seq = engine.post(eng.MovePull(0.5, 0.5))
    engine._drain(0.0)
    snap = engine.snapshot()
    assert snap.notice_command == seq and "no pull" in (snap.notice or "")


def test_nearest_point_finds_the_material_point():
    q = np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0])
    section, u, distance, point = nearest_point(q, 0.45, 0.02)
    assert section == 1 and u == pytest.approx(0.5, abs=0.01) and distance == pytest.approx(0.02, abs=1e-3)
    assert point[1] == pytest.approx(0.0)
    assert nearest_point(q, 2.0, 0.0)[:2] == (2, 1.0)


@pytest.mark.parametrize("name", ["octarm_interactive", "world_floor_rest", "vertical_gravity"])
def test_new_obstacles_are_placed_clear_of_the_arm(warm, name):
    preset = load_preset(name)
    q = np.asarray(preset.q0, dtype=float)
    for kind in ("floor", "wall", "disc"):
        obstacle = clear_obstacle(kind, q, preset.params)
        params = preset.params.replace(obstacles=(obstacle,))
        readout = world_readout(np.concatenate([q, np.zeros(6)]), params.to_vector(), None)
        assert readout.contact[0, 2] == 0, (kind, obstacle)
        inputs.check_params({"obstacles": (obstacle,)})
    with pytest.raises(ValueError):
        clear_obstacle("cube", q, preset.params)


def test_moved_obstacles_keep_their_shape():
    plane = Plane(point=(0.0, -0.2), normal=(0.0, 1.0))
    assert moved_obstacle(plane, 0.3, -0.1) == Plane(point=(0.3, -0.1), normal=(0.0, 1.0))
    disc = Disc(center=(0.5, 0.2), radius=0.04)
    assert moved_obstacle(disc, 0.1, 0.0) == Disc(center=(0.1, 0.0), radius=0.04)


def test_readouts_show_each_obstacles_contact_and_the_pull(warm):
    from octarm_app.app.readouts import format_readouts

    engine = _engine()
    floor = Plane(point=(0.0, -0.5), normal=(0.0, 1.0))
    disc = Disc(center=(0.6, 0.06), radius=0.05)
    engine._apply(eng.UpdateParams({"obstacles": (floor, disc)}))
    engine._apply(eng.StartPull(1, 0.5, 0.45, 0.3))
    text = format_readouts(engine.snapshot())
    contact = next(line for line in text.splitlines() if "| contact |" in line)
    assert "1 floor/wall: free" in contact and "2 disc: " in contact and " pts" in contact, contact
    assert "1 cm/N" in contact
    pull = next(line for line in text.splitlines() if "| pull |" in line)
    assert "section 2 u = 0.50 to (+0.450, +0.300) m" in pull and "50 N/m" in pull, pull
