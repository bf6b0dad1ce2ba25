"""The private viser names the app relies on are all where `viser_internals.INTERNALS` says, with the
shape it says; one that moves is named in a clear error; no other module of the package touches them."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest
import viser

from octarm_app.app import firewall, viser_internals
from octarm_app.app.viser_internals import INTERNALS, ViserInternalsError, check_internals

PACKAGE = Path(viser_internals.__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def server():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


@pytest.fixture(scope="module")
def slider(server):
    return server.gui.add_slider("speed", min=0.1, max=10.0, step=0.1, initial_value=1.0)


def _resolve(path: str):
    module, _, rest = path.partition(".")
    obj = importlib.import_module(module)
    for part in rest.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            obj = importlib.import_module(f"{obj.__name__}.{part}")
    return obj


def _owner_instance(internal, server, slider):
    return {
        viser_internals.GUI_API: server.gui,
        viser_internals.SCENE_API: server.scene,
        viser_internals.MESSAGE_HANDLER: server.gui._websock_interface,
        viser_internals.GUI_HANDLE: slider,
    }[internal.owner]


def test_every_internal_is_there_with_the_shape_relied_on(server, slider):
    assert check_internals(server, slider) == []
    viser_internals.require_internals(server, slider)  # raises if not


def test_every_internal_says_what_it_is_and_why():
    assert len({i.path for i in INTERNALS}) == len(INTERNALS)
    for internal in INTERNALS:
        assert internal.owner.startswith("viser.") and internal.name, internal
        assert internal.relied_on.strip() and internal.why.strip(), internal.path


@pytest.mark.parametrize("internal", INTERNALS, ids=lambda i: i.path)
def test_an_internal_that_moved_is_named(internal, server, slider, monkeypatch):
    """Take each internal away in turn: the check names that one, and says which viser is supported."""
    if internal.kind == "instance attribute":
        monkeypatch.delattr(_owner_instance(internal, server, slider), internal.name)
    elif internal.kind == "dataclass field":
        monkeypatch.delitem(_resolve(internal.owner).__dataclass_fields__, internal.name)
    else:
        monkeypatch.delattr(_resolve(internal.owner), internal.name)
    problems = check_internals(server, slider)
    monkeypatch.undo()
    named = [p for p in problems if f"{internal.path} ({internal.kind}) is missing or changed" in p]
    assert len(named) == 1, problems
    assert f"viser {viser.__version__}" in named[0] and "viser<1.2" in named[0]
    assert internal.relied_on in named[0]
    assert check_internals(server, slider) == []


def test_an_internal_of_another_shape_is_named(server, monkeypatch):
    monkeypatch.setattr(server.gui, "_gui_input_handle_from_uuid", [])
    problems = check_internals(server)
    assert len(problems) == 1 and "GuiApi._gui_input_handle_from_uuid" in problems[0]


def test_the_app_fails_at_start_naming_a_moved_internal(monkeypatch):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        with monkeypatch.context() as m:
            m.delattr(importlib.import_module("viser._messages"), "TransformControlsUpdateMessage")
            with pytest.raises(ViserInternalsError, match=r"TransformControlsUpdateMessage"):
                firewall.install_pose_filter(server, lambda name, p, q: (p, q), lambda c, n: None)
        with monkeypatch.context() as m:
            m.delattr(type(server.gui), "_handle_gui_updates")
            with pytest.raises(ViserInternalsError, match=r"GuiApi\._handle_gui_updates"):
                firewall.install(server, lambda client, handle: None)
    finally:
        server.stop()


def test_a_gui_update_handler_that_is_not_registered_is_named(monkeypatch):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        firewall.install(server, lambda client, handle: None)
        with pytest.raises(ViserInternalsError, match=r"GuiApi\._handle_gui_updates"):
            firewall.install(server, lambda client, handle: None)  # viser's handler was replaced already
    finally:
        server.stop()


def test_a_handle_without_its_state_is_named():
    with pytest.raises(ViserInternalsError, match=r"_GuiHandle\._impl"):
        viser_internals.gui_state(object())


def test_publish_value_sends_even_an_unchanged_value_and_runs_no_callback(server):
    handle = server.gui.add_slider("k", min=0.0, max=1.0, step=0.1, initial_value=0.5)
    calls = []
    handle.on_update(lambda event: calls.append(event))
    viser_internals.publish_value(handle, 0.5)
    viser_internals.publish_value(handle, 0.7)
    assert handle.value == 0.7 and isinstance(handle.value, float)
    assert calls == []


def _private_viser_uses(path: Path) -> list[str]:
    private = {i.name for i in INTERNALS if i.name.startswith("_")}
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("viser"):
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            found += [
                f"line {node.lineno}: from {n}" for n in names if "._" in n or n.split(".")[-1][0] == "_"
            ]
        elif isinstance(node, ast.Import):
            found += [
                f"line {node.lineno}: import {a.name}" for a in node.names if a.name.startswith("viser._")
            ]
        elif isinstance(node, ast.Attribute) and node.attr in private:
            found.append(f"line {node.lineno}: .{node.attr}")
    return found


def test_no_other_module_touches_viser_internals():
    offenders = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "viser_internals.py":
            continue
        uses = _private_viser_uses(path)
        if uses:
            offenders[str(path.relative_to(PACKAGE))] = uses
    assert offenders == {}, f"private viser names outside app/viser_internals.py: {offenders}"
    assert _private_viser_uses(Path(viser_internals.__file__)), "the scan finds nothing: it is broken"
