"""Text of the live readouts panel (a pure function of an engine snapshot)."""

from __future__ import annotations

import math

from ..core.control import CONTROLLER_LABELS
from ..kernels.layout import K_OUT_OF_REACH, K_SATURATED, K_TIP_ERROR
from ..live.engine import PHYSICS_DT, RECORD_EVERY, Snapshot
from ..live.inputs import PYTHON_MODE


def _vec(values, fmt: str = "{:+.4f}") -> str:
    return " ".join(fmt.format(float(v)) for v in values)


def format_readouts(snap: Snapshot) -> str:
    """Markdown table: time, real-time factor, state, tip, energies and the model checks."""
    rows = [
        ("simulated time", f"{snap.t:.3f} s"),
        (
            "real-time factor",
            f"{snap.realtime_factor:.2f}x (speed {snap.speed:g}x)" if snap.running else "paused",
        ),
        ("d1 d2 d3 [m]", _vec(snap.q[:3])),
        ("k1 k2 k3 [1/m]", _vec(snap.q[3:])),
        ("d' [m/s]", _vec(snap.qd[:3], "{:+.2e}")),
        ("k' [1/(m s)]", _vec(snap.qd[3:], "{:+.2e}")),
        ("tau 1-3 [N]", _vec(snap.tau[:3], "{:+.3g}")),
        ("tau 4-6 [N m^2]", _vec(snap.tau[3:], "{:+.3g}")),
    ]
    d = snap.diagnostics
    if d is not None:
        rows += [
            ("tip x, z [m]; heading", f"{d.tip[0]:+.4f}, {d.tip[1]:+.4f}; {math.degrees(d.tip[2]):+.1f} deg"),
            ("kinetic / potential [J]", f"{d.kinetic_energy:.4e} / {d.potential_energy:.4e}"),
            ("det M", f"{d.det_mass_matrix:.4e}"),
            ("skew residual of M' - 2V", f"{d.skew_residual:.1e}"),
            ("natural frequencies 1-3 [Hz]", format_frequencies(d.natural_frequencies)),
        ]
    if snap.target is not None:
        rows.append(("control", format_control(snap).replace("**", "")))
    if snap.params.obstacles:
        rows.append(("contact", format_contact(snap)))
    if snap.world.pull is not None:
        rows.append(("pull", format_pull(snap)))
    rate = 1.0 / (RECORD_EVERY * PHYSICS_DT)
    recording = f"{snap.recorded:,} / {snap.recorder_capacity:,} samples at {rate:g} Hz"
    if snap.recorder_dropped:
        recording += f" (full: oldest {snap.recorder_dropped:,} dropped)"
    rows.append(("recording", recording))
    if snap.failure:
        rows.append(("stopped", snap.failure))
    body = "\n".join(f"| {name} | {value} |" for name, value in rows)
    return "| | |\n|---|---|\n" + body


def format_frequencies(frequencies) -> str:
    """The lowest natural frequencies of the arm held at its pose; "unstable" for a NaN one."""
    return " ".join(f"{f:.3g}" if math.isfinite(f) else "unstable" for f in frequencies) or "-"


def format_status(snap: Snapshot) -> str:
    """One line for the Run folder: whether the simulation runs, at what speed, or why it stopped."""
    if snap.failure:
        return f"**■ Stopped** at t = {snap.t:.3f} s: {snap.failure}. Press **Reset** to start again."
    if not snap.running:
        return f"**⏸ Paused** at t = {snap.t:.3f} s. Press **Play** to run."
    speed = "unpaced" if math.isinf(snap.speed) else f"speed {snap.speed:g}x"
    return f"**▶ Running**: t = {snap.t:.2f} s, {snap.realtime_factor:.2f}x real time ({speed})"


def format_control(snap: Snapshot) -> str:
    """One line for the Control folder: the law, the target, how far the tip is, and any warning."""
    if snap.target is None or snap.control is None:
        if snap.controllers_compiling:
            return "**Manual**: the torque sliders drive the arm. Compiling the controllers (first start)..."
        return "**Manual**: the torque sliders drive the arm. Choose a mode to control the tip."
    name = CONTROLLER_LABELS.get(snap.control_mode, snap.control_mode)
    if snap.control_mode == PYTHON_MODE:
        name = f"Python controller {snap.python_controller}"
    x, z = snap.target
    line = f"**{name}**: target ({x:+.4f}, {z:+.4f}) m"
    error = float(snap.control[K_TIP_ERROR])
    if math.isfinite(error):
        line += f", tip error {1e3 * error:.2f} mm"
    if snap.control[K_OUT_OF_REACH] == 1.0:
        line += ". **⚠ Target out of reach**: the tip holds the nearest pose it can"
    elif snap.control[K_SATURATED] == 1.0:
        line += ". Torques at their limits (the slider ranges)"
    return line


def format_contact(snap: Snapshot) -> str:
    """Each obstacle's contact force on the arm [N] and its points in contact (the arrows' scale)."""
    cells = []
    contact = snap.world.contact
    for o, obstacle in enumerate(snap.params.obstacles):
        name = "floor/wall" if obstacle.kind == "plane" else "disc"
        if o < contact.shape[0] and contact[o, 2] > 0:
            force = math.hypot(contact[o, 0], contact[o, 1])
            cells.append(f"{o + 1} {name}: {force:.3g} N, {int(contact[o, 2])} pts")
        else:
            cells.append(f"{o + 1} {name}: free")
    return "; ".join(cells) + " (arrows 1 cm/N)"


def format_pull(snap: Snapshot) -> str:
    """The pull: its point (section, u), the anchor and the force [N]."""
    pull = snap.world.pull
    assert pull is not None
    fx, fz = pull.force
    return (
        f"section {pull.section + 1} u = {pull.u:.2f} to ({pull.anchor[0]:+.3f}, {pull.anchor[1]:+.3f}) m: "
        f"{pull.magnitude:.3g} N ({fx:+.3g}, {fz:+.3g}), {snap.pull_stiffness:g} N/m"
    )
