"""A fast static check of the Dockerfile (the real build is ../shared/tools/check-dockerfile.sh)."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from octarm_app import cli

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / "Dockerfile"

pytestmark = pytest.mark.skipif(not DOCKERFILE.exists(), reason="no Dockerfile (not a source checkout)")


def instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) pairs, comments dropped and continuation lines joined."""
    out, current = [], ""
    for line in DOCKERFILE.read_text().splitlines():
        stripped = line.strip()
        if not current and (not stripped or stripped.startswith("#")):
            continue
        if current and stripped.startswith("#"):
            continue
        current += (" " if current else "") + stripped
        if current.endswith("\\"):
            current = current[:-1].rstrip()
            continue
        keyword, _, args = current.partition(" ")
        out.append((keyword.upper(), args.strip()))
        current = ""
    assert not current, "dangling line continuation"
    return out


def exec_form(args: str) -> list[str]:
    form = json.loads(args)
    assert isinstance(form, list) and all(isinstance(a, str) for a in form), "use the JSON (exec) form"
    return form


def test_base_image_is_python_311_slim():
    froms = [a for k, a in instructions() if k == "FROM"]
    assert froms and froms[0].split()[0] == "python:3.11-slim"


def test_project_is_installed_with_pip():
    runs = [a for k, a in instructions() if k == "RUN"]
    assert any(re.search(r"\bpip install\b(?!.*\s-e\s)", r) for r in runs), "a non-editable pip install"


def test_runs_as_a_non_root_user():
    steps = instructions()
    users = [(i, a) for i, (k, a) in enumerate(steps) if k == "USER"]
    assert users, "no USER"
    last_index, user = users[-1]
    assert user.split(":")[0] not in ("root", "0")
    cmd_index = max(i for i, (k, _) in enumerate(steps) if k == "CMD")
    assert last_index < cmd_index


def test_numba_cache_is_warmed_at_build_time_as_that_user():
    steps = instructions()
    env = " ".join(a for k, a in steps if k in ("ENV", "ARG"))
    match = re.search(r"NUMBA_CACHE_DIR[= ](\S+)", env)
    assert match, "NUMBA_CACHE_DIR is set"
    cache_dir = match.group(1)
    user_index = max(i for i, (k, _) in enumerate(steps) if k == "USER")
    user = steps[user_index][1].split(":")[0]
    assert f"/home/{user}" in cache_dir or "/tmp" not in cache_dir, "the cache persists in the image"
    warm = [a for k, a in steps[user_index:] if k == "RUN"]
    assert any(re.search(r"octarm-app (simulate|check)|warm_up\(\)", r) for r in warm), (
        "a warm-up step after USER"
    )


def test_exposes_8080_and_8081_and_serves_on_all_interfaces():
    """The app on 8080 and its downloads on 8081, both exposed and both named on the command line (a
    container's ports are mapped one by one, so the download port must not be left to chance)."""
    steps = instructions()
    exposed = [p.split("/")[0] for k, a in steps if k == "EXPOSE" for p in a.split()]
    assert "8080" in exposed and "8081" in exposed
    cmds = [a for k, a in steps if k == "CMD"]
    assert len(cmds) == 1
    argv = exec_form(cmds[0])
    entry = [a for k, a in steps if k == "ENTRYPOINT"]
    if entry:
        argv = exec_form(entry[-1]) + argv
    assert argv[0] == "octarm-app"
    args = cli.build_parser().parse_args(argv[1:])
    assert args.command in (None, "serve")
    assert args.host == "0.0.0.0" and args.port == 8080 and args.download_port == 8081


def test_dockerignore_keeps_the_context_small():
    ignore = (ROOT / ".dockerignore").read_text().split()
    for entry in (".git", ".venv"):
        assert entry in ignore


def test_instructions_are_known():
    known = {
        "FROM",
        "ARG",
        "ENV",
        "RUN",
        "COPY",
        "ADD",
        "USER",
        "WORKDIR",
        "EXPOSE",
        "CMD",
        "ENTRYPOINT",
        "LABEL",
    }
    for keyword, args in instructions():
        assert keyword in known, keyword
        if keyword == "RUN":
            shlex.split(args)  # balanced quotes
