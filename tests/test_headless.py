"""Chromium's launch switches are written once, in `octarm_app.app.headless`, and every launcher uses them."""

from __future__ import annotations

from pathlib import Path

from octarm_app.app import headless

ROOT = Path(__file__).resolve().parent.parent
SKIPPED_DIRS = {".git", ".venv", "build", "dist", "__pycache__", "node_modules"}
TEXT_SUFFIXES = {".py", ".md", ".toml", ".sh", ".cfg", ".ini", ".txt", ".yml", ".yaml", ".js"}


def _text_files():
    for path in sorted(ROOT.rglob("*")):
        parts = set(path.relative_to(ROOT).parts)
        if parts & SKIPPED_DIRS or any(p.endswith(".egg-info") for p in parts) or not path.is_file():
            continue
        if path.suffix in TEXT_SUFFIXES or path.name in ("Dockerfile", "run"):
            yield path


def test_the_switches_are_spelled_only_in_headless_py():
    found = {}
    for path in _text_files():
        if path == Path(headless.__file__).resolve():
            continue
        text = path.read_text(errors="replace")
        spelled = [arg for arg in headless.CHROMIUM_ARGS if arg in text]
        if spelled:
            found[str(path.relative_to(ROOT))] = spelled
    assert found == {}, f"Chromium switches spelled outside octarm_app/app/headless.py: {found}"


def test_every_launcher_imports_them():
    launchers = [p for p in _text_files() if p.suffix == ".py" and "chromium.launch(" in p.read_text()]
    assert launchers, "no launcher found: the scan is broken"
    for path in launchers:
        assert "launch_options()" in path.read_text(), path


def test_launch_options_are_headless_with_the_switches():
    options = headless.launch_options()
    assert options["headless"] is True
    assert options["args"] == list(headless.CHROMIUM_ARGS)
    assert options["executable_path"] == headless.chromium_path()
    assert "--use-gl=swiftshader" not in headless.CHROMIUM_ARGS  # it breaks SwiftShader's WebGL2
