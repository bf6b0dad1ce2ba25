"""End to end in real headless Chromium: click the arm, drag the pull's handle, the tip follows; release
(held: with the World folder's button; not held: by letting go of the handle).

The click is a real mouse click on the arm's last section (found in a
screenshot by its colour), so the whole path is exercised: three.js raycast
-> viser's click message -> the app's ray check -> the engine's nearest
material point -> `StartPull` -> the handle in the scene; then a real drag of
the handle's x-z plane square (as tests/test_browser_control.py drags the
target) -> pose filter -> `MovePull` -> the spring pulls the arm. Skipped
like tests/test_browser.py without Chromium.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_browser import CHROMIUM, backbone_points, open_app
from test_browser import browser as browser  # the fixture: one Chromium per test
from test_browser_control import plane_handle_centre

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")

SECTION2_RGB = np.array([42, 157, 143])  # scene.SECTION_COLORS (lit: matched loosely)
SECTION3_RGB = np.array([38, 70, 83])
PANEL_LEFT = 0.75  # the GUI panel covers the right quarter of the page


def _pixels(page, path, rgb, tolerance=60) -> tuple[np.ndarray, np.ndarray]:
    from PIL import Image  # viser depends on imageio, which brings pillow

    page.screenshot(path=str(path))
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    hit = np.abs(img - rgb).sum(axis=-1) < tolerance
    hit[:, int(PANEL_LEFT * img.shape[1]) :] = False
    ys, xs = np.nonzero(hit)
    return xs, ys


def near_tip(page, path) -> tuple[float, float]:
    """A screen point on the last section, near the tip: right of section 2, at its height."""
    xs2, ys2 = _pixels(page, path, SECTION2_RGB)
    assert xs2.size > 100, f"section 2 is not on screen ({xs2.size} pixels of its colour)"
    xs, ys = _pixels(page, path, SECTION3_RGB)
    keep = (xs > xs2.max()) & (np.abs(ys - ys2.mean()) < 200)
    xs, ys = xs[keep], ys[keep]
    assert xs.size > 100, f"section 3 is not on screen ({xs.size} pixels of its colour)"
    x = float(np.quantile(xs, 0.85))
    column = ys[np.abs(xs - x) < 3]
    return x, float(np.median(column))


def scene_props(page, name: str):
    return page.evaluate(f"window.__viserSceneTree.getState()['{name}']")


def grab(page, path, tries: int = 3) -> None:
    """Click the arm near its tip until the pull's handle shows: the arm still moves a little under the
    default inputs, so a click aimed from one screenshot can miss the tube by the time it lands."""
    shown = "window.__viserSceneTree.getState()['/world/pull']?.visibility === true"
    for attempt in range(tries):
        page.mouse.click(*near_tip(page, path))
        try:
            page.wait_for_function(shown, timeout=8_000)
            return
        except sync_api.TimeoutError:
            if attempt == tries - 1:
                raise


def test_clicking_the_arm_and_dragging_the_handle_pulls_the_tip(browser, running_app, tmp_path):
    page = open_app(browser, running_app)
    for note in page.locator("button[aria-label='Close']").all():  # the "software WebGL" notice
        note.click()
    world = page.get_by_text("World", exact=True)
    world.click()
    page.get_by_label("hold pull on release").check()  # the pull stays after the drag: check it, then end it
    world.click()  # folded again: the open folder would cover part of the scene the drag needs
    time.sleep(2.0)  # the arm settles under the default inputs
    tip_before = backbone_points(page)[-1]
    grab(page, tmp_path / "arm.png")
    page.wait_for_function("document.body.innerText.includes('section 3 u =')", timeout=10_000)
    time.sleep(1.0)
    hx, hy = plane_handle_centre(page, tmp_path / "handle.png")
    page.mouse.move(hx, hy)
    page.mouse.down()
    for i in range(1, 21):  # up and to the left on screen: toward -x and +z
        page.mouse.move(hx - 5 * i, hy - 6 * i)
        time.sleep(0.05)
    page.mouse.up()

    def anchor() -> np.ndarray:
        props = scene_props(page, "/world/pull")
        assert "position" in props, f"the handle was never moved: {props}"
        return np.asarray(props["position"], dtype=float)[[0, 2]]

    deadline = time.monotonic() + 20
    before = error = np.inf
    moved = np.zeros(2)
    while time.monotonic() < deadline:
        a = anchor()
        tip = backbone_points(page)[-1]
        before = float(np.hypot(*(tip_before[[0, 2]] - a)))
        error = float(np.hypot(*(tip[[0, 2]] - a)))
        moved = tip[[0, 2]] - tip_before[[0, 2]]
        if before > 0.08 and error < 0.5 * before:
            break
        time.sleep(0.3)
    assert before > 0.08, f"the drag did not move the anchor away from the tip: {before:.3f} m"
    assert error < 0.5 * before, f"the tip is {error:.3f} m from the anchor ({before:.3f} m before the pull)"
    assert moved[1] > 0.03, f"the tip did not rise toward the anchor: moved {moved}"
    assert "section 3 u =" in page.inner_text("body")  # the readouts' pull row

    world.click()
    page.get_by_role("button", name="release pull").click()
    page.wait_for_function(
        "window.__viserSceneTree.getState()['/world/pull']?.visibility === false", timeout=10_000
    )

    # Without the hold, letting go of the handle ends the pull (as a grab in MuJoCo's viewer).
    page.get_by_label("hold pull on release").uncheck()
    world.click()
    time.sleep(3.0)  # the arm springs back
    grab(page, tmp_path / "arm2.png")
    time.sleep(1.0)
    hx, hy = plane_handle_centre(page, tmp_path / "handle2.png")
    page.mouse.move(hx, hy)
    page.mouse.down()
    for i in range(1, 6):
        page.mouse.move(hx - 5 * i, hy - 6 * i)
        time.sleep(0.05)
    page.mouse.up()
    page.wait_for_function(
        "window.__viserSceneTree.getState()['/world/pull']?.visibility === false", timeout=10_000
    )
