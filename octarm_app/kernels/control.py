"""Numba kernels of the controllers: a reference generator, three feedback laws, a closed-loop stepper.

A controller is a flat parameter vector ``cvec`` (layout `C_*` in `layout`,
filled by `octarm_app.core.control`) and a state ``cstate`` (`S_*`) carried from
one control step to the next. `control_torque` runs once per physics sample
(1 kHz) and its torque is held until the next sample (zero-order hold), as a
digital controller's would be; `controlled_advance` integrates the closed
loop with RK4 or DP5(4) between samples, `controlled_advance_implicit` with
Rodas4. docs/control.md gives the laws.

The reference. Every law follows a joint-space reference q_r(t) with q_r',
q_r''. For a joint set point it is that set point, at rest. For a tip target
(a point, or a circle in time) it is second-order closed-loop inverse
kinematics on the model's tip Jacobian, in dimensionless coordinates
x = q / scale:
    x_r'' = J~+ (a - J' q_r') + (I - J~+ J~) (w_n^2 (x_posture - x_r) - 2 w_n x_r'),
    a = p_target'' + 2 w_r (p_target' - p_r') + w_r^2 (p_target - p_r),  |a| <= a_max,
with J~ = J diag(scale), p_r = p(q_r), and the damped least-squares inverse
J~+ = J~^T (J~ J~^T + lambda^2 I)^-1, so the straight arm (singular in some
directions) costs nothing special. The reference tip is a critically damped
follower of the target (bandwidth w_r), smooth whatever the user does with
the target, and q_r'' is exact for it (no differencing). q_r stays inside the
length and curvature bounds: a coordinate at its bound stops there and drops
out of the inverse while it pushes outward. A target the bounds keep out of
reach leaves q_r at rest at the reachable pose nearest to it (a fixed point
of the least squares), and the step reports "out of reach" when the
reference is farther than reach_tol, barely moving, and cannot accelerate
toward the target.
"""

import math

import numpy as np

from ._jit import inlined_kernel, kernel
from .arm import arm_terms, cholesky_solve
from .implicit import (
    CLOCK_STEP_NEXT,
    CLOCK_STEP_TAKEN,
    CLOCK_T,
    CLOCK_T_PREV,
    COUNT_ACCEPTED,
    COUNT_BREAK,
    COUNT_JACOBIANS,
    COUNT_REJECTED,
    COUNT_RHS,
    ros_finish,
    ros_step,
)
from .integrators import dp54_advance, rk4_integrate, state_rate, state_status
from .kinematics import tip_bias_acceleration, tip_jacobian
from .layout import (
    C_ANTIWINDUP,
    C_CURVATURE_MAX,
    C_DLS,
    C_KIND,
    C_LENGTH_MAX,
    C_LENGTH_MIN,
    C_M_POSTURE,
    C_NULL_OMEGA,
    C_OMEGA,
    C_PERIOD,
    C_PHASE,
    C_POSTURE,
    C_Q_TARGET,
    C_RADIUS,
    C_REACH_TOL,
    C_REF_ACCEL,
    C_REF_OMEGA,
    C_SCALE,
    C_TARGET,
    C_TARGET_KIND,
    C_TAU_LIMIT,
    C_ZETA,
    COL_CHANNEL,
    COL_END,
    COL_KIND,
    COL_START,
    COL_VALUE,
    CTRL_JOINT_PD,
    CTRL_TIP_IMPEDANCE,
    K_OUT_OF_REACH,
    K_REF,
    K_SATURATED,
    K_TARGET,
    K_TIP_ERROR,
    KIND_CONSTANT,
    N_COLS,
    N_DOF,
    N_STATE,
    P_DAMPING,
    P_REST,
    P_STIFFNESS,
    S_QR,
    S_QRD,
    S_QRDD,
    S_READY,
    S_T,
    S_T_SAT,
    STATUS_NOT_SPD,
    STATUS_OK,
    TARGET_CIRCLE,
    TARGET_JOINT,
)

FLAG_SATURATED = 1
FLAG_OUT_OF_REACH = 2
BOUND_SLACK = 1e-12  # a coordinate this close to its bound counts as on it


@kernel
def target_at(t, cvec):
    """The tip target at time t: (x, z, x', z', x'', z'') [m, m/s, m/s^2]."""
    cx = cvec[C_TARGET]
    cz = cvec[C_TARGET + 1]
    if int(cvec[C_TARGET_KIND]) != TARGET_CIRCLE:
        return cx, cz, 0.0, 0.0, 0.0, 0.0
    r = cvec[C_RADIUS]
    w = 2.0 * math.pi / cvec[C_PERIOD]
    c = math.cos(w * t + cvec[C_PHASE])
    s = math.sin(w * t + cvec[C_PHASE])
    return cx + r * c, cz + r * s, -r * w * s, r * w * c, -r * w * w * c, -r * w * w * s


@kernel
def _dls_inverse(Js, lam2, Js_pinv):
    """Js_pinv (6, 2) = Js^T (Js Js^T + lam2 I)^-1 for Js (2, 6): the damped least-squares inverse."""
    a = lam2
    b = 0.0
    d = lam2
    for j in range(N_DOF):
        a += Js[0, j] * Js[0, j]
        b += Js[0, j] * Js[1, j]
        d += Js[1, j] * Js[1, j]
    det = a * d - b * b
    for j in range(N_DOF):
        Js_pinv[j, 0] = (d * Js[0, j] - b * Js[1, j]) / det
        Js_pinv[j, 1] = (a * Js[1, j] - b * Js[0, j]) / det


@kernel
def _project_out(Js, Js_pinv, x):
    """x -= Js_pinv (Js x): remove from x (6) what the task sees (Js_pinv = `_dls_inverse` of Js)."""
    v0 = 0.0
    v1 = 0.0
    for j in range(N_DOF):
        v0 += Js[0, j] * x[j]
        v1 += Js[1, j] * x[j]
    for j in range(N_DOF):
        x[j] -= Js_pinv[j, 0] * v0 + Js_pinv[j, 1] * v1


@kernel
def _at_bound(j, value, rate, cvec):
    """True if reference coordinate j sits on its bound and its rate pushes it outward."""
    if j < 3:
        lo = cvec[C_LENGTH_MIN] + BOUND_SLACK
        hi = cvec[C_LENGTH_MAX] - BOUND_SLACK
    else:
        hi = cvec[C_CURVATURE_MAX] - BOUND_SLACK
        lo = -hi
    return (value <= lo and rate < 0.0) or (value >= hi and rate > 0.0)


@kernel
def _clamp_reference(qr, cvec):
    for j in range(3):
        qr[j] = min(max(qr[j], cvec[C_LENGTH_MIN]), cvec[C_LENGTH_MAX])
    kmax = cvec[C_CURVATURE_MAX]
    for j in range(3, N_DOF):
        qr[j] = min(max(qr[j], -kmax), kmax)


@kernel
def reference_step(t, q, cvec, cstate, J):
    """Advance the reference to time t (state in cstate); returns (target x, z [m], out of reach).

    On the first call it starts at rest at the measured q (a tip target) or at
    the set point. After the call J (3, 6) holds J(q_r).
    """
    qr = cstate[S_QR : S_QR + N_DOF]
    qrd = cstate[S_QRD : S_QRD + N_DOF]
    qrdd = cstate[S_QRDD : S_QRDD + N_DOF]
    joint = int(cvec[C_TARGET_KIND]) == TARGET_JOINT
    if cstate[S_READY] == 0.0:
        for j in range(N_DOF):
            qr[j] = cvec[C_Q_TARGET + j] if joint else q[j]
            qrd[j] = 0.0
            qrdd[j] = 0.0
        if not joint:
            _clamp_reference(qr, cvec)
        cstate[S_T] = t
        cstate[S_T_SAT] = t
        cstate[S_READY] = 1.0
    dt = t - cstate[S_T]
    if dt > 0.0:  # semi-implicit Euler over the last control period
        for j in range(N_DOF):
            qrd[j] += dt * qrdd[j]
            qr[j] += dt * qrd[j]
        _clamp_reference(qr, cvec)
    cstate[S_T] = t
    if joint:  # a critically damped follower of the set point: at rest on it unless pulled off
        w = cvec[C_REF_OMEGA]
        for j in range(N_DOF):
            qrdd[j] = w * w * (cvec[C_Q_TARGET + j] - qr[j]) - 2.0 * w * qrd[j]
        px, pz, _ = tip_jacobian(cvec[C_Q_TARGET : C_Q_TARGET + N_DOF], J)
        return px, pz, False
    tx, tz, tvx, tvz, tax, taz = target_at(t, cvec)
    px, pz, _ = tip_jacobian(qr, J)
    bias = np.empty(3)
    tip_bias_acceleration(qr, qrd, bias)
    vx = 0.0
    vz = 0.0
    for j in range(N_DOF):
        vx += J[0, j] * qrd[j]
        vz += J[1, j] * qrd[j]
    ex = tx - px
    ez = tz - pz
    w = cvec[C_REF_OMEGA]
    ax = tax + 2.0 * w * (tvx - vx) + w * w * ex
    az = taz + 2.0 * w * (tvz - vz) + w * w * ez
    accel = math.sqrt(ax * ax + az * az)
    if accel > cvec[C_REF_ACCEL]:
        ax *= cvec[C_REF_ACCEL] / accel
        az *= cvec[C_REF_ACCEL] / accel
        accel = cvec[C_REF_ACCEL]
    ax -= bias[0]
    az -= bias[1]
    Js = np.empty((2, N_DOF))
    Js_pinv = np.empty((N_DOF, 2))
    x_acc = np.empty(N_DOF)
    null = np.empty(N_DOF)
    free = np.ones(N_DOF)
    lam2 = cvec[C_DLS] * cvec[C_DLS]
    wn = cvec[C_NULL_OMEGA]
    for j in range(N_DOF):
        if _at_bound(j, qr[j], qrd[j], cvec):  # an inelastic stop at the bound
            qrd[j] = 0.0
    for _ in range(3):  # at most two re-solves with coordinates at their bounds removed
        for j in range(N_DOF):
            scale = cvec[C_SCALE + j]
            Js[0, j] = J[0, j] * scale * free[j]
            Js[1, j] = J[1, j] * scale * free[j]
            null[j] = free[j] * (wn * wn * (cvec[C_POSTURE + j] - qr[j]) - 2.0 * wn * qrd[j]) / scale
        _dls_inverse(Js, lam2, Js_pinv)
        _project_out(Js, Js_pinv, null)
        changed = False
        for j in range(N_DOF):
            x_acc[j] = Js_pinv[j, 0] * ax + Js_pinv[j, 1] * az + null[j]
            if free[j] == 1.0 and _at_bound(j, qr[j], x_acc[j], cvec):
                free[j] = 0.0
                changed = True
        if not changed:
            break
    reached_x = bias[0]
    reached_z = bias[1]
    for j in range(N_DOF):
        qrdd[j] = cvec[C_SCALE + j] * x_acc[j] * free[j]
        reached_x += J[0, j] * qrdd[j]
        reached_z += J[1, j] * qrdd[j]
    # Out of reach: far from the target, hardly moving, and unable to accelerate toward it.
    err = math.sqrt(ex * ex + ez * ez)
    speed = math.sqrt(vx * vx + vz * vz)
    reached = math.sqrt(reached_x * reached_x + reached_z * reached_z)
    stalled = speed < 0.2 * w * err and reached < 0.5 * accel
    return tx, tz, err > cvec[C_REACH_TOL] and stalled


@kernel
def _task_inertia(J, M, lam2, Lam):
    """Lam (2, 2) = (J M^-1 J^T + lam2 I)^-1 for the position rows of J: the tip's inertia [kg]."""
    MinvJt = np.empty((N_DOF, 2))
    A = np.empty((N_DOF, N_DOF))
    col = np.empty(N_DOF)
    x = np.empty(N_DOF)
    for r in range(2):
        for a in range(N_DOF):
            col[a] = J[r, a]
            for b in range(N_DOF):
                A[a, b] = M[a, b]
        cholesky_solve(A, col, x)
        for a in range(N_DOF):
            MinvJt[a, r] = x[a]
    a = lam2
    b = 0.0
    d = lam2
    for j in range(N_DOF):
        a += J[0, j] * MinvJt[j, 0]
        b += J[0, j] * MinvJt[j, 1]
        d += J[1, j] * MinvJt[j, 1]
    det = a * d - b * b
    Lam[0, 0] = d / det
    Lam[0, 1] = -b / det
    Lam[1, 0] = -b / det
    Lam[1, 1] = a / det


@kernel
def saturate(tau, limit):
    """Scale the torque vector tau (6) in place into |tau_j| <= limit[j]; returns whether it had to.

    Saturation scales the whole vector down (its direction, the motion the law asks for, is
    kept): clipping each entry alone would turn the arm off the law's path. A non-finite entry
    (a state at the edge of the domain) makes the whole torque zero.
    """
    ratio = 1.0
    for j in range(N_DOF):
        if not math.isfinite(tau[j]):
            ratio = 0.0
        elif abs(tau[j]) > limit[j]:
            ratio = min(ratio, limit[j] / abs(tau[j]))
    if ratio < 1.0:
        for j in range(N_DOF):
            tau[j] = tau[j] * ratio if ratio > 0.0 else 0.0
        return True
    return False


@kernel
def control_torque(t, y, pvec, cvec, cstate, tau, row):
    """The controller's torque at time t and state y into tau (6), saturated; returns the flags.

    row (`N_CONTROL_COLUMNS`) receives the target, the reference q_r, the tip's
    distance to the target, and whether the torque saturated / the target is
    out of reach (1.0 or 0.0).
    """
    q = y[:N_DOF]
    qd = y[N_DOF:]
    J = np.empty((3, N_DOF))
    tx, tz, out_of_reach = reference_step(t, q, cvec, cstate, J)  # J holds J(q_r) after this
    qr = cstate[S_QR : S_QR + N_DOF]
    qrd = cstate[S_QRD : S_QRD + N_DOF]
    qrdd = cstate[S_QRDD : S_QRDD + N_DOF]
    M = np.empty((N_DOF, N_DOF))
    h = np.empty(N_DOF)
    G = np.empty(N_DOF)
    arm_terms(q, qd, pvec, M, h, G)
    kind = int(cvec[C_KIND])
    w = cvec[C_OMEGA]
    zw2 = 2.0 * cvec[C_ZETA] * w
    bias = np.empty(3)
    if kind == CTRL_TIP_IMPEDANCE:  # the reference tip's motion, from J(q_r)
        rx, rz, _ = tip_jacobian(qr, J)
        tip_bias_acceleration(qr, qrd, bias)
        rvx = 0.0
        rvz = 0.0
        rax = bias[0]
        raz = bias[1]
        for j in range(N_DOF):
            rvx += J[0, j] * qrd[j]
            rvz += J[1, j] * qrd[j]
            rax += J[0, j] * qrdd[j]
            raz += J[1, j] * qrdd[j]
    px, pz, _ = tip_jacobian(q, J)  # J(q) from here on
    acc = np.empty(N_DOF)  # commanded joint acceleration of computed torque / the posture
    for j in range(N_DOF):
        acc[j] = qrdd[j] + zw2 * (qrd[j] - qd[j]) + w * w * (qr[j] - q[j])
    for j in range(N_DOF):
        spring = pvec[P_STIFFNESS + j] * (q[j] - pvec[P_REST + j])
        if kind == CTRL_JOINT_PD:
            # Constant gains omega^2 M(posture), 2 zeta omega M(posture), and the arm's own damping
            # cancelled: left in, M^-1 D (up to hundreds of 1/s on the default arm, beyond 2 zeta omega)
            # would make the light curvature modes overdamped, far slower than omega (docs/control.md).
            pd = 0.0
            for m in range(N_DOF):
                pd += cvec[C_M_POSTURE + N_DOF * j + m] * (w * w * (qr[m] - q[m]) + zw2 * (qrd[m] - qd[m]))
            tau[j] = pd + pvec[P_DAMPING + j] * qd[j] + spring + G[j]
        else:
            inertial = 0.0
            for m in range(N_DOF):
                inertial += M[j, m] * acc[m]
            tau[j] = inertial + h[j] + pvec[P_DAMPING + j] * qd[j] + spring + G[j]
    if kind == CTRL_TIP_IMPEDANCE:
        # tau = J^T Lam (a_task - J a_posture - J' q') + (computed torque of the posture, above):
        # the posture acts only in the null space of J, the tip as a spring-damper about p_r.
        Lam = np.empty((2, 2))
        _task_inertia(J, M, cvec[C_DLS] * cvec[C_DLS], Lam)
        tip_bias_acceleration(q, qd, bias)
        vx = 0.0
        vz = 0.0
        jax = 0.0
        jaz = 0.0
        for j in range(N_DOF):
            vx += J[0, j] * qd[j]
            vz += J[1, j] * qd[j]
            jax += J[0, j] * acc[j]
            jaz += J[1, j] * acc[j]
        ax = rax + zw2 * (rvx - vx) + w * w * (rx - px) - bias[0] - jax
        az = raz + zw2 * (rvz - vz) + w * w * (rz - pz) - bias[1] - jaz
        fx = Lam[0, 0] * ax + Lam[0, 1] * az
        fz = Lam[1, 0] * ax + Lam[1, 1] * az
        for j in range(N_DOF):
            tau[j] += J[0, j] * fx + J[1, j] * fz
    saturated = saturate(tau, cvec[C_TAU_LIMIT : C_TAU_LIMIT + N_DOF])
    # Out of reach too: the torque limits hold the tip away from the target (saturated, barely closing).
    err = math.sqrt((tx - px) ** 2 + (tz - pz) ** 2)
    vx = 0.0
    vz = 0.0
    for j in range(N_DOF):
        vx += J[0, j] * qd[j]
        vz += J[1, j] * qd[j]
    closing = -(vx * (tx - px) + vz * (tz - pz)) / err if err > 0.0 else 0.0
    if saturated and err > cvec[C_REACH_TOL] and -closing < 0.05 * cvec[C_REF_OMEGA] * err:
        out_of_reach = True
    if saturated and cstate[S_T] > cstate[S_T_SAT]:
        # Anti-windup: a reference the torques cannot follow would run away from the arm and
        # make the loop's errors (and torques) grow without bound; pull it onto the arm instead,
        # so the arm creeps toward the target at the pace its torque limits allow.
        beta = 1.0 - math.exp(-(cstate[S_T] - cstate[S_T_SAT]) / cvec[C_ANTIWINDUP])
        for j in range(N_DOF):
            qr[j] += beta * (q[j] - qr[j])
            qrd[j] += beta * (qd[j] - qrd[j])
    cstate[S_T_SAT] = cstate[S_T]
    row[K_TARGET.start] = tx
    row[K_TARGET.start + 1] = tz
    for j in range(N_DOF):
        row[K_REF.start + j] = qr[j]
    row[K_TIP_ERROR] = err
    row[K_SATURATED] = 1.0 if saturated else 0.0
    row[K_OUT_OF_REACH] = 1.0 if out_of_reach else 0.0
    return (FLAG_SATURATED if saturated else 0) | (FLAG_OUT_OF_REACH if out_of_reach else 0)


@inlined_kernel
def _held_rows(held):
    """Rows 0-5 of the held-torque table: channel j constant for all time, its value set per step (the
    rows after them, a scheduled force's, are the caller's)."""
    for j in range(N_DOF):
        for c in range(N_COLS):
            held[j, c] = 0.0
        held[j, COL_CHANNEL] = j
        held[j, COL_KIND] = KIND_CONSTANT
        held[j, COL_START] = -np.inf
        held[j, COL_END] = np.inf


@inlined_kernel
def _loop_start(y, t0, pvec, out_y, out_tau, out_ctrl, stats, last):
    """A closed loop's sample 0 (y at t0 [s]), its stats zeroed and last = [t0, y]; returns y's
    `state_status` (not OK: sample 0's torque 0 and controller row NaN, and the loop stops there)."""
    for j in range(N_STATE):  # a loop, not a slice (kernels/integrators.py, module docstring)
        out_y[0, j] = y[j]
    for c in range(stats.shape[0]):
        stats[c] = 0
    last[0] = t0
    for j in range(N_STATE):
        last[1 + j] = y[j]
    status = state_status(y, pvec)
    if status != STATUS_OK:
        out_tau[0, :] = 0.0
        out_ctrl[0, :] = np.nan
    return status


METHOD_RK4 = 0
METHOD_DP54 = 1
METHOD_IMPLICIT = 2  # Rodas4: its own kernel, `controlled_advance_implicit`
CONTROL_JACOBIAN_REUSE = 0.0  # `controlled_advance_implicit`'s ``reuse``: a fresh Jacobian every step


@kernel
def controlled_advance(
    method, y0, t_grid, pvec, cvec, cstate, rtol, atol, step_io, h_min, max_steps,
    out_y, out_tau, out_ctrl, stats, last, held, held_view,
):  # fmt: skip
    """Integrate the closed loop over t_grid: the controller at each sample, its torque held to the next.

    method: `METHOD_RK4` (one RK4 step per interval) or `METHOD_DP54`
    (`integrators.dp54_advance` over each interval, its step size carried in
    step_io); Rodas4 (`METHOD_IMPLICIT`) has a kernel of its own,
    `controlled_advance_implicit`, which the live engine's warm-up does not
    compile. out_y (n, 12), out_tau (n, 6) and out_ctrl (n,
    `N_CONTROL_COLUMNS`) receive the samples; out_tau[i] is the torque held
    from t_grid[i] on.
    stats, last, h_min, max_steps (over the whole call): as for `dp54_advance`.
    held (6, N_COLS) is scratch for the schedule table of the held torque, and
    held_view a read-only view of it (`octarm_app.core.control.held_torque_table`):
    the integrators are compiled for read-only tables (a `Schedule`'s), so
    handing them the view reuses that machine code instead of compiling them
    a second time (about 8 s on a first start).
    Returns (samples written, status).
    """
    n_out = t_grid.shape[0]
    _held_rows(held)
    no_breaks = np.empty(0)
    piece_y = np.empty((2, N_STATE))
    piece_tau = np.empty((2, N_DOF))
    piece_stats = np.zeros(3, dtype=np.int64)
    tau = np.empty(N_DOF)
    y = y0.copy()
    status = _loop_start(y, t_grid[0], pvec, out_y, out_tau, out_ctrl, stats, last)
    if status != STATUS_OK:
        return 1, status
    for n in range(n_out - 1):
        control_torque(t_grid[n], y, pvec, cvec, cstate, tau, out_ctrl[n])
        for j in range(N_DOF):
            out_tau[n, j] = tau[j]
            held[j, COL_VALUE] = tau[j]
        grid = t_grid[n : n + 2]
        if method == METHOD_RK4:
            _, status = rk4_integrate(y, grid, pvec, held_view, piece_y, piece_tau)
            stats[0] += 1
            stats[2] += 4
        else:
            budget = max_steps - stats[0] - stats[1]
            _, status = dp54_advance(
                y, grid, no_breaks, pvec, held_view, rtol, atol, step_io, h_min, budget,
                piece_y, piece_tau, piece_stats, last,
            )  # fmt: skip
            stats[0] += piece_stats[0]
            stats[1] += piece_stats[1]
            stats[2] += piece_stats[2]
        if status != STATUS_OK:
            return n + 1, status
        for j in range(N_STATE):
            y[j] = piece_y[1, j]
            out_y[n + 1, j] = y[j]
        last[0] = t_grid[n + 1]
        for j in range(N_STATE):
            last[1 + j] = y[j]
    control_torque(t_grid[n_out - 1], y, pvec, cvec, cstate, tau, out_ctrl[n_out - 1])
    for j in range(N_DOF):
        out_tau[n_out - 1, j] = tau[j]
    return n_out, STATUS_OK


@inlined_kernel
def _hold_restart(t, y_now, pvec, table, walk):
    """Carry the Rodas4 walk into the next interval at (t [s], y_now), its torque held in ``table``.

    The rate y'(t) is evaluated afresh (the torque has changed); the walk's
    step proposal, its Jacobian and that Jacobian's age stay as they are.
    Returns STATUS_OK, or STATUS_NOT_SPD if M(y_now) is not positive definite.
    """
    clock, counts, y, _, _, f0, _, _, _, _, _, _, _, tau, M, bias, G, rhs = walk
    for j in range(N_STATE):
        y[j] = y_now[j]
    clock[CLOCK_T_PREV] = clock[CLOCK_T] = t
    clock[CLOCK_STEP_TAKEN] = 0.0
    counts[COUNT_BREAK] = 0  # a held torque has no breaks
    if not state_rate(t, y, pvec, table, bool(False), tau, f0, M, bias, G, rhs):
        return STATUS_NOT_SPD
    counts[COUNT_RHS] += 1
    return STATUS_OK


@kernel
def controlled_advance_implicit(
    y0, t_grid, pvec, cvec, cstate, rtol, atol, step_io, h_min, max_steps, reuse,
    out_y, out_tau, out_ctrl, stats, last, held, held_view, walk,
):  # fmt: skip
    """`controlled_advance` with Rodas4 (`implicit.ros_step`) over each interval, its torque held.

    The arguments are `controlled_advance`'s without ``method``, and:
    reuse: `implicit.ros_step`'s Jacobian carry-over threshold (0: a fresh
    Jacobian every step); walk: an `implicit.ros_walk`, carried from call to
    call of one run, so that a run advanced in pieces takes the same steps,
    with the same Jacobians, as in one call. stats (4) receives [accepted
    steps, rejected steps, right-hand-side calls, Jacobians] of this call.
    A held torque is constant within its interval, so each interval's walk
    is autonomous (`implicit.table_is_constant`: no df/dt). Returns (samples
    written, status).

    The Jacobian. One walk serves the whole run: at each sample only y'(t)
    is evaluated afresh (1 right-hand side), the step size carries over as
    DP5(4)'s does, and the Jacobian is what ``reuse`` says. The torque enters
    the generalized forces additively, but d q''/dq does depend on it:
    q'' = M(q)^-1 (tau - ...), so d q''/dq holds -M^-1 (dM/dq) q'' (only
    d q''/dq' = -M^-1 (dh/dq' + D) is free of tau). A Jacobian carried into
    the next interval is therefore stale in the torque as well as in the
    state, like any carried-over Jacobian of Rodas4, which is not a W-method.
    Measured over 5 s at rtol 1e-8, atol 1e-10 (5000 intervals of 1 ms,
    about 5 to 7 Rodas4 steps each): carrying it (``reuse`` 0.5) saves 20 %
    of the right-hand sides without contact (control_tip_setpoint, 378k
    against 474k) but costs 4 % more and 1.6x the wall time pressing into a
    disc (world_disc_push: 22,592 rejected steps against 4,991), where the
    contact's stiffness changes within a step; carrying it across the sample
    boundary only (one Jacobian saved per interval) saved 1-13 % of the
    right-hand sides, not of the wall time, for 1.6x the rejected steps in
    contact. So the run takes `CONTROL_JACOBIAN_REUSE` (0: a fresh Jacobian
    every step, as the open-loop run does); the Jacobian is the price of the
    method being safe where the arm is stiff.
    """
    n_out = t_grid.shape[0]
    _held_rows(held)
    no_breaks = np.empty(0)
    clock, counts, y = walk[0], walk[1], walk[2]
    counts[COUNT_ACCEPTED] = counts[COUNT_REJECTED] = counts[COUNT_RHS] = counts[COUNT_JACOBIANS] = 0
    clock[CLOCK_STEP_NEXT] = step_io[0]
    tau = np.empty(N_DOF)
    y_hold = y0.copy()
    status = _loop_start(y_hold, t_grid[0], pvec, out_y, out_tau, out_ctrl, stats, last)
    if status != STATUS_OK:
        return 1, status
    written = n_out
    for n in range(n_out - 1):
        control_torque(t_grid[n], y_hold, pvec, cvec, cstate, tau, out_ctrl[n])
        for j in range(N_DOF):
            out_tau[n, j] = tau[j]
            held[j, COL_VALUE] = tau[j]
        status = _hold_restart(t_grid[n], y_hold, pvec, held_view, walk)
        while status == STATUS_OK and clock[CLOCK_T] < t_grid[n + 1]:
            status = ros_step(
                t_grid[n + 1], no_breaks, pvec, held_view, rtol, atol, h_min, max_steps, reuse, walk
            )
        if status != STATUS_OK:
            written = n + 1
            break
        for j in range(N_STATE):
            y_hold[j] = y[j]
            out_y[n + 1, j] = y[j]
    if written == n_out:
        control_torque(t_grid[n_out - 1], y_hold, pvec, cvec, cstate, tau, out_ctrl[n_out - 1])
        for j in range(N_DOF):
            out_tau[n_out - 1, j] = tau[j]
    ros_finish(walk, status, stats, step_io, last)
    return written, status
