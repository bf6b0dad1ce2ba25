"""The inputs of a run at time t, from its schedule table: the six torques and the scheduled point forces.

A schedule table (`octarm_app.core.schedule.Schedule.table`, rows of
`layout.N_COLS`) holds one row per segment. Rows of channels 0-5 are the
torques tau_1..tau_6; a row of channel ``layout.LOAD_CHANNEL + 2 r + c`` drives
component c (0: F_x, 1: F_z) of point force r (`octarm_app.core.loads.PointForce`
with a schedule, docs/world.md "Loads"). The point forces live in the
parameter vector: `inputs_at` writes the force in effect at t into each load's
row (its constant part plus its segments), so the kernels that apply the
forces read them where they always do.
"""

import math

from ._jit import inlined_kernel, kernel
from .layout import (
    COL_AMPLITUDE,
    COL_CHANNEL,
    COL_END,
    COL_END_VALUE,
    COL_FREQUENCY,
    COL_KIND,
    COL_PHASE,
    COL_RISE,
    COL_START,
    COL_VALUE,
    KIND_RAMP,
    KIND_SINE,
    KIND_SMOOTH_PULSE,
    LOAD_CHANNEL,
    LOAD_CONSTANT,
    LOAD_FORCE,
    LOAD_SIZE,
    N_DOF,
    P_LOADS,
    P_N_LOADS,
)


@inlined_kernel
def segment_active(table, r, t, left):
    """True if row r's window holds t: [start, end), or (start, end] with ``left``."""
    start = table[r, COL_START]
    end = table[r, COL_END]
    return (start < t <= end) if left else (start <= t < end)


@inlined_kernel
def segment_value(table, r, t):
    """The value of row r's segment at time t [s] (t inside its window)."""
    start = table[r, COL_START]
    end = table[r, COL_END]
    kind = int(table[r, COL_KIND])
    value = table[r, COL_VALUE]
    if kind == KIND_RAMP:
        value += (table[r, COL_END_VALUE] - value) * (t - start) / (end - start)
    elif kind == KIND_SINE:
        phase = 2.0 * math.pi * table[r, COL_FREQUENCY] * (t - start) + table[r, COL_PHASE]
        value += table[r, COL_AMPLITUDE] * math.sin(phase)
    elif kind == KIND_SMOOTH_PULSE:
        rise = table[r, COL_RISE]
        x = min((t - start) / rise, (end - t) / rise, 1.0) if rise > 0.0 else 1.0
        value *= x * x * (3.0 - 2.0 * x)
    return value


@kernel
def tau_at(t, table, tau, left):
    """Fill tau (6) with the torques at time t [s]: each segment acts on [start, end).

    With ``left`` the limit from the left is taken instead (windows (start, end]):
    the input that a step ending at t has seen, which its last stage must use.
    Rows of the point forces' channels are skipped (`inputs_at` applies them).
    """
    for j in range(N_DOF):
        tau[j] = 0.0
    for r in range(table.shape[0]):
        channel = int(table[r, COL_CHANNEL])
        if channel < N_DOF and segment_active(table, r, t, left):
            tau[channel] += segment_value(table, r, t)


@inlined_kernel
def inputs_at(t, table, tau, left, pvec):
    """`tau_at`, and each point force of ``pvec`` set to its value at t: constant part plus segments [N]."""
    for j in range(N_DOF):
        tau[j] = 0.0
    for r in range(int(pvec[P_N_LOADS])):
        row = P_LOADS + r * LOAD_SIZE
        pvec[row + LOAD_FORCE] = pvec[row + LOAD_CONSTANT]
        pvec[row + LOAD_FORCE + 1] = pvec[row + LOAD_CONSTANT + 1]
    for r in range(table.shape[0]):
        if not segment_active(table, r, t, left):
            continue
        channel = int(table[r, COL_CHANNEL])
        if channel < N_DOF:
            tau[channel] += segment_value(table, r, t)
        else:
            load, component = divmod(channel - LOAD_CHANNEL, 2)
            pvec[P_LOADS + load * LOAD_SIZE + LOAD_FORCE + component] += segment_value(table, r, t)
