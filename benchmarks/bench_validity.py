#!/usr/bin/env python
"""Validity of the constant-curvature statics against a Cosserat rod (PyElastica), load by load.

    python benchmarks/bench_validity.py            # about 1-2 minutes on 2 cores
    python benchmarks/bench_validity.py --full     # more load sizes, and a rod of twice the elements
    python benchmarks/bench_validity.py --no-figure

Needs the `bench` extra (pyelastica, which imports as `elastica`, and
matplotlib). docs/validity.md explains the comparison; this docstring says what
the script does.

The same arm on both sides: a straight uniform rod of length L = 0.9 m (three
sections of 0.3 m at rest), radius r = 15 mm, density 1000 kg/m^3, Young's
modulus E = 1 MPa (a soft, silicone-like rod) (EI = E pi r^4 / 4, EA = E pi r^2), clamped at the base.

- Ours: `octarm_app.equilibrium(params, tau=zeros)` with `ArmParams(
  mass_distribution="per_section", mass=rho A L, stiffness=(EA/d_i, ...,
  EI d_i, ...), rest_pose=(0.3, 0.3, 0.3, 0, 0, 0), gravity=..., payload=...,
  loads=(PointForce(...),))`. Section i's bending energy EI/2 k_i^2 d_i gives
  the generalized force EI d_i k_i on k_i [N m^2], so K_k = EI d_i [N m^3];
  its stretch energy EA/2 (d_i - d0_i)^2 / d0_i gives K_d = EA / d0_i [N/m].
  A tip moment M has no point-force form: it does the work M * heading,
  heading = sum k_i d_i, so its generalized force is tau = M [k1, k2, k3, d1,
  d2, d3], which depends on q; `equilibrium` takes a constant tau, so that
  case solves `generalized_forces(q, 0, params) = tau(q)` with
  `scipy.optimize.least_squares` and checks it against the case's closed form.
- Theirs: `elastica.CosseratRod.straight_rod` with n elements (default 60),
  shear modulus 4 E (shear-stiff: its shear compliance changes a tip
  deflection by ~5e-5 of itself), `OneEndFixedBC` at the base, the load
  ramped in over one period of the first bending mode, and
  `AnalyticalLinearDamper` (critical for that mode) with `PositionVerlet`
  until the tip moves less than 1e-7 L over that period (dynamic relaxation).
  A discrete rod bends only over its n-1 Voronoi regions, which run from the
  centre of the first element to the centre of the last: the rod here starts
  half an element behind the base, so that its clamped first element is
  centred on s = 0 and its bending length is exactly L, and its "tip" is the
  centre of its last element (s = L). The tip force (and the payload's weight)
  is split between the last element's two nodes (a force at its centre), the
  tip couple acts on the last element, and gravity acts on every free node but
  the last (whose half-element lies beyond s = L). Without this the clamp's
  half element is an O(1/n) error as large as what is measured.

Four load cases, each over a range of sizes (nondimensional, L the whole
length): a tip force perpendicular to the straight arm, F L^2 / EI; a tip
moment, M L / EI (the tip angle of the exact arc); a tip payload m_p under
gravity, m_p g L^2 / EI, with the arm's own weight (rho A g L^3 / EI = 0.1)
on both sides too; the arm's own weight alone,
rho A g L^3 / EI, by changing g. For each: the tip position error
|p_ours - p_rod| / L, the tip angle of the rod, and the wall time of a solve on
each side (ours: the best of 5 `equilibrium` solves; theirs: the relaxation
run, rod built and finalized included; the first rod run, which compiles
PyElastica's Numba kernels, is a separate warm-up). The figure (docs/validity.png)
plots the errors against the loads, log-log.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.optimize
from common import REPO, load_average, log, machine_summary, text_table, versions, versions_line

from octarm_app import ArmParams, equilibrium, generalized_forces, tip_pose
from octarm_app.core.world import PointForce

try:
    import elastica as ea
except ImportError as exc:
    sys.exit(f"bench_validity.py needs pyelastica (the bench extra: pip install -e '.[bench]'): {exc}")

# ------------------------------------------------------------------ the arm

D0 = 0.3  # rest length of each section [m]
L = 3 * D0  # whole length [m]
RADIUS = 0.015  # [m]
DENSITY = 1000.0  # [kg/m^3]
YOUNG = 1.0e6  # [Pa]: a soft (silicone-like) rod
SHEAR = 4.0 * YOUNG  # shear-stiff (a Poisson ratio would give ~E/3)
AREA = np.pi * RADIUS**2
EI = YOUNG * np.pi * RADIUS**4 / 4  # [N m^2]
EA = YOUNG * AREA  # [N]
RHO_A = DENSITY * AREA  # [kg/m]
N_ELEMENTS = 60
REPEATS = 5  # our solves per case: the best is shown

# The rod's first bending mode (clamped-free, Euler-Bernoulli): the damping and the time to relax.
OMEGA1 = 1.8751**2 / L**2 * np.sqrt(EI / RHO_A)
TIP_TOL = 1e-7  # relaxed when the tip moves less than this times L over one 1 / OMEGA1
MAX_PERIODS = 80  # ... or after this many 1 / OMEGA1 (reported as not relaxed)
CFL = 0.5  # time step as a fraction of an element's crossing time by the fastest (shear) wave


@dataclass(frozen=True)
class Case:
    name: str
    measure: str  # the nondimensional load's formula
    loads: tuple[float, ...]  # default run
    full: tuple[float, ...]  # --full


CASES = (
    Case("tip force", "F L^2/EI", (0.1, 0.3, 1.0, 3.0), (0.03, 0.1, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0)),
    Case("tip moment", "M L/EI", (0.3, 1.0, 3.0), (0.1, 0.3, 1.0, 2.0, 3.0, 4.5, 6.0)),
    Case("tip payload", "m_p g L^2/EI", (0.3, 1.0, 3.0), (0.1, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0)),
    Case("self-weight", "rho A g L^3/EI", (0.1, 0.3, 1.0, 3.0), (0.03, 0.1, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0)),
)
PAYLOAD_WEIGHT = 0.1  # the arm's own weight rho A g L^3 / EI in the payload case
PAYLOAD_GRAVITY = PAYLOAD_WEIGHT * EI / (RHO_A * L**3)  # [m/s^2]


@dataclass(frozen=True)
class World:
    """One load in physical units: what both sides are given."""

    tip_force: float = 0.0  # downward (-z) force at the tip [N]
    tip_moment: float = 0.0  # couple at the tip, bending towards +z [N m]
    gravity: float = 0.0  # downward (-z) [m/s^2]
    payload: float = 0.0  # tip point mass [kg]


def world_of(case: Case, load: float) -> World:
    if case.name == "tip force":
        return World(tip_force=load * EI / L**2)
    if case.name == "tip moment":
        return World(tip_moment=load * EI / L)
    if case.name == "tip payload":
        return World(gravity=PAYLOAD_GRAVITY, payload=load * EI / (PAYLOAD_GRAVITY * L**2))
    return World(gravity=load * EI / (RHO_A * L**3))


# ------------------------------------------------------------------ ours


def arm_params(world: World) -> ArmParams:
    loads = (PointForce(at="tip", force=(0.0, -world.tip_force)),) if world.tip_force else ()
    return ArmParams(
        mass=RHO_A * L,
        mass_distribution="per_section",  # fixed mass per section: the rod's mass per reference length
        stiffness=(EA / D0,) * 3 + (EI * D0,) * 3,
        rest_pose=(D0, D0, D0, 0.0, 0.0, 0.0),
        gravity=(0.0, -world.gravity),
        payload=world.payload,
        loads=loads,
    )


def moment_force(q: np.ndarray, moment: float) -> np.ndarray:
    """The generalized force of a tip couple M: M d(heading)/dq = M [k1, k2, k3, d1, d2, d3]."""
    return moment * np.concatenate([q[3:], q[:3]])


def moment_equilibrium(params: ArmParams, moment: float) -> np.ndarray:
    """q with generalized_forces(q, 0) = tau(q) for a tip couple (tau depends on q: not `equilibrium`)."""
    zero = np.zeros(6)

    def residual(q):
        return generalized_forces(q, zero, params) - moment_force(q, moment)

    lower = np.r_[np.full(3, params.min_length), np.full(3, -np.inf)]
    sol = scipy.optimize.least_squares(
        residual, np.asarray(params.rest_pose), bounds=(lower, np.inf), x_scale="jac",
        ftol=1e-15, xtol=1e-15, gtol=1e-15,
    )  # fmt: skip
    return sol.x


def moment_closed_form(moment: float) -> np.ndarray:
    """The same pose solved by hand: per section [K_d, -M; -M, K_k] [d; k] = [K_d d0; 0]."""
    kd, kk = EA / D0, EI * D0
    det = kd * kk - moment**2
    d = kd * kk * D0 / det
    return np.r_[np.full(3, d), np.full(3, moment * d / kk)]


def solve_ours(world: World) -> tuple[np.ndarray, float]:
    """(tip [x, z], best wall time of a solve [s])."""
    params = arm_params(world)
    if world.tip_moment:

        def solve():
            return moment_equilibrium(params, world.tip_moment)
    else:

        def solve():
            return equilibrium(params, np.zeros(6)).q

    best, q = np.inf, solve()  # the first call is a warm-up
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        q = solve()
        best = min(best, time.perf_counter() - t0)
    if world.tip_moment:
        exact = moment_closed_form(world.tip_moment)
        assert np.allclose(q, exact, rtol=1e-9, atol=1e-12), (q, exact)
    x, z, _ = tip_pose(q)
    return np.array([x, z]), best


# ------------------------------------------------------------------ theirs


class RodSimulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    pass


class Loads(ea.NoForces):
    """The load on the rod, ramped in over `ramp` s: tip force at the last element's centre, tip couple,
    gravity on the nodes that stand for s in (0, L)."""

    def __init__(self, world: World, weights: np.ndarray, ramp: float):
        super().__init__()
        self.tip = np.array([0.0, 0.0, -(world.tip_force + world.payload * world.gravity)])
        # The rod runs along +x with normal d1 = +z, so d2 = d3 x d1 = -y: a couple about d2 turns
        # x towards +z, our positive heading. Torques are in the element's (material) frame.
        self.couple = np.array([0.0, world.tip_moment, 0.0])
        self.gravity = world.gravity
        self.weights = weights
        self.ramp = ramp

    def _factor(self, time) -> float:
        return min(1.0, float(time) / self.ramp)

    def apply_forces(self, system, time=0.0):
        f = self._factor(time)
        system.external_forces[:, -2:] += (0.5 * f * self.tip)[:, None]
        if self.gravity:
            system.external_forces[2, :] -= f * self.gravity * self.weights

    def apply_torques(self, system, time=0.0):
        if self.couple[1]:
            system.external_torques[:, -1] += self._factor(time) * self.couple


@dataclass
class RodResult:
    tip: np.ndarray  # [x, z] of the last element's centre
    heading: float  # tip angle [rad]
    wall: float  # [s], rod built, finalized and relaxed
    steps: int
    relaxed: bool


def solve_rod(world: World, n: int = N_ELEMENTS, max_periods: float = MAX_PERIODS) -> RodResult:
    t_start = time.perf_counter()
    dl = L / (n - 1)  # n - 1 Voronoi regions of length dl between the first and last element centres
    sim = RodSimulator()
    rod = ea.CosseratRod.straight_rod(
        n, np.array([-0.5 * dl, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
        n * dl, RADIUS, DENSITY, youngs_modulus=YOUNG, shear_modulus=SHEAR,
    )  # fmt: skip
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
    weights = np.array(rod.mass, copy=True)
    weights[-1] = 0.0  # the last node's half element lies beyond s = L (node 0 is fixed)
    period = 1.0 / OMEGA1
    sim.add_forcing_to(rod).using(Loads, world=world, weights=weights, ramp=period)
    wave = np.sqrt(max(YOUNG, 27.0 / 28.0 * SHEAR) / DENSITY)  # the fastest: shear (PyElastica's alpha_c)
    dt = CFL * dl / wave
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=2.0 * OMEGA1, time_step=dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    chunk = int(np.ceil(period / dt))
    t, steps, relaxed = np.float64(0.0), 0, False

    def tip_of() -> np.ndarray:
        return 0.5 * (rod.position_collection[[0, 2], -2] + rod.position_collection[[0, 2], -1])

    previous = tip_of()
    while steps < max_periods * chunk:
        for _ in range(chunk):
            t = stepper.step(sim, t, dt)
        steps += chunk
        tip = tip_of()
        if t > 2 * period and np.linalg.norm(tip - previous) < TIP_TOL * L:
            relaxed = True
            break
        previous = tip
    tangent = rod.director_collection[2, :, -1]  # d3 of the last element
    heading = float(np.arctan2(tangent[2], tangent[0]))
    return RodResult(tip_of(), heading, time.perf_counter() - t_start, steps, relaxed)


# ------------------------------------------------------------------ the run


def run(cases, full: bool, n: int) -> list[dict]:
    rows = []
    for case in cases:
        for load in case.full if full else case.loads:
            world = world_of(case, load)
            ours, t_ours = solve_ours(world)
            rod = solve_rod(world, n)
            err = float(np.linalg.norm(ours - rod.tip) / L)
            rows.append(dict(case=case, load=load, ours=ours, rod=rod, err=err, t_ours=t_ours, n=n))
            log(f"  {case.name:12s} {case.measure} = {load:<5g} error/L {err:.2e}  tip angle "
                f"{np.degrees(rod.heading):7.1f} deg  ours {t_ours * 1e3:.2f} ms  rod {rod.wall:.1f} s "
                f"({rod.steps} steps{'' if rod.relaxed else ', NOT relaxed'})")  # fmt: skip
    return rows


def table(rows: list[dict]) -> str:
    headers = ["case", "load", "value", "tip error / L", "rod tip angle", "ours: solve", "rod: relaxation",
               "rod steps", "ratio"]  # fmt: skip
    body = []
    for r in rows:
        rod: RodResult = r["rod"]
        body.append([
            r["case"].name, r["case"].measure, f"{r['load']:g}", f"{r['err']:.2e}",
            f"{np.degrees(rod.heading):.1f} deg", f"{r['t_ours'] * 1e3:.2f} ms",
            f"{rod.wall:.2f} s" + ("" if rod.relaxed else " (not relaxed)"), f"{rod.steps:,}",
            f"{rod.wall / r['t_ours']:,.0f}x",
        ])  # fmt: skip
    return text_table(headers, body, f"Constant curvature (3 sections) against a Cosserat rod of "
                      f"{rows[0]['n']} elements: tip position error / L = {L:g} m")  # fmt: skip


def arc_tip(theta: float) -> np.ndarray:
    """The tip of the exact (inextensible) arc of length L bent by theta: what a tip couple gives."""
    return L * np.array([np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta])


def moment_table(rows: list[dict]) -> str:
    """The tip-moment case against the exact arc: which side's error the table's error is."""
    body = []
    for r in rows:
        if r["case"].name == "tip moment":
            arc = arc_tip(r["load"])
            stretch = moment_closed_form(r["load"] * EI / L)[0] / D0 - 1.0
            body.append([
                f"{r['load']:g}", f"{np.linalg.norm(r['ours'] - arc) / L:.2e}",
                f"{np.linalg.norm(r['rod'].tip - arc) / L:.2e}", f"{stretch:.2e}",
            ])  # fmt: skip
    return text_table(
        ["M L/EI", "ours vs arc / L", "rod vs arc / L", "ours: stretch d_i/d0 - 1"],
        body,
        "Tip moment against the exact arc (the rod does not stretch under a pure couple)",
    )


def resolution_table(cases, n: int) -> str:
    """The rod's own discretisation error: n against 2n elements at each case's middle load."""
    body = []
    for case in cases:
        load = case.loads[len(case.loads) // 2]
        world = world_of(case, load)
        coarse, fine = solve_rod(world, n), solve_rod(world, 2 * n)
        ours, _ = solve_ours(world)
        body.append([
            case.name, f"{case.measure} = {load:g}", f"{np.linalg.norm(coarse.tip - fine.tip) / L:.2e}",
            f"{np.linalg.norm(ours - fine.tip) / L:.2e}", f"{fine.wall:.1f} s",
        ])  # fmt: skip
        log(f"  resolution {case.name}: {body[-1][2]} (n vs 2n), ours vs 2n {body[-1][3]}")
    return text_table(["case", "load", f"|tip(n={n}) - tip(n={2 * n})| / L", f"ours vs n={2 * n}",
                       f"rod n={2 * n}: relaxation"], body,
                      "The rod's resolution: its tip at n and 2n elements")  # fmt: skip


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    markers = dict(zip([c.name for c in CASES], "osD^"))
    for case in CASES:
        pts = [(r["load"], r["err"]) for r in rows if r["case"] is case]
        if pts:
            x, y = zip(*pts)
            ax.loglog(x, y, marker=markers[case.name], label=f"{case.name} ({case.measure})")
    ax.set_xlabel("nondimensional load")
    ax.set_ylabel("tip position error |p_ours - p_rod| / L")
    ax.set_title(f"3 constant-curvature sections vs a Cosserat rod ({rows[0]['n']} elements)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    log(f"wrote {path}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="more load sizes, and the rod at 2n elements")
    parser.add_argument("--elements", type=int, default=N_ELEMENTS, help="rod elements (default 60)")
    parser.add_argument("--no-figure", action="store_true", help="do not write docs/validity.png")
    args = parser.parse_args()
    t0 = time.perf_counter()
    load0 = load_average()
    log("warm-up: our kernels and PyElastica's (Numba) compile")
    solve_ours(world_of(CASES[0], 1.0))
    solve_rod(world_of(CASES[0], 1.0), args.elements, max_periods=0.5)
    rows = run(CASES, args.full, args.elements)
    tables = [table(rows), moment_table(rows)]
    if args.full:
        tables.append(resolution_table(CASES, args.elements))
    found = versions("numpy", "scipy", "numba")
    found["pyelastica"] = importlib.metadata.version("pyelastica")
    print(f"{machine_summary()}; load average {load0} -> {load_average()}")
    print(f"Versions: {versions_line(found)}")
    print(f"Rod: L = {L:g} m, r = {RADIUS * 1e3:g} mm, E = {YOUNG:.3g} Pa, G = {SHEAR:.3g} Pa, "
          f"rho = {DENSITY:g} kg/m^3: EI = {EI:.4g} N m^2, EA = {EA:.4g} N, rho A = {RHO_A:.4g} kg/m; "
          f"ours: K_d = EA/d0 = {EA / D0:.4g} N/m, K_k = EI d0 = {EI * D0:.4g} N m^3. Payload case: "
          f"g = {PAYLOAD_GRAVITY:.4g} m/s^2 (own weight rho A g L^3/EI = {PAYLOAD_WEIGHT:g}; "
          f"Earth's g would be {RHO_A * 9.81 * L**3 / EI:.0f}). "
          f"Total {time.perf_counter() - t0:.0f} s\n")  # fmt: skip
    print("\n\n".join(tables))
    if not args.no_figure:
        figure(rows, REPO / "docs" / "validity.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
