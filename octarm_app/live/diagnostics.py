"""The live arm's diagnostics (det M, skew residual, energies), refreshed a few times a second.

They cost a complex-step evaluation of the mass matrix, so the engine thread
computes them every `DIAGNOSTICS_SECONDS` of wall time, or at once after a
change that makes the shown values wrong (parameters, state, reset). They
are computed outside the engine's lock and published under it.
"""

from __future__ import annotations

import math
import threading
import time

from ..core.checks import diagnostics_at
from .state import LiveState

DIAGNOSTICS_SECONDS = 0.2  # [s] wall-clock period of det M, skew residual, energies

# Set while a first start compiles the diagnostics' kernels after the arm went live (`warmup`): meanwhile
# the engine shows none rather than stall physics for the compile.
DIAGNOSTICS_COMPILING = threading.Event()


class DiagnosticsClock:
    """When the diagnostics were last computed; `update` computes them when they are due."""

    def __init__(self) -> None:
        self._last = -math.inf  # [s] monotonic time of the last computation

    def update(
        self, state: LiveState, lock: threading.RLock, force: bool = False, wait: bool = False
    ) -> None:
        """Compute the diagnostics of the state now if `DIAGNOSTICS_SECONDS` have passed (or ``force``).

        While `DIAGNOSTICS_COMPILING` is set nothing is computed (the engine thread must not wait for
        the compile), unless ``wait``: then the call waits for it (an engine built outside the app).
        """
        now = time.monotonic()
        if DIAGNOSTICS_COMPILING.is_set() and not wait:
            return
        if not force and now - self._last < DIAGNOSTICS_SECONDS:
            return
        self._last = now
        diag = diagnostics_at(state.y[:6], state.y[6:], state.params)
        if diag is not None:  # at the edge of the domain the last values stay
            with lock:
                state.diagnostics = diag
