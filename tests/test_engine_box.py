"""Every setting the GUI offers simulates: the corners of the declared input box, for every preset.

For each shipped preset the app offers, and each corner of mass x radius x
stiffness x damping x torques (all six at +max, all at -max) of the box
declared in `octarm_app.live.inputs`, with gravity at a corner too, the world's
inputs at a corner with them (payload with the mass; contact stiffness, damping
and friction with the arm's stiffness, damping and radius) and a floor just
below the base, and a pull at its largest stiffness on the tip toward a far
anchor (its force at the cap) in half of the runs, the engine
integrates up to `SIM_SECONDS` of simulated time, or `WALL_SECONDS` of wall
time where a corner is so stiff that it runs slower than that. The only stop
allowed is the physical one, a section reaching its minimum length; a
numerical failure (non-finite state, a mass matrix that is not positive
definite, a collapsed step) fails the test. The engine is driven directly,
without its thread, through the same `Step` command the GUI posts.
"""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np
import pytest

from octarm_app.app.server import app_presets
from octarm_app.core.world import Plane
from octarm_app.io.presets import load_preset
from octarm_app.live import engine as eng
from octarm_app.live import inputs, world_inputs

SIM_SECONDS = 2.0  # [s] simulated per corner
WALL_SECONDS = 2.0  # [s] of wall time at most per corner
CORNERS = list(itertools.product(("min", "max"), repeat=4))
FLOOR = Plane(point=(0.0, -0.1), normal=(0.0, 1.0))  # the arm falls onto it under the corners' gravity


def _corner_params(preset, mass, radius, stiffness, damping):
    pick = {"min": lambda spec: spec.min, "max": lambda spec: spec.max}
    return preset.params.replace(
        mass=pick[mass](inputs.MASS),
        radius=pick[radius](inputs.RADIUS),
        stiffness=tuple(pick[stiffness](s) for s in inputs.STIFFNESS),
        damping=tuple(pick[damping](s) for s in inputs.DAMPING),
        gravity=tuple(s.max if i == 0 else s.min for i, s in enumerate(inputs.GRAVITY)),
        payload=pick[mass](world_inputs.PAYLOAD),
        contact={
            "stiffness": pick[stiffness](world_inputs.CONTACT_STIFFNESS),
            "damping": pick[damping](world_inputs.CONTACT_DAMPING),
            "friction": pick[radius](world_inputs.CONTACT_FRICTION),
        },
        obstacles=(FLOOR,),
    )


@pytest.fixture(scope="module")
def presets():
    eng.warm_up()
    return app_presets(load_preset("octarm_interactive"))


def test_every_shipped_preset_fits_the_app(presets):
    from octarm_app.io.presets import preset_names

    assert sorted(presets) == preset_names()


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    ["octarm_interactive", "paper_bend_extend", "paper_step_extension", "straight_start", "vertical_gravity"],
)
def test_box_corners_have_no_numerical_failure(presets, name):
    preset = presets[name]
    rows = []
    for corner in CORNERS:
        params = _corner_params(preset, *corner)
        for sign in (1.0, -1.0):
            engine = eng.SimEngine(dataclasses.replace(preset, params=params), recorder_capacity=1000)
            engine._apply(eng.SetInputSource("sliders"))
            tau = tuple(sign * spec.max for spec in engine.snapshot().tau_inputs)
            engine._apply(eng.SetTauVector(tau))
            if sign < 0:  # a pull at its stiffest toward a far anchor: its force at the cap
                engine._apply(eng.SetPullStiffness(world_inputs.PULL_STIFFNESS.max))
                engine._apply(eng.StartPull(2, 1.0, inputs.TARGET_X.max, inputs.TARGET_Z.max))
            started = time.monotonic()
            while time.monotonic() - started < WALL_SECONDS:
                snap = engine.snapshot()
                if snap.failure is not None or snap.t >= SIM_SECONDS - 1e-9:
                    break
                engine._apply(eng.Step(0.05))
            snap = engine.snapshot()
            rows.append((corner, sign, snap.t, snap.failure))
            if snap.failure is not None:
                assert "minimum length" in snap.failure, f"{name} {corner} tau {sign:+}: {snap.failure}"
                assert np.min(snap.q[:3]) > params.min_length  # the last valid state is kept
            assert np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.qd))
    slow = [(c, s, t) for c, s, t, f in rows if f is None and t < SIM_SECONDS - 1e-9]
    print(
        f"\n{name}: {len(rows)} corners, {sum(f is not None for *_, f in rows)} physical stops, "
        f"{len(slow)} slower than {SIM_SECONDS / WALL_SECONDS:g}x real time: {slow}"
    )


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["joint_pd", "tip_impedance"])
def test_box_corners_under_a_controller_have_no_numerical_failure(presets, mode):
    """The same corners with a controller driving the default arm to a target (its torques at most the
    sliders'): the closed loop at the box's corners may be slow or stop physically, never fail."""
    preset = presets["octarm_interactive"]
    rows = []
    for corner in CORNERS:
        params = _corner_params(preset, *corner)
        engine = eng.SimEngine(dataclasses.replace(preset, params=params), recorder_capacity=1000)
        engine._apply(eng.SetControlMode(mode))
        engine._apply(eng.SetTarget(0.7, 0.3))
        started = time.monotonic()
        while time.monotonic() - started < WALL_SECONDS / 2:
            snap = engine.snapshot()
            if snap.failure is not None or snap.t >= SIM_SECONDS / 2 - 1e-9:
                break
            engine._apply(eng.Step(0.05))
        snap = engine.snapshot()
        rows.append((corner, snap.t, snap.failure))
        if snap.failure is not None:
            assert "minimum length" in snap.failure, f"{mode} {corner}: {snap.failure}"
        assert np.all(np.isfinite(snap.q)) and np.all(np.isfinite(snap.qd))
        assert np.all(np.abs(snap.tau) <= np.asarray(preset.tau_range) * (1 + 1e-12))
    stops = [(c, t) for c, t, f in rows if f is not None]
    print(f"\n{mode}: {len(rows)} corners, {len(stops)} physical stops: {stops}")
