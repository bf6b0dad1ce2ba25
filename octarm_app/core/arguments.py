"""The checks of the model functions' arguments: 6 finite numbers, a configuration with every section
longer than ``min_length`` (`core.limits`). `model` and `sim.simulate` take their arguments through these.
"""

from __future__ import annotations

import numpy as np

from .limits import short_section, short_section_message


def vector6(name: str, value) -> np.ndarray:
    """``value`` as 6 finite floats.

    Parameters
    ----------
    name : str
        The argument's name, which the error message gives.
    value : array_like
        Six numbers, in the units of the quantity they stand for.

    Returns
    -------
    numpy.ndarray, shape (6,)
        A new float array.

    Raises
    ------
    ValueError
        If ``value`` is not 6 numbers or an entry is not finite; the message
        names ``name`` (and the first entry that is not finite).
    """
    try:
        x = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 6 numbers, got {value!r}") from None
    if x.shape != (6,):
        raise ValueError(f"{name} must have shape (6,), got {x.shape}")
    bad = ~np.isfinite(x)
    if bad.any():
        raise ValueError(f"{name} must be finite; entry {int(np.argmax(bad))} is {x[bad][0]}")
    return x


def check_configuration(q, min_length: float, name: str = "q") -> np.ndarray:
    """``q`` as a valid configuration [d1, d2, d3, k1, k2, k3].

    Parameters
    ----------
    q : array_like, shape (6,)
        Section lengths d1, d2, d3 [m] and curvatures k1, k2, k3 [1/m].
    min_length : float
        Smallest admissible section length [m]: every d_i must be greater.
    name : str, optional
        The argument's name in error messages (default ``"q"``).

    Returns
    -------
    numpy.ndarray, shape (6,)
        ``q`` as a new float array.

    Raises
    ------
    ValueError
        If ``q`` is not 6 finite numbers, or a section length is not greater
        than ``min_length`` (the message names the section).
    """
    q = vector6(name, q)
    i = short_section(q, min_length)
    if i is not None:
        raise ValueError(f"{name}: {short_section_message(q, i, 'min_length', min_length)}")
    return q
