"""SoRoMoX comparison section of `bench_dynamics.py` (needs the `bench` extra: soromox, JAX).

SoRoMoX (PyPI `soromox`) is a JAX library of soft-robot models. Its planar
piecewise-constant-strain model `PlanarPCS`, with bending and axial strain
active and shear off, is our arm with ``mass_distribution="per_section"``:

- strains per segment [kappa_z, sigma_x, sigma_y] = xi_ref + B q with
  xi_ref = [0, 1, 0]; the active coordinates are p = [kappa_1, ax_1,
  kappa_2, ax_2, kappa_3, ax_3] (sigma_x = 1 + ax);
- segment i of rest length L_i has length d_i = L_i (1 + ax_i) and bends by
  kappa_i L_i, so k_i = kappa_i / (1 + ax_i); the stretch is uniform, as in
  our geometry (material coordinate u = s / L_i);
- density rho per reference volume of a solid circular section of radius r:
  section mass m_i = rho pi r^2 L_i (fixed), translational inertia rho A and
  rotational inertia rho I = rho pi r^4 / 4 = (rho A) r^2 / 4 per reference
  length, which is our per-unit-length disk inertia m_i / d_i * r^2 / 4 per
  current length: the physics match exactly, radius included;
- a force F on d_3 is the generalized force J^T tau = L_3 F on ax_3
  (J = dq/dp), applied through the default IdentityActuator (u = tau_p).

Quadrature: SoRoMoX's Gauss-Legendre nodes come from a Newton iteration
stopped at float32 epsilon, so with them its M agrees with ours only to
~1e-7. Two SoRoMoX models are built: "exact" (10 exact float64 nodes per
section, as ours: ``integration_points`` / ``integration_weights`` replaced,
then ``precompute()``), which checks the agreement to rounding, and "default"
(its default `PlanarPCSStructure`: 5 nodes of its own), which is what a user
runs and is cheaper. Each timed comparison takes the faster of the two.
Stiffness is an explicit zero matrix; damping and gravity are off.

Integrators: SoRoMoX's `rollout_to` runs diffrax's `diffeqsolve`. Diffrax has
no classical RK4, so a 4-stage `AbstractERK` with the classical tableau is
defined here (diffrax's documented way to add an explicit RK method); the
adaptive runs use diffrax's Tsit5 with a PIDController at the same rtol/atol
as ours. Each rollout is wrapped in `equinox.filter_jit` and timed after its
compiling first call. Outputs: every 1 ms (5001 samples, as our `simulate`
with dt = 1e-3), and for the adaptive methods also the final state only
(SoRoMoX's cheapest case; ours with dt = t_end).
"""

from __future__ import annotations

import time

import numpy as np

try:
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import soromox as sx
except ImportError as exc:  # the caller skips the section
    raise ImportError(f"soromox is not importable here ({exc})") from exc

jax.config.update("jax_enable_x64", True)

from common import (  # noqa: E402
    ADAPTIVE_RTOL,
    DT,
    REF_ATOL,
    REF_RTOL,
    T_END,
    Table,
    fmt_time,
    interleaved_best,
    log,
)

from octarm_app import ArmParams, forward_dynamics, mass_matrix, simulate  # noqa: E402

MASS = 1.0
RADIUS = 0.03
L_REST = np.array([0.3, 0.3, 0.3])  # SoRoMoX rest lengths = our initial d_i
K0 = np.array([1.0, 1.0, 1.0])  # initial curvatures [1/m]
F_STEP = 1e-4  # force on d_3 [N]
ATOL = 1e-10  # simulate's default atol, used for both adaptive runs
N_NODES = 10  # our kernels' nodes per section
DEFAULT_NODES = sx.PlanarPCSStructure().num_gauss_points  # SoRoMoX's default (5)
TARGET_RK4_SPEEDUP = 10.0
TARGET_ADAPTIVE_SPEEDUP = 3.0

PARAMS = ArmParams(mass=MASS, radius=RADIUS, mass_distribution="per_section")  # m_i = m / 3


def versions() -> dict[str, str]:
    return {"jax": jax.__version__, "diffrax": diffrax.__version__, "soromox": sx.__version__}


class RK4(diffrax.AbstractERK):
    """The classical 4th-order Runge-Kutta method (fixed step; no error estimate)."""

    tableau = diffrax.ButcherTableau(
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        c=np.array([0.5, 0.5, 1.0]),
    )
    interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4


def build_robot(exact_nodes: bool = True, n_nodes: int = N_NODES):
    density = (MASS / 3) / (np.pi * RADIUS**2 * L_REST)
    links = [
        sx.LinkSpec.circular(
            length=float(L_REST[i]),
            radius=RADIUS,
            density=float(density[i]),
            reference_strain=[0.0, 1.0, 0.0],
            stiffness=np.zeros((3, 3)),
        )
        for i in range(3)
    ]
    structure = sx.PlanarPCSStructure(
        num_gauss_points=n_nodes, strain_selector=jnp.array([True, True, False] * 3)
    )
    robot = sx.PlanarPCS.from_links(links, structure=structure, gravity=jnp.zeros(2))
    if exact_nodes:  # same layout as soromox.utils.integration.gauss_quadrature: zero-weight ends
        x, w = np.polynomial.legendre.leggauss(n_nodes)
        object.__setattr__(robot, "integration_points", jnp.asarray(np.r_[0.0, 0.5 * (x + 1.0), 1.0]))
        object.__setattr__(robot, "integration_weights", jnp.asarray(np.r_[0.0, 0.5 * w, 0.0]))
        robot.precompute()
    return robot


# ------------------------------------------------------------ coordinate map


def to_ours(p, pd):
    """(q, q') from SoRoMoX's (p, p'), p = [kappa_1, ax_1, ...]."""
    kap, ax, kapd, axd = p[..., 0::2], p[..., 1::2], pd[..., 0::2], pd[..., 1::2]
    s = 1.0 + ax
    q = np.concatenate([L_REST * s, kap / s], axis=-1)
    qd = np.concatenate([L_REST * axd, kapd / s - kap * axd / s**2], axis=-1)
    return q, qd


def from_ours(q, qd):
    d, k, dd, kd = q[:3], q[3:], qd[:3], qd[3:]
    p = np.empty(6)
    pd = np.empty(6)
    p[0::2] = k * d / L_REST
    p[1::2] = d / L_REST - 1.0
    pd[0::2] = (kd * d + k * dd) / L_REST
    pd[1::2] = dd / L_REST
    return p, pd


def jacobian(p):
    """J = dq/dp (6x6)."""
    kap, ax = p[0::2], p[1::2]
    s = 1.0 + ax
    J = np.zeros((6, 6))
    for i in range(3):
        J[i, 2 * i + 1] = L_REST[i]
        J[3 + i, 2 * i] = 1.0 / s[i]
        J[3 + i, 2 * i + 1] = -kap[i] / s[i] ** 2
    return J


def qdd_from(p, pd, pdd):
    """q'' = J p'' + J' p'."""
    kap, ax, kapd, axd, kapdd, axdd = p[0::2], p[1::2], pd[0::2], pd[1::2], pdd[0::2], pdd[1::2]
    s = 1.0 + ax
    kdd = kapdd / s - 2.0 * kapd * axd / s**2 - kap * axdd / s**2 + 2.0 * kap * axd**2 / s**3
    return np.concatenate([L_REST * axdd, kdd])


def generalized_input():
    u = np.zeros(6)
    u[5] = L_REST[2] * F_STEP  # J^T [0, 0, F, 0, 0, 0]
    return u


# ------------------------------------------------------------ the section


def _agreement(robot, n_states=6, seed=5):
    """Max relative difference of M (after J^T M J) and of q'' over random states."""
    fdyn = eqx.filter_jit(lambda rb, y, u: rb.forward_dynamics(0.0, y, (u,)))
    inertia = eqx.filter_jit(lambda rb, p: rb.inertia_matrix(p))
    rng = np.random.default_rng(seed)
    worst_M = worst_qdd = 0.0
    for _ in range(n_states):
        d = rng.uniform(0.2, 0.4, 3)
        theta = rng.uniform(-2.0, 2.0, 3)
        q = np.r_[d, theta / d]
        qd = rng.normal(0.0, 0.3, 6)
        tau = np.zeros(6)
        tau[2] = 1e-3
        p, pd = from_ours(q, qd)
        J = jacobian(p)
        M_theirs = np.asarray(inertia(robot, jnp.asarray(p)))
        M_ours = J.T @ mass_matrix(q, PARAMS) @ J
        worst_M = max(worst_M, float(np.abs(M_theirs - M_ours).max() / np.abs(M_ours).max()))
        u = J.T @ tau
        yd = np.asarray(fdyn(robot, jnp.asarray(np.r_[p, pd]), jnp.asarray(u)))
        qdd_theirs = qdd_from(p, pd, yd[6:])
        qdd_ours = forward_dynamics(q, qd, tau, PARAMS)
        worst_qdd = max(worst_qdd, float(np.abs(qdd_theirs - qdd_ours).max() / np.abs(qdd_ours).max()))
    return worst_M, worst_qdd


def _rollout(solver, controller, save_dt):
    """A jitted SoRoMoX open-loop rollout of the 5 s scenario; returns the saved states (n, 12)."""

    def go(robot, y0, u):
        state = sx.SystemState(t=0.0, y=y0)
        return robot.rollout_to(
            state, u=u, t1=T_END, solver_dt=DT, save_dt=save_dt, solver=solver, stepsize_controller=controller
        ).y

    return eqx.filter_jit(go)


def run(table: Table, repeats: int = 3) -> None:
    table.section(
        "SoRoMoX comparison: the same arm (per-section masses m/3, r = 0.03 m, rest lengths 0.3 m), "
        "same 5 s step scenario"
    )
    t_setup = time.perf_counter()
    log("  building the SoRoMoX PlanarPCS models ...")
    exact = build_robot(exact_nodes=True)  # our quadrature: 10 exact float64 nodes
    default = build_robot(exact_nodes=False, n_nodes=DEFAULT_NODES)  # SoRoMoX's default quadrature
    worst_M, worst_qdd = _agreement(exact)
    table.add(
        f"agreement at 6 random states, {N_NODES} exact nodes: max rel. |dM| (J^T M J) / |dq''|",
        f"{worst_M:.1e} / {worst_qdd:.1e}",
    )
    own_M, own_qdd = _agreement(default)
    table.add(
        f"  the same with SoRoMoX's default quadrature ({DEFAULT_NODES} float32-accurate nodes)",
        f"{own_M:.1e} / {own_qdd:.1e}",
    )

    q0 = np.r_[L_REST, K0]
    p0, pd0 = from_ours(q0, np.zeros(6))
    y0 = jnp.asarray(np.r_[p0, pd0])
    u = jnp.asarray(generalized_input())
    tau_q = np.array([0.0, 0.0, F_STEP, 0.0, 0.0, 0.0])

    def ours(method, dt=DT):
        kw = {} if method == "rk4" else {"rtol": ADAPTIVE_RTOL, "atol": ATOL}
        return simulate(PARAMS, q0, tau=tau_q, t_end=T_END, dt=dt, method=method, **kw)

    ref = simulate(PARAMS, q0, tau=tau_q, t_end=T_END, dt=DT, method="scipy", rtol=REF_RTOL, atol=REF_ATOL)
    y_ref = np.hstack([ref.q, ref.qd])

    cases = [  # (label, solver, controller, save_dt, our method, our output dt, target)
        (
            "fixed-step RK4, dt = 1 ms, every step saved",
            RK4,
            diffrax.ConstantStepSize,
            DT,
            "rk4",
            DT,
            TARGET_RK4_SPEEDUP,
        ),
        (
            f"adaptive (rtol {ADAPTIVE_RTOL:g}, atol {ATOL:g}), 5001 outputs (every 1 ms)",
            diffrax.Tsit5,
            None,
            DT,
            "adaptive",
            DT,
            TARGET_ADAPTIVE_SPEEDUP,
        ),
        (
            "adaptive, final state only",
            diffrax.Tsit5,
            None,
            T_END,
            "adaptive",
            T_END,
            TARGET_ADAPTIVE_SPEEDUP,
        ),
    ]
    for label, solver_cls, ctrl_cls, save_dt, method, out_dt, target in cases:
        table.section(f"SoRoMoX vs ours: {label}")
        controller = diffrax.PIDController(rtol=ADAPTIVE_RTOL, atol=ATOL) if ctrl_cls is None else ctrl_cls()
        fn = _rollout(solver_cls(), controller, save_dt)
        theirs = {}
        timed = {}
        for name, robot in (("default", default), ("exact", exact)):
            t0 = time.perf_counter()
            ys = np.asarray(jax.block_until_ready(fn(robot, y0, u)))
            theirs[name] = (time.perf_counter() - t0, ys)  # JIT compile + first run
            timed[name] = lambda fn=fn, robot=robot: jax.block_until_ready(fn(robot, y0, u))
        traj = ours(method, out_dt)  # also the warm-up
        timed["ours"] = lambda method=method, out_dt=out_dt: ours(method, out_dt)
        best = interleaved_best(timed, repeats, per_round={"ours": 3})
        t_ours = best["ours"]
        solver_name = (
            "RK4 (classical tableau as a diffrax AbstractERK)"
            if solver_cls is RK4
            else ("diffrax Tsit5 + PIDController")
        )
        evals = 4 * round(T_END / DT) if method == "rk4" else None
        for name, desc in (("default", f"{DEFAULT_NODES} own nodes"), ("exact", f"{N_NODES} exact nodes")):
            t_first = theirs[name][0]
            t_run = best[name]
            per_eval = f", {fmt_time(t_run / evals)} per evaluation" if evals else ""
            table.add(
                f"SoRoMoX {solver_name}, {desc}",
                f"{fmt_time(t_run)} ({T_END / t_run:,.0f}x real time{per_eval}; JIT + first run "
                f"{fmt_time(t_first)})",
            )
        t_best = min(best["default"], best["exact"])
        speedup = t_best / t_ours
        our_call = f"simulate(method='{method}'" + (", dt=5.0)" if out_dt == T_END else ")")
        table.add(
            f"ours, `{our_call}`: speed-up over the faster SoRoMoX run",
            f"{fmt_time(t_ours)} ({T_END / t_ours:,.0f}x real time): {speedup:,.1f}x faster",
            f">= {target:.0f}x faster",
            speedup >= target,
        )
        # Agreement, in our coordinates, of the exact-node run (same quadrature) with ours.
        y_ours = np.hstack([traj.q, traj.qd])
        for name in ("exact", "default"):
            ys = theirs[name][1]
            q_t, qd_t = to_ours(ys[:, :6], ys[:, 6:])
            y_theirs = np.hstack([q_t, qd_t])
            final = float(np.abs(y_theirs[-1] - y_ours[-1]).max())
            ref_final = float(np.abs(y_theirs[-1] - y_ref[-1]).max())
            if save_dt == DT:
                n = min(len(y_theirs), len(y_ours))
                along = float(np.abs(y_theirs[:n] - y_ours[:n]).max())
                text = f"{final:.1e} at t = 5 s, {along:.1e} over the trajectory"
            else:
                text = f"{final:.1e} at t = 5 s"
            nodes = f"{N_NODES} exact" if name == "exact" else f"{DEFAULT_NODES} own"
            table.add(
                f"  max |dy| SoRoMoX ({nodes} nodes) vs ours; vs DOP853 reference at t = 5 s",
                f"{text}; {ref_final:.1e}",
            )
        table.add(
            "  max |dy| ours vs DOP853 reference at t = 5 s",
            f"{float(np.abs(y_ours[-1] - y_ref[-1]).max()):.1e}",
        )
    log(f"  SoRoMoX section took {time.perf_counter() - t_setup:.0f} s")
