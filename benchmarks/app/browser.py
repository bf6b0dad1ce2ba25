"""Headless Chromium (Debian's) driven by playwright, with counters inside the page.

The counters (page_counters.js) count the scene messages the websocket worker
hands to the page, the distinct backbone point arrays that appear in the
client's scene-tree store, the rendered frames, the main thread's long tasks,
and the times of key events and of GUI messages passed to the worker.
"""

from __future__ import annotations

import importlib.metadata
import itertools
import re
import time
from pathlib import Path

from octarm_app.app.headless import chromium_path, launch_options

PAGE_JS = (Path(__file__).resolve().parent / "page_counters.js").read_text()

CHROMIUM = chromium_path()


def skip_reason(no_browser: bool) -> str:
    """Why the browser parts cannot run here ("" if they can)."""
    if no_browser:
        return "browser parts skipped (--no-browser)"
    if CHROMIUM is None:
        return "browser parts skipped: Debian's chromium is not installed (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401 (optional: the browser parts are skipped without it)
    except ImportError:
        return "browser parts skipped: the playwright Python package is not installed"
    return ""


class Browser:
    """One page of the app at ``url``, connected and showing the arm."""

    def __init__(self, url: str, viewport: tuple[int, int]):
        from playwright.sync_api import sync_playwright  # optional: see skip_reason

        self._pw = sync_playwright().start()
        t0 = time.monotonic()
        self.browser = self._pw.chromium.launch(**launch_options())
        self.version = self.browser.version
        self.playwright_version = importlib.metadata.version("playwright")
        self.page = self.browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
        self.page.add_init_script(PAGE_JS)
        self.page.goto(url)
        self.page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
        self.page.wait_for_function(
            "window.__viserSceneTree?.getState()['/arm/backbone'] !== undefined", timeout=60_000
        )
        self.connect_seconds = time.monotonic() - t0

    def reset_counters(self) -> None:
        self.page.evaluate("window.__bench.reset()")

    def read_counters(self) -> dict:
        return self.page.evaluate("window.__bench.read()")

    def rates(self) -> dict:
        """The counters since the last reset, per second."""
        return page_rates(self.read_counters())

    def set_viewport(self, size: tuple[int, int]) -> None:
        self.page.set_viewport_size({"width": size[0], "height": size[1]})

    def simulated_time(self) -> tuple[float, float] | None:
        """(monotonic time, the page's 'simulated time' readout [s])."""
        text = self.page.evaluate(
            """() => { for (const td of document.querySelectorAll('td')) {
                 if (td.textContent.trim() === 'simulated time' && td.nextElementSibling)
                   return td.nextElementSibling.textContent; } return null; }"""
        )
        t = time.monotonic()
        m = re.match(r"\s*([0-9.]+)\s*s", text or "")
        return (t, float(m.group(1))) if m else None

    def choose(self, label: str, option: str) -> None:
        """Pick ``option`` in the dropdown labelled ``label`` (a Mantine Select)."""
        row = self.page.locator("label", has_text=label).first.locator("xpath=ancestor::div[.//input][1]")
        row.locator("input").first.click(timeout=30_000)
        self.page.get_by_role("option", name=option, exact=True).click(timeout=30_000)

    def slider(self, label: str):
        """The slider labelled ``label`` (its role='slider' thumb)."""
        row = self.page.locator("label", has_text=label).first.locator(
            "xpath=ancestor::div[.//*[@role='slider']][1]"
        )
        return row.locator("[role='slider']").first

    def close(self) -> None:
        try:
            self.browser.close()
        finally:
            self._pw.stop()


def page_rates(c: dict) -> dict:
    """The page's counters (window.__bench.read()) as rates per second, with the raw times kept."""
    s = c["elapsed_ms"] / 1e3
    return {
        "seconds": s,
        "fps": c["frames"] / s,
        "arrived": c["backbone_messages"] / s,
        "applied": c["distinct"] / s,
        "batches": c["batches"] / s,
        "messages": c["messages"] / s,
        "scene_messages": c["scene_messages"] / s,
        "arrivals": c["arrivals"],
        "changes": c["changes"],
        "hidden": c["hidden"],
        "long_task_share": c["long_task_ms"] / c["elapsed_ms"],
        "long_tasks": c["long_tasks"] / s,
        "longest_task": c["longest_task_ms"] / 1e3,
    }


def gaps(times_ms) -> list[float]:
    """Seconds between consecutive page times [ms]."""
    return [(b - a) / 1e3 for a, b in itertools.pairwise(times_ms)]
