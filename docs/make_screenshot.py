"""Take docs/screenshot.png of the running browser app (headless Debian chromium + playwright).

    python docs/make_screenshot.py            # starts the app on a free port itself

It sets a push on tau_3 and bends on tau_5 and tau_6, presses Play so the
picture shows a bent, extended arm, then saves a 1400x900 screenshot.
"""

from __future__ import annotations

import shutil
import sys
import threading
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from octarm_app.app import serve

OUT = Path(__file__).with_name("screenshot.png")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def main() -> int:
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
            browser = pw.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(ready["url"])
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
            # Type into each slider's number box: arrow keys that miss the slider would turn the camera.
            for label, value in (("tau_3", "5"), ("tau_6", "0.2"), ("tau_5", "-0.5")):
                row = page.locator("label", has_text=label).first.locator(
                    "xpath=ancestor::div[.//*[@role='slider']][1]"
                )
                box = row.locator("input").last
                box.fill(value)
                box.press("Enter")
            page.get_by_role("button", name="Play").click()
            time.sleep(8.0)
            for note in page.locator("button[aria-label='Close']").all():  # the "software WebGL" notice
                note.click()
            page.screenshot(path=str(OUT))
            browser.close()
    finally:
        stop.set()
        thread.join(30)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
