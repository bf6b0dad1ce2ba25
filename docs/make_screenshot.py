"""Take docs/screenshot.png of the running browser app (headless Debian chromium + playwright).

    python docs/make_screenshot.py            # starts the app on a free port itself
    python docs/make_screenshot.py --control  # docs/control_screenshot.png instead
    python docs/make_screenshot.py --runs     # docs/runs_screenshot.png: a loaded run beside the live arm

It sets a push on tau_3 and bends on tau_5 and tau_6, presses Play so the
picture shows a bent, extended arm, then saves a 1400x900 screenshot. With
``--control`` it chooses tip impedance in the Control folder and drags the
target (the gizmo's x-z plane handle, found by its colour) up and to the
left, and shows the arm that followed it. With ``--runs`` it loads a run of
``straight_start`` (simulated and written as CSV first) into the Runs folder,
locks it to the live time and plays the live arm with the sliders pushed.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from octarm_app.app import serve
from octarm_app.app.headless import launch_options

OUT = Path(__file__).with_name("screenshot.png")
CONTROL_OUT = Path(__file__).with_name("control_screenshot.png")
RUNS_OUT = Path(__file__).with_name("runs_screenshot.png")
PLANE_HANDLE_RGB = (120, 216, 155)  # three.js TransformControls' x-z plane handle


def close_notifications(page) -> None:
    """Close the notifications (the "software WebGL" notice, upload messages), one at a time."""
    close = page.locator("button.mantine-Notification-closeButton")
    for _ in range(10):
        if close.count() == 0:
            return
        try:
            close.first.click(timeout=2000)
        except Exception:  # one closing by itself (an upload's message) cannot be clicked: leave it
            return
        time.sleep(0.3)


def drag_target(page, shot: Path) -> None:
    """Choose tip impedance and drag the target gizmo by its plane handle."""
    import numpy as np
    from PIL import Image

    page.wait_for_function("!document.body.innerText.includes('Compiling the controllers')", timeout=180_000)
    page.get_by_role("combobox", name="mode").click()
    page.get_by_role("option", name="tip impedance").click()
    page.wait_for_function(
        "window.__viserSceneTree.getState()['/control/target']?.visibility === true", timeout=30_000
    )
    time.sleep(1.0)
    page.screenshot(path=str(shot))
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    ys, xs = np.nonzero(np.abs(img - np.array(PLANE_HANDLE_RGB)).sum(axis=-1) < 30)
    x, y = float(xs.mean()), float(ys.mean())
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(1, 21):
        page.mouse.move(x - 6 * i, y - 4 * i)
        time.sleep(0.05)
    page.mouse.up()


def load_run(page, folder: Path) -> None:
    """Load a run of straight_start into the Runs folder and lock it to the live time."""
    from octarm_app import load_preset, simulate_preset, write_trajectory

    csv = write_trajectory(
        simulate_preset(load_preset("straight_start"), t_end=8.0), folder / "straight_start.csv"
    )
    page.get_by_text("Runs", exact=True).click()
    page.locator("input[type=file]").first.set_input_files(str(csv))
    page.wait_for_function("window.__viserSceneTree.getState()['/runs/run1/backbone'] !== undefined")
    page.get_by_text("lock to live time").click()


def main() -> int:
    import tempfile

    control = "--control" in sys.argv[1:]
    runs = "--runs" in sys.argv[1:]
    out = CONTROL_OUT if control else RUNS_OUT if runs else OUT
    scratch = Path(tempfile.mkdtemp())
    stop = threading.Event()
    ready: dict = {}
    thread = threading.Thread(
        target=serve, kwargs={"port": 0, "stop": stop, "on_ready": lambda u: ready.setdefault("url", u)}
    )
    thread.start()
    while "url" not in ready:
        time.sleep(0.1)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(**launch_options())
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(ready["url"])
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
            # Type into each slider's number box: arrow keys that miss the slider would turn the camera.
            for label, value in () if control else (("tau_3", "5"), ("tau_6", "0.2"), ("tau_5", "-0.5")):
                row = page.locator("label", has_text=label).first.locator(
                    "xpath=ancestor::div[.//*[@role='slider']][1]"
                )
                box = row.locator("input").last
                box.fill(value)
                box.press("Enter")
            if runs:
                load_run(page, scratch)
                page.get_by_role("button", name="Reset").click()
            page.get_by_role("button", name="Play").first.click()  # the Run folder's
            close_notifications(page)
            if control:
                drag_target(page, out)
            time.sleep(8.0)
            close_notifications(page)
            page.screenshot(path=str(out))
            browser.close()
    finally:
        stop.set()
        thread.join(30)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
