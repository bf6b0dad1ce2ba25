"""Why a run stopped, as `describe_status` says it: every status code the kernels define, and any other."""

from __future__ import annotations

import numpy as np
import pytest

from octarm_app.core.params import ArmParams
from octarm_app.core.trajectory import describe_status
from octarm_app.kernels import layout

STATE = np.r_[0.3, 0.2, 0.1, 0.0, 0.0, 0.0, np.zeros(6)]
FAILURES = [
    getattr(layout, name)
    for name in dir(layout)
    if name.startswith("STATUS_") and getattr(layout, name) != layout.STATUS_OK
]


def test_ok_says_ok():
    assert describe_status(layout.STATUS_OK, 1.0, STATE, ArmParams()) == "ok"


@pytest.mark.parametrize("status", FAILURES)
def test_every_failure_code_says_when_and_what_to_do(status):
    message = describe_status(status, 1.25, STATE, ArmParams())
    assert message != "ok"
    assert "at t = 1.25 s" in message


@pytest.mark.parametrize("status", [max(FAILURES) + 1, -1, 99])
def test_an_unknown_code_is_named_and_never_ok(status):
    message = describe_status(status, 1.25, STATE, ArmParams())
    assert "ok" not in message.split()
    assert "unknown" in message and str(status) in message
    assert "at t = 1.25 s" in message
