"""The hostile-client contract with a Python controller on the command line: a browser can choose the
declared mode, never name another file, and a forged mode value is refused.

The real server runs as a subprocess (``python -m octarm_app --port 0 --controller
docs/pd_controller.py:tip_pd``); the hostile client of tests/test_hostile_client.py
attacks the Control folder's mode dropdown, then a well-behaved client chooses the
Python mode and sees the controller run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_hostile_client import (
    Hostile,
    _control_line,
    app_with_baseline,
    attack_values,
    shown,
)
from viser_ws import ViserClient

EXAMPLE = Path(__file__).resolve().parent.parent / "docs" / "pd_controller.py"
PYTHON_OPTION = "Python: pd_controller.py:tip_pd"
FORGED = [
    "Python: ../../etc/passwd:x",
    "Python: /tmp/evil.py:run",
    f"{PYTHON_OPTION}\x00",
    "Python: pd_controller.py:TipPD",
    "Python",
    "python",
    str(EXAMPLE) + ":tip_pd",
    "__import__('os').system('true')",
]


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    yield from app_with_baseline(
        tmp_path_factory.mktemp("hostile_controller") / "server.log", ("--controller", f"{EXAMPLE}:tip_pd")
    )


def mode_uuid(app) -> str:
    found = [uuid for uuid, (kind, _, props) in app.baseline.items() if props["label"] == "mode"]
    assert len(found) == 1
    return found[0]


def test_the_mode_dropdown_offers_the_controller_by_name_only(app):
    options = app.baseline[mode_uuid(app)][2]["options"]
    assert PYTHON_OPTION in options
    assert not any(str(EXAMPLE.parent) in option for option in options)


@pytest.mark.slow
def test_hostile_mode_values_are_refused_and_the_controller_still_runs(app):
    uuid = mode_uuid(app)
    failures: list[str] = []
    with ViserClient(app.url) as observer:
        hostile = Hostile(app.url)
        try:
            attack_values(app, hostile, observer, [uuid], failures, "a hostile client")
            for forged in FORGED:
                hostile.send(uuid, {"value": forged})
                assert observer.wait_for(
                    lambda: shown(observer, uuid)[0] in (None, "manual (torque sliders)"), 5.0
                )
            assert shown(observer, uuid)[0] == "manual (torque sliders)", shown(observer, uuid)
        finally:
            hostile.close()
        assert not failures, "\n".join(failures)
        assert app.alive(), "the server died"
        observer.set_value(uuid, PYTHON_OPTION)
        assert observer.wait_for(
            lambda: "Python controller pd_controller.py:tip_pd" in _control_line(observer), 20.0
        ), f"choosing the Python mode did not start it: {_control_line(observer)!r}"
        observer.set_value(uuid, "manual (torque sliders)")
        assert observer.wait_for(lambda: _control_line(observer) == "", 10.0)
    assert "Traceback" not in app.log(), app.log()
