"""End to end in real headless Chromium: a Python controller from the command line follows the dragged target,
and one that fails is switched off with a notice while the sliders keep working.

Skipped like tests/test_browser.py without Chromium.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_browser import CHROMIUM, backbone_points, open_app
from test_browser import browser as browser  # the fixture: one Chromium per test
from test_browser_control import choose_controller, drag_target

from octarm_app.io.controller_file import load_controller

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed")

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "pd_controller.py"


def serving(controller):
    """`serve` with ``controller`` in a thread; yields its URL, stops it after."""
    from octarm_app.app import serve

    stop = threading.Event()
    ready: dict = {}
    thread = threading.Thread(
        target=serve,
        kwargs={
            "port": 0,
            "stop": stop,
            "controller": controller,
            "on_ready": lambda u: ready.setdefault("u", u),
        },
    )
    thread.start()
    deadline = time.monotonic() + 120
    while "u" not in ready and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "u" in ready, "the app did not come up"
    yield ready["u"]
    stop.set()
    thread.join(30)
    assert not thread.is_alive(), "serve() did not return after stop"


@pytest.fixture
def example_app():
    yield from serving(load_controller(f"{EXAMPLE}:tip_pd"))


@pytest.fixture
def failing_app(tmp_path):
    path = tmp_path / "flaky.py"
    path.write_text(
        "def law(t, q, qd, target):\n"
        "    if t > 0.5:\n        raise RuntimeError('sensor unplugged')\n"
        "    return [0.0, 0.0, 3.0, 0.2, 0.1, 0.05]\n"
    )
    yield from serving(load_controller(f"{path}:law"))


def choose(page, option: str) -> None:
    page.get_by_role("combobox", name="mode", exact=True).click()
    page.get_by_role("option", name=option).click()


def test_the_python_controller_follows_the_dragged_target(browser, example_app, tmp_path):
    page = open_app(browser, example_app)
    page.get_by_role("combobox", name="mode", exact=True).click()
    offered = [o.inner_text() for o in page.get_by_role("option").all()]
    assert "Python: pd_controller.py:tip_pd" in offered  # its file name, not its path
    assert not any(str(EXAMPLE.parent) in o for o in offered)
    page.get_by_role("option", name="Python: pd_controller.py:tip_pd").click()
    choose_controller(page, "Python: pd_controller.py:tip_pd")
    start, target = drag_target(page, tmp_path, steps=15)
    assert target is not None and np.hypot(target[0] - start[0], target[1] - start[1]) >= 0.03, (
        f"the drag did not move the target: {start} -> {target}"
    )
    deadline = time.monotonic() + 20
    error = np.inf
    while time.monotonic() < deadline and error >= 1e-3:
        tip = backbone_points(page)[-1]
        error = float(np.hypot(tip[0] - target[0], tip[2] - target[1]))
        time.sleep(0.3)
    assert error < 1e-3, f"the browser's tip is {1e3 * error:.1f} mm from the target {target}"
    assert "Python controller pd_controller.py:tip_pd" in page.inner_text("body")


def test_a_failing_controller_gives_a_notice_and_leaves_the_sliders_working(browser, failing_app):
    page = open_app(browser, failing_app)
    choose(page, "Python: flaky.py:law")
    page.wait_for_function(
        "document.body.innerText.includes('flaky.py:law switched off')", timeout=30_000
    )  # the notice, in every browser
    assert "it raised RuntimeError: sensor unplugged" in page.inner_text("body")
    page.wait_for_function(
        "document.body.innerText.includes('**Manual**') || "
        "document.body.innerText.includes('Manual: the torque sliders')",
        timeout=10_000,
    )
    first = running_time(page)
    time.sleep(1.5)  # the arm goes on, the sliders holding the controller's last torque
    assert running_time(page) > first + 0.5, "the simulation did not keep running"
    assert np.all(np.isfinite(backbone_points(page)))


def running_time(page) -> float:
    """[s] the simulated time in the Run folder's status line ("Running: t = 1.23 s, ...")."""
    found = re.search(r"Running\W+t = ([0-9.]+) s", page.inner_text("body"))
    assert found, "the Run folder does not say the simulation runs"
    return float(found[1])
