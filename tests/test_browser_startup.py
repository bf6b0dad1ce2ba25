"""The first seconds, in real headless Chromium: the page is whole before any kernel of the simulation
runs, its inputs wait for the engine, and the arm goes live where it was drawn.

The warm-up is held back on purpose (as a first start's compile would take long), so the test sees the
page in the state a user meets on a first start.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from octarm_app.app.headless import chromium_path, launch_options
from octarm_app.core.model import backbone
from octarm_app.io.presets import DEFAULT_PRESET, load_preset

CHROMIUM = chromium_path()

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")

FOLDERS = ("Run", "Control", "Inputs", "Arm", "Extensions", "Modes", "Data", "Runs", "Readouts", "Plots")
STARTING = "Starting the simulation"
# Sliders Mantine shows disabled (data-disabled on the slider's root, or aria-disabled).
DISABLED = (
    "Array.from(document.querySelectorAll(\"[role='slider']\"))"
    ".filter(s => s.closest('[data-disabled]') || s.getAttribute('aria-disabled') === 'true')"
)


@pytest.fixture
def held_app(monkeypatch, capsys):
    """`serve` whose warm-up waits for ``release``; yields (url getter, release event, ready event)."""
    from octarm_app.app import serve, startup

    release = threading.Event()
    real_warm_up = startup.eng.warm_up

    def held_warm_up(**kw):
        progress = kw.get("progress")
        if progress is not None:
            progress(0.25, "integrator: dp54_step")
        assert release.wait(120), "the test never released the warm-up"
        real_warm_up(**kw)

    monkeypatch.setattr(startup.eng, "warm_up", held_warm_up)
    stop = threading.Event()
    ready = threading.Event()
    thread = threading.Thread(
        target=serve, kwargs={"port": 0, "stop": stop, "on_ready": lambda url: ready.set()}
    )
    thread.start()

    def url() -> str:
        printed = ""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            printed += capsys.readouterr().out
            for line in printed.splitlines():
                if "open http://" in line:
                    return line.split("open ", 1)[1].split()[0]
            time.sleep(0.05)
        raise AssertionError("serve() printed no URL")

    yield url, release, ready
    release.set()
    stop.set()
    thread.join(60)
    assert not thread.is_alive(), "serve() did not return after stop"


def scene_backbone(page) -> np.ndarray | None:
    props = page.evaluate("window.__viserSceneTree?.getState()['/arm/backbone']?.message?.props ?? null")
    return None if props is None else np.asarray(props["points"], dtype=float).reshape(-1, 3)


def test_the_page_is_whole_before_the_kernels_and_goes_live_where_it_was_drawn(held_app):
    url, release, ready = held_app
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(**launch_options())
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url())
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
            loaded = time.monotonic()
            page.wait_for_function(
                "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined", timeout=10_000
            )
            page.wait_for_function(
                "document.body.innerText.includes('Starting the simulation')", timeout=10_000
            )
            drawn = time.monotonic() - loaded
            text = page.inner_text("body")
            for folder in FOLDERS:
                assert folder in text, f"folder {folder!r} missing while starting"
            assert "compiling integrator" in text  # what is being compiled, from the warm-up's progress
            assert drawn < 5.0, f"the arm and the folders took {drawn:.1f} s after the page loaded"
            arm = load_preset(DEFAULT_PRESET)
            points = scene_backbone(page)
            assert points is not None
            np.testing.assert_allclose(points, backbone(arm.q0, len(points)), atol=1e-6)
            sliders = page.locator("[role='slider']")
            assert sliders.count() > 6
            # Every slider is disabled until the engine is live (Mantine marks it data-disabled).
            disabled = page.evaluate(DISABLED + ".length")
            assert disabled == sliders.count(), f"{disabled} of {sliders.count()} sliders disabled"
            assert not ready.is_set()

            release.set()
            assert ready.wait(120), "the arm never went live"
            page.wait_for_function(
                "!document.body.innerText.includes('Starting the simulation')", timeout=30_000
            )
            page.wait_for_function(
                f"{DISABLED}.length < document.querySelectorAll(\"[role='slider']\").length", timeout=30_000
            )
            live = scene_backbone(page)
            assert live is not None and np.all(np.isfinite(live))
        finally:
            browser.close()
