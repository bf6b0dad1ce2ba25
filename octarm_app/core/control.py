"""Model-based controllers: `JointPD`, `ComputedTorque`, `TipImpedance` (docs/control.md).

A controller is a frozen description of a law and its target; `simulate`
takes one where it takes ``tau``, a preset's ``[controller]`` table decodes
into one, and the browser app's Control folder builds one. `control_vector`
turns it into the flat vector the Numba kernels of `kernels.control` read;
the gains there are derived from the model at the controller's posture, so
one bandwidth ``omega`` [rad/s] and damping ratio ``zeta`` work for every arm.

Targets: a tip point ``target = (x, z)`` [m], a tip ``path`` (a `Circle`), or
(joint-space laws only) a set point ``q_target``. Torques are clipped to
``tau_limit`` (the app and presets use `Preset.torque_limits`: the sliders' ranges unless the
controller sets its own).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Annotated, Literal, get_args

import numpy as np
from msgspec import Meta

from ..kernels import arm, layout
from .limits import short_section, short_section_message
from .loads import PointForce, scheduled_inputs
from .params import ArmParams, FieldError, NonNegative, Positive, Vec2, Vec6, Vec6Positive

ControllerKind = Literal["joint_pd", "computed_torque", "tip_impedance"]
CONTROLLER_KINDS: tuple[str, ...] = get_args(ControllerKind)
CONTROLLER_KIND_CODES = {
    "joint_pd": layout.CTRL_JOINT_PD,
    "computed_torque": layout.CTRL_COMPUTED_TORQUE,
    "tip_impedance": layout.CTRL_TIP_IMPEDANCE,
}
CONTROLLER_LABELS: dict[str, str] = {
    "joint_pd": "joint PD",
    "computed_torque": "computed torque",
    "tip_impedance": "tip impedance",
}
"""What the browser app calls each law (its mode menu, its status lines)."""

DEFAULT_OMEGA = 20.0  # [rad/s] closed-loop bandwidth
DEFAULT_ZETA = 1.0  # damping ratio
OMEGA_MAX = 1000.0  # [rad/s] largest bandwidth (omega, reference_omega, posture_omega) a controller accepts
ZETA_MAX = 10.0  # largest damping ratio a controller accepts
SAMPLED_OMEGA_RANGE = (1.0, 100.0)
"""[rad/s] The bandwidths every law holds at 1 kHz sampling on every shipped arm, with any damping
ratio of `SAMPLED_ZETA_RANGE` (tests/test_control.py runs the corners): the browser app's slider."""
SAMPLED_ZETA_RANGE = (0.1, 3.0)
"""The damping ratios of that box: the browser app's slider."""
DEFAULT_BEND = math.pi / 2  # [rad] the reference bends a section of the posture's length by at most this
REFERENCE_LENGTH_MARGIN = 2.0
"""The reference's lengths stay at or above this times ``min_length``: the arm lags and overshoots the
reference, and a section reaching ``min_length`` stops the run (`reference_length_floor`)."""


@dataclass(frozen=True, kw_only=True)
class Circle:
    """A tip path: the circle through ``center`` [m] of ``radius`` [m], once per ``period`` [s].

    Counter-clockwise in the x-z plane (from +x toward +z); at t = 0 the
    target is at angle ``phase`` [rad] from the centre.
    """

    kind: Annotated[Literal["circle"], Meta(description="the path's shape")] = "circle"
    center: Annotated[Vec2, Meta(description="2 numbers [x, z in m]")]
    radius: Annotated[Positive, Meta(description="a number > 0 [m]")]
    period: Annotated[Positive, Meta(description="a number > 0 [s]")]
    phase: Annotated[float, Meta(description="a number [rad]")] = 0.0

    def __post_init__(self) -> None:
        for name in ("radius", "period"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise FieldError(name, f"{name} must be a finite number > 0, got {value!r}")
        _check_vec("center", self.center, 2)
        if not math.isfinite(self.phase):
            raise FieldError("phase", f"phase must be finite, got {self.phase}")

    def at(self, t) -> np.ndarray:
        """The target at time(s) t [s]: array (..., 2) of x, z [m]."""
        a = 2.0 * np.pi * np.asarray(t, dtype=float) / self.period + self.phase
        return np.stack(
            [self.center[0] + self.radius * np.cos(a), self.center[1] + self.radius * np.sin(a)], -1
        )


def _check_vec(name: str, value, n: int) -> None:
    if value is None:
        return
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise FieldError(name, f"{name} must be {n} finite numbers, got {value!r}")


_VECTOR_FIELDS = (("target", 2), ("q_target", 6), ("posture", 6), ("length_range", 2), ("tau_limit", 6))


@dataclass(frozen=True, kw_only=True)
class Controller:
    """A controller: its law (``kind``), its target, and its tuning (all SI units).

    Use the subclasses `JointPD`, `ComputedTorque` and `TipImpedance`; this class
    is what a preset's ``[controller]`` table decodes into.
    """

    kind: Annotated[ControllerKind, Meta(description="the control law")]
    target: Annotated[Vec2, Meta(description="the tip target, 2 numbers [x, z in m]")] | None = None
    path: Annotated[Circle, Meta(description="a tip path table")] | None = None
    q_target: Annotated[Vec6, Meta(description="a joint set point, 6 numbers [m x3, 1/m x3]")] | None = None
    omega: Annotated[Positive, Meta(le=OMEGA_MAX, description="the closed-loop bandwidth [rad/s]")] = (
        DEFAULT_OMEGA
    )
    zeta: Annotated[Positive, Meta(le=ZETA_MAX, description="the damping ratio")] = DEFAULT_ZETA
    posture: Annotated[Vec6, Meta(description="the redundancy's rest shape [m x3, 1/m x3]")] | None = None
    length_range: Annotated[Vec2, Meta(description="[min, max] of the reference's lengths [m]")] | None = None
    curvature_max: Annotated[Positive, Meta(description="largest |k_i| of the reference [1/m]")] | None = None
    tau_limit: Annotated[Vec6Positive, Meta(description="6 torque limits > 0 [N x3, N m^2 x3]")] | None = None
    reference_omega: Annotated[
        Positive, Meta(le=OMEGA_MAX, description="the reference's bandwidth [rad/s]")
    ] = 5.0
    posture_omega: Annotated[
        NonNegative, Meta(le=OMEGA_MAX, description="the posture's bandwidth [rad/s]")
    ] = 2.0
    reference_accel: Annotated[Positive, Meta(description="the reference tip's top accel. [m/s^2]")] = 2.0
    dls_damping: Annotated[Positive, Meta(description="damping of the least squares [m]")] = 0.005
    reach_tolerance: Annotated[Positive, Meta(description="out-of-reach distance [m]")] = 1e-3
    antiwindup_time: Annotated[Positive, Meta(description="anti-windup time constant [s]")] = 0.05

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_KINDS:
            raise FieldError("kind", f"kind must be one of {CONTROLLER_KINDS}, got {self.kind!r}")
        for name, n in _VECTOR_FIELDS:
            _check_vec(name, getattr(self, name), n)
        given = [name for name in ("target", "path", "q_target") if getattr(self, name) is not None]
        allowed = "target or path" if self.kind == "tip_impedance" else "target, path or q_target"
        if len(given) != 1:
            which = " and ".join(given) if given else "none"
            raise FieldError(
                given[-1] if given else "target", f"{self.kind} needs exactly one of {allowed}, got {which}"
            )
        if self.kind == "tip_impedance" and self.q_target is not None:
            raise FieldError("q_target", "tip_impedance follows a tip target or path, not q_target")
        if self.path is not None and not isinstance(self.path, Circle):
            raise FieldError("path", f"path must be a Circle, got {type(self.path).__name__}")
        for name in (
            "omega", "zeta", "reference_omega", "reference_accel", "dls_damping", "reach_tolerance",
            "antiwindup_time",
        ):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise FieldError(name, f"{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.posture_omega) and self.posture_omega >= 0):
            raise FieldError("posture_omega", f"posture_omega must be >= 0, got {self.posture_omega!r}")
        if self.tau_limit is not None and min(self.tau_limit) <= 0:
            raise FieldError("tau_limit", f"tau_limit must be 6 numbers > 0, got {self.tau_limit!r}")
        if self.length_range is not None and not 0 < self.length_range[0] < self.length_range[1]:
            raise FieldError("length_range", f"length_range must be [min, max] with 0 < min < max [m], "
                             f"got {list(self.length_range)}")  # fmt: skip
        k_max = self.curvature_max
        if k_max is not None and not (math.isfinite(k_max) and k_max > 0):
            raise FieldError("curvature_max", f"curvature_max must be > 0, got {k_max!r}")

    def replace(self, **changes) -> Controller:
        """A copy with some fields changed (checked again); ``kind`` may change too."""
        fields = {**asdict(self), "path": self.path, **changes}
        kind = fields.pop("kind")
        return CONTROLLER_CLASSES[kind](**fields)

    def to_dict(self) -> dict:
        """Plain data (JSON-ready): what a CSV sidecar records."""
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items() if v is not None}
        if self.path is not None:
            out["path"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self.path).items()}
        return out

    def target_at(self, t) -> np.ndarray | None:
        """The tip target at time(s) t [s], (..., 2) [m]; None for a joint set point."""
        if self.path is not None:
            return self.path.at(t)
        if self.target is not None:
            return np.broadcast_to(np.asarray(self.target, dtype=float), np.shape(t) + (2,))
        return None


@dataclass(frozen=True, kw_only=True)
class JointPD(Controller):
    """Set-point regulation in q: PD plus compensation of the damping, springs and gravity (docs/control.md).

    tau = Kp (q_r - q) + Kd (q_r' - q') + D q' + K (q - q_rest) + G(q), with
    Kp = omega^2 M(posture), Kd = 2 zeta omega M(posture) (constant): near the
    posture every coordinate is a second-order system of bandwidth omega [rad/s]
    and damping ratio zeta. With a tip target, q_r follows it by inverse kinematics.
    """

    kind: ControllerKind = field(default="joint_pd", init=False)


@dataclass(frozen=True, kw_only=True)
class ComputedTorque(Controller):
    """Tracking of q_r(t) by inverse dynamics with the model's M, V, D, K, G (docs/control.md).

    tau = M (q_r'' + 2 zeta omega (q_r' - q') + omega^2 (q_r - q)) + V q' + D q' + K (q - q_rest) + G.
    """

    kind: ControllerKind = field(default="computed_torque", init=False)


@dataclass(frozen=True, kw_only=True)
class TipImpedance(Controller):
    """Impedance of the tip position (x, z): a Cartesian spring-damper plus compensation.

    tau = J^T Lam (a_tip - J' q' - J a_q) + M a_q + V q' + D q' + K (q - q_rest) + G, with
    a_tip = p_r'' + 2 zeta omega (p_r' - p') + omega^2 (p_r - p) (the tip a spring-damper
    of stiffness omega^2 Lam about p_r = p(q_r)), a_q the posture's acceleration toward
    q_r, acting only in the null space of J, and Lam = (J M^-1 J^T)^-1 the tip's
    inertia, damped near singularities (docs/control.md).
    """

    kind: ControllerKind = field(default="tip_impedance", init=False)


CONTROLLER_CLASSES: dict[str, type[Controller]] = {
    "joint_pd": JointPD,
    "computed_torque": ComputedTorque,
    "tip_impedance": TipImpedance,
}


def make_controller(kind: str, **fields) -> Controller:
    """A controller of ``kind`` ("joint_pd", "computed_torque", "tip_impedance") with these fields."""
    if kind not in CONTROLLER_CLASSES:
        raise FieldError("kind", f"kind must be one of {CONTROLLER_KINDS}, got {kind!r}")
    return CONTROLLER_CLASSES[kind](**fields)


def control_vector(controller: Controller, params: ArmParams, q0, tau_limit=None) -> np.ndarray:
    """The flat parameter vector (`layout.C_*`) of ``controller`` for this arm.

    Parameters
    ----------
    controller : Controller
    params : ArmParams
        The arm: the gains are scaled by its mass matrix at the posture.
    q0 : array_like, shape (6,)
        The posture when ``controller.posture`` is None (the run's initial q).
    tau_limit : array_like of 6 numbers > 0, optional
        Used when ``controller.tau_limit`` is None; None there too: no limit.
    """
    c = np.zeros(layout.C_SIZE)
    # A writable copy: a read-only array (a preset's q0) would compile the kernels a second time.
    posture = np.array(controller.posture if controller.posture is not None else q0, dtype=float)
    if posture.shape != (6,):
        raise FieldError("posture", f"posture must be 6 numbers, got {posture}")
    short = short_section(posture, params.min_length)
    if short is not None:
        raise FieldError(
            "posture", "posture: " + short_section_message(posture, short, "min_length", params.min_length)
        )
    problem = length_range_problem(controller.length_range, params.min_length)
    if problem is not None:
        raise FieldError("length_range", problem)
    M = np.empty((6, 6))
    h = np.empty(6)
    G = np.empty(6)
    arm.arm_terms(posture, np.zeros(6), params.to_vector(), M, h, G)
    ell = float(posture[:3].mean())
    c[layout.C_KIND] = CONTROLLER_KIND_CODES[controller.kind]
    if controller.path is not None:
        c[layout.C_TARGET_KIND] = layout.TARGET_CIRCLE
        c[layout.C_TARGET : layout.C_TARGET + 2] = controller.path.center
        c[layout.C_RADIUS] = controller.path.radius
        c[layout.C_PERIOD] = controller.path.period
        c[layout.C_PHASE] = controller.path.phase
    elif controller.target is not None:
        c[layout.C_TARGET_KIND] = layout.TARGET_POINT
        c[layout.C_TARGET : layout.C_TARGET + 2] = controller.target
    else:
        c[layout.C_TARGET_KIND] = layout.TARGET_JOINT
        c[layout.C_Q_TARGET : layout.C_Q_TARGET + 6] = controller.q_target
    c[layout.C_POSTURE : layout.C_POSTURE + 6] = posture
    c[layout.C_SCALE : layout.C_SCALE + 6] = [ell, ell, ell, 1 / ell, 1 / ell, 1 / ell]
    c[layout.C_M_POSTURE : layout.C_M_POSTURE + 36] = M.ravel()
    c[layout.C_OMEGA] = controller.omega
    c[layout.C_ZETA] = controller.zeta
    limit = controller.tau_limit if controller.tau_limit is not None else tau_limit
    c[layout.C_TAU_LIMIT : layout.C_TAU_LIMIT + 6] = np.inf if limit is None else np.asarray(limit, float)
    lo, hi = controller.length_range or default_length_range(params, posture)
    c[layout.C_LENGTH_MIN] = lo
    c[layout.C_LENGTH_MAX] = hi
    c[layout.C_CURVATURE_MAX] = controller.curvature_max or DEFAULT_BEND / float(posture[:3].max())
    c[layout.C_REF_OMEGA] = controller.reference_omega
    c[layout.C_NULL_OMEGA] = controller.posture_omega
    c[layout.C_REF_ACCEL] = controller.reference_accel
    c[layout.C_DLS] = controller.dls_damping
    c[layout.C_REACH_TOL] = controller.reach_tolerance
    c[layout.C_ANTIWINDUP] = controller.antiwindup_time
    return c


def reference_length_floor(min_length: float) -> float:
    """The shortest length [m] the reference may give a section of an arm with this ``min_length`` [m]."""
    return REFERENCE_LENGTH_MARGIN * min_length


def length_range_problem(length_range, min_length: float) -> str | None:
    """What is wrong with a controller's ``length_range`` [m] on an arm with this ``min_length`` [m]; None
    if nothing (or if it is None: the default range always keeps the floor)."""
    if length_range is None:
        return None
    floor = reference_length_floor(min_length)
    if not length_range[0] >= floor:
        return (
            f"length_range[0] = {length_range[0]} m must be >= {REFERENCE_LENGTH_MARGIN:g} x min_length "
            f"= {floor:g} m (the arm lags the reference and stops at min_length)"
        )
    return None


def default_length_range(params: ArmParams, posture) -> tuple[float, float]:
    """Where the reference keeps the lengths unless told [m]: half to one and a half times the posture's,
    and never below `reference_length_floor`."""
    d = np.asarray(posture, dtype=float)[:3]
    return max(0.5 * float(d.min()), reference_length_floor(params.min_length)), 1.5 * float(d.max())


def held_torque_table(loads: tuple[PointForce, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Scratch for `kernels.control.controlled_advance`: a schedule table and a read-only view of it.

    Its first 6 rows are the held torque's (the kernel writes them); the rows of the scheduled point
    forces of ``loads`` follow, so that they act in the closed loop as in an open-loop run.
    """
    torque = np.zeros((6, layout.N_COLS))
    table = np.array(scheduled_inputs(torque, np.empty(0), loads)[0])
    view = table.view()
    view.setflags(write=False)
    return table, view


def new_state() -> np.ndarray:
    """A controller state (`layout.S_*`) that initialises itself on the first step."""
    return np.zeros(layout.S_SIZE)
