"""End to end in real headless Chromium: choose a controller, drag the target, the tip follows.

The drag is a real mouse drag on viser's transform gizmo (its x-z plane
handle, found in a screenshot by its colour), so the whole path is
exercised: three.js gizmo -> websocket -> pose filter -> callback -> engine ->
controller -> scene. Skipped like tests/test_browser.py without Chromium.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from test_browser import CHROMIUM, backbone_points, open_app
from test_browser import browser as browser  # the fixture: one Chromium per test

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")

PLANE_HANDLE_RGB = np.array([120, 216, 155])  # three.js TransformControls' x-z plane handle (y axis colour)
TARGET_TEXT = re.compile(r"target \(([+-][0-9.]+), ([+-][0-9.]+)\) m")


def shown_target(page) -> tuple[float, float] | None:
    match = TARGET_TEXT.search(page.inner_text("body"))
    return (float(match[1]), float(match[2])) if match else None


def plane_handle_centre(page, path) -> tuple[float, float]:
    from PIL import Image  # viser depends on imageio, which brings pillow

    page.screenshot(path=str(path))
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    hit = np.abs(img - PLANE_HANDLE_RGB).sum(axis=-1) < 30
    assert hit.sum() > 50, f"the gizmo's plane handle is not on screen ({hit.sum()} pixels of its colour)"
    ys, xs = np.nonzero(hit)
    return float(xs.mean()), float(ys.mean())


GIZMO_SHOWN = "window.__viserSceneTree.getState()['/control/target']?.visibility === true"


def choose_controller(page, option: str, timeout: float = 60.0) -> None:
    """Wait for the target gizmo a chosen control law shows, choosing ``option`` in the mode dropdown
    again while it does not: a click on an option while the dropdown re-renders can be lost."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            page.wait_for_function(GIZMO_SHOWN, timeout=5_000)
            return
        except sync_api.TimeoutError:
            if time.monotonic() > deadline:
                raise
        page.get_by_role("combobox", name="mode", exact=True).click()
        page.get_by_role("option", name=option).click()


def drag_target(page, tmp_path, steps: int) -> tuple[tuple[float, float], tuple[float, float] | None]:
    """Drag the shown target gizmo by its plane handle, up and to the left on screen (toward -x and +z),
    in ``steps`` mouse moves; returns the target shown before and the one the engine settled on."""
    page.wait_for_function(GIZMO_SHOWN, timeout=30_000)
    deadline = time.monotonic() + 10
    while shown_target(page) is None and time.monotonic() < deadline:
        time.sleep(0.2)
    start = shown_target(page)
    assert start is not None, "the Control folder shows no target"
    for note in page.locator("button[aria-label='Close']").all():  # the "software WebGL" notice
        note.click()
    time.sleep(1.0)
    x, y = plane_handle_centre(page, tmp_path / "before.png")
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, steps + 1):  # up and to the left on screen: toward -x and +z
        page.mouse.move(x - 6 * i, y - 4 * i)
        time.sleep(0.05)
    page.mouse.up()

    # The target the engine settled on: the status line shows it once it stops changing.
    deadline = time.monotonic() + 15
    target, previous = shown_target(page), None
    while (target is None or target != previous) and time.monotonic() < deadline:
        time.sleep(0.8)
        previous, target = target, shown_target(page)
    return start, target


def test_dragging_the_target_moves_the_tip(browser, running_app, tmp_path):
    page = open_app(browser, running_app)
    # On a first start the app compiles the controllers after the arm is live (a notice refuses a
    # law chosen meanwhile): wait for the Control folder to say they are ready.
    page.wait_for_function("!document.body.innerText.includes('Compiling the controllers')", timeout=180_000)
    page.get_by_role("combobox", name="mode", exact=True).click()
    page.get_by_role("option", name="tip impedance").click()
    choose_controller(page, "tip impedance")
    start, target = drag_target(page, tmp_path, steps=20)
    assert target is not None and np.hypot(target[0] - start[0], target[1] - start[1]) >= 0.05, (
        f"the drag did not move the target: {start} -> {target}"
    )
    assert target[0] < start[0] and target[1] > start[1], "the target moved the way the mouse did"

    path_spread = 0.0
    deadline = time.monotonic() + 15
    error = np.inf
    while time.monotonic() < deadline:
        tip = backbone_points(page)[-1]
        error = float(np.hypot(tip[0] - target[0], tip[2] - target[1]))
        path = page.evaluate("window.__viserSceneTree.getState()['/control/tip_path'].message.props.points")
        pts = np.asarray(path, dtype=float).reshape(-1, 3)
        path_spread = max(path_spread, float(np.ptp(pts[:, 0]) + np.ptp(pts[:, 2])))
        if error < 1e-3 and path_spread > 0.01:
            break
        time.sleep(0.3)
    assert error < 1e-3, f"the browser's tip is {1e3 * error:.1f} mm from the target {target}"
    assert path_spread > 0.01, "the tip's path was not drawn"
    page.get_by_role("combobox", name="mode", exact=True).click()
    page.get_by_role("option", name="manual (torque sliders)").click()
