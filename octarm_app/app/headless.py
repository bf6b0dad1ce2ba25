"""Headless Chromium as the browser tests, the benchmarks and docs/make_screenshot.py launch it.

Debian's ``chromium`` driven by the ``playwright`` package (never
``playwright install``, which downloads a browser build):

    with sync_playwright() as pw:
        browser = pw.chromium.launch(**launch_options())

WebGL2 works through SwiftShader without a flag (``--use-gl=swiftshader``
must not be passed: it breaks it).
"""

from __future__ import annotations

import shutil

CHROMIUM_ARGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",  # root in a container, where Chromium's sandbox cannot start
    "--disable-gpu",  # no GPU: software rendering
    "--no-first-run",
    # Nothing but the app's loopback server is reached: no QUIC probes, update checks or sync.
    "--disable-quic",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def chromium_path() -> str | None:
    """Debian's chromium (``apt-get install chromium``), or None where it is not installed."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def launch_options() -> dict:
    """Keyword arguments of playwright's ``chromium.launch``: Debian's chromium, headless, `CHROMIUM_ARGS`."""
    return {"executable_path": chromium_path(), "headless": True, "args": list(CHROMIUM_ARGS)}
