"""End to end in real headless Chromium: upload a run's CSV, scrub to its end, the ghost arm is there.

Skipped like tests/test_browser.py without Chromium.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_browser import CHROMIUM, open_app
from test_browser import browser as browser  # the fixture: one Chromium per test

from octarm_app import load_preset, simulate_preset
from octarm_app.io.trajectory_csv import read_trajectory_csv, write_trajectory

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")

GHOST = "/runs/run1/backbone"


def test_uploaded_run_scrubbed_to_its_end_shows_its_last_pose(browser, running_app, tmp_path):
    csv = write_trajectory(
        simulate_preset(load_preset("control_tip_circle"), t_end=2.0), tmp_path / "run.csv"
    )
    last = {k: v[-1] for k, v in read_trajectory_csv(csv).items()}
    page = open_app(browser, running_app)
    page.get_by_text("Runs", exact=True).click()
    page.locator("input[type=file]").first.set_input_files(str(csv))
    page.wait_for_function(f"window.__viserSceneTree.getState()['{GHOST}'] !== undefined", timeout=30_000)
    row = page.locator("label", has_text="time [s]").first.locator(
        "xpath=ancestor::div[.//*[@role='slider']][1]"
    )
    box = row.locator("input:not([type='hidden'])").last
    deadline = time.monotonic() + 20
    tip = None
    while time.monotonic() < deadline:
        box.fill(f"{last['t']:g}")
        box.press("Enter")
        time.sleep(1.0)
        points = page.evaluate(f"window.__viserSceneTree.getState()['{GHOST}'].message.props.points")
        tip = np.asarray(points, dtype=float).reshape(-1, 3)[-1]
        if abs(tip[0] - last["tip_x"]) < 1e-6 and abs(tip[2] - last["tip_z"]) < 1e-6:
            break
    assert tip is not None
    assert tip[0] == pytest.approx(last["tip_x"], abs=1e-6) and tip[2] == pytest.approx(
        last["tip_z"], abs=1e-6
    )
    assert "live tip - run tip" in page.inner_text("body")


def test_a_rendered_recording_plays_in_viser_s_static_client(browser, tmp_path):
    """`octarm-app render`'s .viser file, served beside viser's own static client
    (``?playbackPath=``), plays the run to its last pose in a real browser."""
    import functools
    import http.server
    import shutil
    import threading
    from pathlib import Path

    import viser

    from octarm_app.app.recording import record_run
    from octarm_app.core.model import backbone

    run = simulate_preset(load_preset("straight_start"), t_end=1.5)
    site = tmp_path / "site"
    shutil.copytree(Path(viser.__file__).parent / "client" / "build", site)
    (site / "run.viser").write_bytes(record_run(run).serialize())
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(f"http://127.0.0.1:{httpd.server_address[1]}/?playbackPath=run.viser")
        page.wait_for_function(
            "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined", timeout=60_000
        )
        deadline = time.monotonic() + 30
        error = np.inf
        while time.monotonic() < deadline:
            points = page.evaluate("window.__viserSceneTree.getState()['/arm/backbone'].message.props.points")
            drawn = np.asarray(points, dtype=float).reshape(-1, 3)
            error = float(np.abs(drawn - backbone(run.q[-1], drawn.shape[0])).max())
            if error < 1e-6:
                break
            time.sleep(0.3)
        assert error < 1e-6, f"the played recording never reached the run's last pose (off by {error:.3g} m)"
    finally:
        httpd.shutdown()
