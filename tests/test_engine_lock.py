"""The engine's lock is never held while physics integrates: viewers wait for no Step."""

from __future__ import annotations

import threading

import pytest

from octarm_app.io.presets import load_preset
from octarm_app.kernels import control as kc
from octarm_app.kernels import integrators as ki
from octarm_app.live import engine as eng

READER_SECONDS = 2.0  # [s] how long the reader may take; a snapshot takes microseconds


def snapshot_while_integrating(engine: eng.SimEngine, module, name: str, monkeypatch) -> list[bool]:
    """Replace the kernel ``module.name`` by one that, on its first call, takes a snapshot from another
    thread and notes whether it returned; the kernel runs on the engine thread."""
    real = getattr(module, name)
    returned: list[bool] = []

    def kernel_with_a_reader(*args):
        if not returned:
            reader = threading.Thread(target=engine.snapshot, daemon=True)
            reader.start()
            reader.join(READER_SECONDS)
            returned.append(not reader.is_alive())
        return real(*args)

    monkeypatch.setattr(module, name, kernel_with_a_reader)
    return returned


@pytest.mark.parametrize("mode", ["manual", "tip_impedance"])
def test_a_snapshot_does_not_wait_for_a_step(mode, monkeypatch):
    """While a Step integrates (open loop or under a controller), a viewer's snapshot returns at once."""
    engine = eng.SimEngine(load_preset("octarm_interactive"))
    engine._apply(eng.SetControlMode(mode))
    module, name = (ki, "dp54_advance") if mode == "manual" else (kc, "controlled_advance")
    returned = snapshot_while_integrating(engine, module, name, monkeypatch)
    engine.start()
    try:
        seq = engine.post(eng.Step())
        assert engine.wait_applied(seq, timeout=READER_SECONDS + 5.0)
    finally:
        engine.stop()
    assert returned == [True], "a snapshot waited for the Step's integration"
    assert engine.snapshot().t == pytest.approx(eng.STEP_SECONDS)
