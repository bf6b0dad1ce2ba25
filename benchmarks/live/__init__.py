"""The parts of bench_live.py, the benchmark of the live engine and the browser app.

- `engine_cpu`: table 1, CPU of the engine thread per simulated second,
  against fixed-step RK4;
- `downloads`: table 2, downloading a full recording while the arm runs at 1x;
- `startup`: table 3, start-up of ``python -m octarm_app --port 0``;
- `clients`: table 4, protocol-level browsers agreeing after concurrent edits.

This module holds what they share: the default preset in a running engine,
commands posted and checked, and the start-up limits.
"""

from __future__ import annotations

import contextlib

STARTUP_TIMEOUT = 900.0  # [s]; a cold start compiles every kernel
STARTUP_TARGET = 1.5  # [s] from process start to "arm live" with a warm cache
COLD_TARGET = 8.0  # [s] the same with an empty cache (a first start compiles)
COLD_CONTROLLERS_TARGET = 15.0  # [s] from process start to the controllers ready, empty cache


def default_preset():
    from octarm_app.io.presets import DEFAULT_PRESET, load_preset

    return load_preset(DEFAULT_PRESET)


@contextlib.contextmanager
def running_engine():
    """A started `SimEngine` of the default preset, stopped on the way out."""
    from octarm_app.live import engine as eng

    engine = eng.SimEngine(default_preset())
    engine.start()
    try:
        yield engine
    finally:
        engine.stop()


def post_all(engine, *commands) -> None:
    """Post commands, wait until applied, and fail loudly if the engine refused one."""
    before = engine.snapshot().notice_seq
    seq = 0
    for command in commands:
        seq = engine.post(command)
    if not engine.wait_applied(seq, 30.0):
        raise RuntimeError(f"engine did not apply {commands} within 30 s")
    snap = engine.snapshot()
    if snap.notice_seq != before:
        raise RuntimeError(f"engine refused a command: {snap.notice}")
