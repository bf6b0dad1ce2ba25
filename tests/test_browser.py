"""End to end in real headless Chromium: sliders move the arm, Download CSV gives the trajectory.

Needs Debian's ``chromium`` and the ``playwright`` package (never
``playwright install``); skipped with the reason when either is missing.
`.ci/run` installs both, so there these tests always run.
"""

from __future__ import annotations

import gzip
import time

import numpy as np
import pytest

from octarm_app.app.headless import chromium_path, launch_options
from octarm_app.io.trajectory_csv import COLUMNS, read_trajectory_csv

CHROMIUM = chromium_path()

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")


def open_app(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 900}, accept_downloads=True)
    page.goto(url)
    page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
    page.wait_for_function(
        "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined", timeout=60_000
    )
    return page


@pytest.fixture
def browser():
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(**launch_options())
        yield browser
        browser.close()


@pytest.fixture
def page(browser, running_app):
    return open_app(browser, running_app)


def backbone_points(page) -> np.ndarray:
    props = page.evaluate("window.__viserSceneTree.getState()['/arm/backbone'].message.props")
    return np.asarray(props["points"], dtype=float).reshape(-1, 3)


def slider(page, label: str):
    """The slider whose row is labelled ``label`` (viser renders a <label> beside each slider)."""
    row = page.locator("label", has_text=label).first.locator("xpath=ancestor::div[.//*[@role='slider']][1]")
    return row.locator("[role='slider']").first


def push_right(page, handle, presses: int = 20, tries: int = 3) -> None:
    """Focus slider ``handle`` and press ArrowRight until its value moves, up to ``tries`` times.

    Once in a CI run twenty presses left the value as it was: the focus was lost, most likely to a
    re-render while the background compiles (controllers, readouts' checks) got ready after the arm
    went live. page.keyboard skips per-press actionability waits (slow at software-GL frame rates).
    """
    start = float(handle.get_attribute("aria-valuenow"))
    for _ in range(tries):
        handle.focus()
        for _ in range(presses):
            page.keyboard.press("ArrowRight")
        if float(handle.get_attribute("aria-valuenow")) > start:
            return


def test_sliders_are_labelled(page):
    """Each input and physical parameter has its labelled slider, with units."""
    for label in (
        "tau_1 [N]",
        "tau_2 [N]",
        "tau_3 [N]",
        "tau_4 [N m^2]",
        "tau_5",
        "tau_6",
        "mass [kg]",
        "radius [m]",
    ):
        assert slider(page, label).count() == 1, label


def test_tau3_slider_moves_the_arm_and_csv_downloads(page, tmp_path):
    """Pushing tau_3 up and pressing Play extends the arm in the browser's scene; the CSV has it all."""
    before = backbone_points(page)
    s3 = slider(page, "tau_3")
    value0 = float(s3.get_attribute("aria-valuenow"))
    push_right(page, s3)
    assert float(s3.get_attribute("aria-valuenow")) > value0
    page.get_by_role("button", name="Play").click()
    deadline = time.monotonic() + 30
    moved = 0.0
    while time.monotonic() < deadline:
        after = backbone_points(page)
        moved = float(np.max(np.abs(after - before)))
        if moved > 1e-3:
            break
        time.sleep(0.2)
    assert moved > 1e-3, "the backbone did not move in the browser's scene"
    tip_before = before[-1]
    tip_after = backbone_points(page)[-1]
    assert np.linalg.norm(tip_after) > np.linalg.norm(tip_before), "a push on d3 extends the arm"
    time.sleep(1.0)
    page.get_by_role("button", name="Pause").click()

    with page.expect_download(timeout=30_000) as info:
        page.get_by_role("button", name="Download CSV").click()
    assert info.value.suggested_filename.endswith(".csv.gz")
    path = tmp_path / "download.csv.gz"
    info.value.save_as(path)
    header = gzip.decompress(path.read_bytes()).decode().splitlines()[0].split(",")
    assert tuple(header) == COLUMNS
    data = read_trajectory_csv(path)
    assert data["t"].shape[0] > 10
    assert np.all(np.diff(data["t"]) > 0)
    assert data["tau3"].max() > value0, "the slider's input is in the record"
    assert data["d3"][-1] > data["d3"][0]


def test_screenshot_shows_the_arm(page, tmp_path):
    """A screenshot is not blank: the tube's section colours cover a visible part of the view."""
    time.sleep(1.0)
    path = tmp_path / "app.png"
    page.screenshot(path=str(path))
    from PIL import Image  # viser depends on imageio, which brings pillow

    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    # Section 2's teal (42, 157, 143), lit and shaded: green-blue dominant over red.
    teal = (img[..., 1] - img[..., 0] > 60) & (img[..., 2] - img[..., 0] > 50)
    assert teal.mean() > 0.001, f"section 2's colour covers only {teal.mean():.2%} of the screenshot"


def test_two_browsers_share_one_simulation(browser, running_app):
    """A slider moved in one browser shows in another: one simulation, shared like a lab instrument."""
    first = open_app(browser, running_app)
    second = open_app(browser, running_app)
    row = first.locator("label", has_text="tau_2").first.locator(
        "xpath=ancestor::div[.//*[@role='slider']][1]"
    )
    box = row.locator("input:not([type='hidden'])").last  # the number box beside the slider
    other = slider(second, "tau_2")
    # viser runs a page's callbacks only once the page has reported its camera; an edit made
    # before that (a loaded machine can delay it) is set back to the engine's value, as it
    # should be, so the edit is made again, up to three times.
    for _ in range(3):
        box.fill("1.5")
        box.press("Enter")
        deadline = time.monotonic() + 8
        while time.monotonic() < deadline and float(other.get_attribute("aria-valuenow")) != 1.5:
            time.sleep(0.2)
        if float(other.get_attribute("aria-valuenow")) == 1.5:
            break
    assert float(other.get_attribute("aria-valuenow")) == 1.5
    time.sleep(1.0)  # after the edits settle, the engine's value is republished: it must be 1.5 too
    assert float(other.get_attribute("aria-valuenow")) == 1.5
    assert float(slider(first, "tau_2").get_attribute("aria-valuenow")) == 1.5
