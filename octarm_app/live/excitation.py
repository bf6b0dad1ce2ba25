"""A chosen vibration mode made visible: the state that starts the arm swinging in that mode's shape.

`mode_excitation` finds the static pose of the live arm under the inputs it
is applying now (`equilibrium`, from its current pose), and returns the
`SetState` command that puts the arm at rest at that pose plus a small
multiple of the mode's shape (`modes`): released there, the arm swings in
that shape at that mode's frequency, decaying at its damping. It runs in the
caller's thread (the app's GUI callback), never in the engine's.
"""

from __future__ import annotations

import numpy as np

from ..core.equilibrium import NoEquilibriumError, equilibrium
from ..core.modes import modes
from ..core.params import ArmParams
from .commands import SetState
from .inputs import EXCITE_MODE, InvalidCommandError

MAX_LENGTH_CHANGE = 0.02  # [m] largest change of a section length in the excited shape
MAX_ANGLE_CHANGE = 0.2  # [rad] largest change of a bending angle k_i d_i in the excited shape


def mode_excitation(params: ArmParams, q, tau, mode: object) -> SetState:
    """SetState to (q_eq + a phi_mode, 0): the equilibrium under ``tau`` plus the mode's shape.

    ``mode`` is one of `EXCITE_MODE`'s options ("1" is the lowest frequency).
    The amplitude ``a`` makes the largest length change `MAX_LENGTH_CHANGE`
    or the largest bending-angle change `MAX_ANGLE_CHANGE`, whichever comes
    first. InvalidCommandError (with the reason) if ``mode`` is not offered,
    no equilibrium holds under ``tau``, or the shape would leave the domain.
    """
    index = int(EXCITE_MODE.check(mode)) - 1
    try:
        eq = equilibrium(params, tau, q_guess=q)
    except NoEquilibriumError as exc:
        raise InvalidCommandError(f"no mode to excite: {exc}") from None
    except ValueError as exc:  # the current pose is outside the domain
        raise InvalidCommandError(f"no mode to excite: {exc}") from None
    shape = modes(params, eq.q).shapes[:, index]
    lengths = float(np.max(np.abs(shape[:3])))
    angles = float(np.max(np.abs(shape[3:] * eq.q[:3])))
    scale = min(
        MAX_LENGTH_CHANGE / lengths if lengths > 0 else np.inf,
        MAX_ANGLE_CHANGE / angles if angles > 0 else np.inf,
    )
    start = eq.q + scale * shape
    if not np.all(start[:3] > params.min_length):
        raise InvalidCommandError(f"mode {index + 1}: its shape would take a section below min_length")
    return SetState(tuple(float(x) for x in start), (0.0,) * 6)
