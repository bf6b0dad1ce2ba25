""" "Fit parameters" in the Runs folder (`app.fit_panel.FitPanel`) on a real viser server, its callbacks fed
events directly: a loaded run fitted in the background, its result shown, applied to the live arm, and
the refusals (no run, a fit already running, a value outside the sliders, nothing fitted yet)."""

from __future__ import annotations

import time
from dataclasses import replace
from types import SimpleNamespace

import pytest
from panels import Client, runs_panel

from octarm_app import load_preset, simulate_preset
from octarm_app.app.runs import RunsPanel
from octarm_app.io.trajectory_csv import csv_bytes
from octarm_app.live import engine as eng

TRUE_MASS = 1.3  # [kg] the loaded run's; the live arm (octarm_interactive) starts at 1.5 kg


@pytest.fixture
def panel():
    yield from runs_panel()


@pytest.fixture(scope="module")
def run_csv():
    """2 s of the app's default arm with a 1.3 kg mass, from rest under its constant inputs."""
    preset = load_preset("octarm_interactive")
    preset = replace(preset, params=preset.params.replace(mass=TRUE_MASS))
    return csv_bytes(simulate_preset(preset, t_end=2.0, dt=0.005, method="adaptive"))


def click(handler, client=None):
    client = client or Client()
    handler(SimpleNamespace(client=client))
    return client


def load(p: RunsPanel, data: bytes) -> None:
    p._on_upload(
        SimpleNamespace(
            client=Client(), target=SimpleNamespace(value=SimpleNamespace(name="m.csv", content=data))
        )
    )


def wait(fitting, seconds: float = 300.0) -> None:
    end = time.monotonic() + seconds
    while fitting.running() and time.monotonic() < end:
        time.sleep(0.05)
    assert not fitting.running(), "the fit did not finish"


def test_a_loaded_run_is_fitted_shown_and_applied(panel, run_csv):
    p, engine, applied = panel
    fitting = p.fitting
    assert "load a run" in click(fitting._on_start).notes[0][1]
    assert "no fitted parameters yet" in click(fitting._on_apply).notes[0][1]
    load(p, run_csv)
    fitting.choice.value = "mass"
    client = click(fitting._on_start)
    assert client.notes == []
    assert "a fit is running" in click(fitting._on_start).notes[0][1] or not fitting.running()
    wait(fitting)
    result = fitting.result
    assert result is not None and result.converged
    assert result.value("params.mass") == pytest.approx(TRUE_MASS, rel=1e-6)  # noise-free data
    p.update(engine.snapshot())
    assert "params.mass [kg]" in fitting.status.content and "converged" in fitting.status.content
    assert engine.snapshot().params.mass == 1.5
    click(fitting._on_apply)
    assert isinstance(applied[-1], eng.UpdateParams)
    assert engine.snapshot().params.mass == pytest.approx(TRUE_MASS, rel=1e-6)


def test_a_value_outside_the_sliders_is_not_applied(panel):
    p, engine, applied = panel
    outside = SimpleNamespace(
        keys=("params.mass",), preset=SimpleNamespace(params=SimpleNamespace(mass=50.0))
    )
    p.fitting.result = outside  # a fit that found 50 kg (the mass slider ends at 10 kg)
    client = click(p.fitting._on_apply)
    assert applied == [] and "outside the app's sliders" in client.notes[0][1]
    assert engine.snapshot().params.mass == 1.5


def test_stop_ends_a_running_fit_with_its_best_values(panel, run_csv):
    p, _, _ = panel
    load(p, run_csv)
    p.fitting.choice.value = "all three"
    click(p.fitting._on_start)
    deadline = time.monotonic() + 300.0
    while "evaluation" not in p.fitting._status and time.monotonic() < deadline:
        time.sleep(0.05)
    click(p.fitting._on_stop)
    wait(p.fitting)
    assert p.fitting.result is not None and p.fitting.result.interrupted
    assert "stopped" in p.fitting._status
    assert "no fit is running" in click(p.fitting._on_stop).notes[0][1]
