"""The GUI firewall judges a value by the widget's own server-side declaration (no browser needed)."""

from __future__ import annotations

import math

import pytest
import viser

from octarm_app.app.firewall import value_fits


@pytest.fixture(scope="module")
def gui():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server.gui
    server.stop()


def test_slider_values_must_be_finite_numbers_in_its_range(gui):
    state = gui.add_slider("speed", min=0.1, max=10.0, step=0.1, initial_value=1.0)._impl
    for ok in (0.1, 1, 5.5, 10.0):
        assert value_fits(state, ok), ok
    for bad in (0.0, -0.0, 10.01, -1.0, math.nan, math.inf, -math.inf, 1e308, True, "1.0", None, [1.0]):
        assert not value_fits(state, bad), bad


def test_vector_values_need_the_length_and_each_entry_in_range(gui):
    state = gui.add_vector3("k", (0.0, 0.0, 0.0), min=(0.0, 0.0, 0.0), max=(10.0, 5.0, 1.0), step=0.1)._impl
    assert value_fits(state, [10.0, 5.0, 1.0]) and value_fits(state, (0, 0, 0))
    for bad in ([-1.0, 0.0, 0.0], [0.0, 5.1, 0.0], [0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [math.nan] * 3, "0,0,0"):
        assert not value_fits(state, bad), bad


def test_choices_must_be_offered_options(gui):
    dropdown = gui.add_dropdown("preset", ("a", "b"), initial_value="a")._impl
    group = gui.add_button_group("run", ("Play", "Pause"))._impl
    assert value_fits(dropdown, "b") and value_fits(group, "Pause")
    for bad in ("evil", "a\x00", "../a", "", 1, None):
        assert not value_fits(dropdown, bad) and not value_fits(group, bad), bad
    button = gui.add_button("zero")._impl
    assert value_fits(button, True) and not value_fits(button, "True")
