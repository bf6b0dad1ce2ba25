"""Shared hypothesis strategies, parameter builders and the worst-error log.

Every physics test that compares two numbers records its measured error with
the `errlog` fixture (``errlog.check(name, error, tolerance)``), which asserts
``error <= tolerance`` and keeps the worst value per invariant; the table of
worst errors is printed at the end of every run (pytest_terminal_summary), so
it shows without ``-s``.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from octarm_app import ArmParams

# Hypothesis profiles: modest example counts (the suite must stay well under 3 minutes on 2 cores).
# "octarm" (default) is derandomized, so the suite is reproducible; OCTARM_HYPOTHESIS_PROFILE=explore
# draws fresh random examples (and more of them). No example database is written (database=None).
settings.register_profile(
    "octarm",
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    database=None,
)
settings.register_profile(
    "explore",
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)
settings.load_profile(os.environ.get("OCTARM_HYPOTHESIS_PROFILE", "octarm"))

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- strategies

lengths = st.floats(0.05, 1.0, allow_nan=False, allow_infinity=False)
# Bending angle theta_i = k_i d_i in [-2 pi, 2 pi], exact 0 (the straight section) drawn often.
angles = st.one_of(st.just(0.0), st.floats(-TWO_PI, TWO_PI, allow_nan=False, allow_infinity=False))


@st.composite
def configurations(draw):
    """q = [d1, d2, d3, k1, k2, k3] with d_i in [0.05, 1] m and |k_i d_i| <= 2 pi."""
    d = np.array([draw(lengths) for _ in range(3)])
    theta = np.array([draw(angles) for _ in range(3)])
    return np.concatenate([d, theta / d])


@st.composite
def velocities(draw, q, nonzero=True):
    """q' of a sensible scale: |d_i'| <= 1 m/s, |theta_i'| = |k_i' d_i| <= 3 rad/s."""
    d = np.asarray(q[:3])
    dd = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)])
    theta_rate = np.array([draw(st.floats(-3.0, 3.0)) for _ in range(3)])
    qd = np.concatenate([dd, theta_rate / d])
    if nonzero and not np.any(np.abs(qd) > 1e-6):
        qd[3] = 1.0 / d[0]
    return qd


@st.composite
def arm_params(draw, forces=False):
    """Random ArmParams: both mass distributions, radius in [0, 0.1] m (0 drawn often).

    With ``forces=True`` also random springs (rest pose inside the domain),
    damping and gravity, all nonzero.
    """
    mass = draw(st.floats(0.1, 5.0))
    radius = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.1)))
    distribution = draw(st.sampled_from(["uniform", "per_section"]))
    kwargs = dict(mass=mass, radius=radius, mass_distribution=distribution)
    if distribution == "per_section":
        w = np.array([draw(st.floats(0.05, 1.0)) for _ in range(3)])
        kwargs["section_masses"] = tuple(float(x) for x in mass * w / w.sum())
    if forces:
        kwargs["stiffness"] = tuple(draw(st.floats(0.01, 20.0)) for _ in range(3)) + tuple(
            draw(st.floats(1e-4, 0.5)) for _ in range(3)
        )
        kwargs["damping"] = tuple(draw(st.floats(0.01, 2.0)) for _ in range(3)) + tuple(
            draw(st.floats(1e-5, 0.05)) for _ in range(3)
        )
        rest_d = [draw(lengths) for _ in range(3)]
        rest_k = [draw(angles) / di for di in rest_d]
        kwargs["rest_pose"] = tuple(rest_d + rest_k)
        # Each component 0 or of magnitude in [1e-3, 10] m/s^2 (no subnormal gravities).
        g_component = st.one_of(st.just(0.0), st.floats(1e-3, 10.0), st.floats(-10.0, -1e-3))
        kwargs["gravity"] = (draw(g_component), draw(g_component))
    return ArmParams(**kwargs)


def ref_mass_args(p: ArmParams):
    """(mass, radius, distribution, masses) for the reference functions of tests/reference.py."""
    return p.mass, p.radius, p.mass_distribution, p.masses


# --------------------------------------------------------------------------- numerics helpers


def natural_scale(q):
    """Natural scale of each coordinate: d_i for lengths [m], 1/d_i for curvatures [1/m]."""
    d = np.abs(np.asarray(q[:3], dtype=float))
    return np.concatenate([d, 1.0 / d])


def central_diff4(f, x, v, h):
    """4th-order central difference of f at x along v with step h: error h^4 f^(5)/30 + ~1.5 eps |f| / h."""
    return (-f(x + 2 * h * v) + 8 * f(x + h * v) - 8 * f(x - h * v) + f(x - 2 * h * v)) / (12.0 * h)


def rel_max(err, scale):
    """max |err| / max |scale| (normwise relative error, max norm)."""
    s = float(np.max(np.abs(scale)))
    return float(np.max(np.abs(err))) / s if s > 0 else float(np.max(np.abs(err)))


# --------------------------------------------------------------------------- worst-error log


class ErrorLog:
    """Worst measured error per invariant; `check` also asserts it is within the tolerance."""

    def __init__(self):
        self.worst: dict[str, tuple[float, float]] = {}

    def check(self, name: str, error: float, tolerance: float, detail: str = "") -> None:
        error = float(error)
        prev = self.worst.get(name)
        if prev is None or not error <= prev[0]:
            self.worst[name] = (error, tolerance)
        assert math.isfinite(error), f"{name}: error is not finite ({error}) {detail}"
        assert error <= tolerance, f"{name}: error {error:.3e} > tolerance {tolerance:.1e} {detail}"

    def note(self, name: str, value: float, tolerance: float = math.nan) -> None:
        """Record a measured value that is asserted elsewhere (or informative only)."""
        prev = self.worst.get(name)
        if prev is None or not value <= prev[0]:
            self.worst[name] = (float(value), tolerance)


ERRLOG = ErrorLog()


@pytest.fixture(scope="session")
def errlog() -> ErrorLog:
    return ERRLOG


def pytest_terminal_summary(terminalreporter):
    if not ERRLOG.worst:
        return
    tr = terminalreporter
    tr.section("worst measured errors per invariant")
    width = max(len(k) for k in ERRLOG.worst)
    tr.write_line(f"{'invariant'.ljust(width)}  {'worst':>10}  {'tolerance':>10}")
    for name in sorted(ERRLOG.worst):
        err, tol = ERRLOG.worst[name]
        tol_s = "-" if math.isnan(tol) else f"{tol:.1e}"
        tr.write_line(f"{name.ljust(width)}  {err:10.3e}  {tol_s:>10}")


@pytest.fixture(scope="module")
def running_app():
    """Start `serve` with its defaults (but a free port) in a thread; yields its URL."""
    from octarm_app.app import serve

    stop = threading.Event()
    ready: dict = {}
    thread = threading.Thread(
        target=serve, kwargs={"port": 0, "stop": stop, "on_ready": lambda url: ready.setdefault("url", url)}
    )
    thread.start()
    deadline = time.monotonic() + 120
    while "url" not in ready and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "url" in ready, "the app did not come up"
    yield ready["url"]
    stop.set()
    thread.join(30)
    assert not thread.is_alive(), "serve() did not return after stop"
