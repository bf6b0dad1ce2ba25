"""Bad input is refused with a ValueError that names the offending field or argument (MODEL.md, Validity)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import octarm_app as oa
from octarm_app import ArmParams, Schedule, Segment

NAN, INF = math.nan, math.inf


def _names(field: str) -> str:
    """Regex: ``field`` as a whole word (so "mass" does not match "section_masses" or "mass_distribution")."""
    return rf"(?<![\w]){re.escape(field)}(?![\w])"


# --------------------------------------------------------------------------- ArmParams

SCALAR_CASES = [
    ("mass", 0.0),
    ("mass", -1.0),
    ("mass", NAN),
    ("mass", INF),
    ("mass", "heavy"),
    ("radius", -1e-3),
    ("radius", NAN),
    ("radius", INF),
    ("min_length", 0.0),
    ("min_length", -0.01),
    ("min_length", NAN),
    ("min_length", INF),
    ("mass_distribution", "lumped"),
    ("mass_distribution", "Uniform"),
    ("mass_distribution", None),
]


@pytest.mark.parametrize("field,value", SCALAR_CASES)
def test_armparams_rejects_bad_scalar(field, value):
    """Each invalid scalar field (mass <= 0, radius < 0, min_length <= 0, NaN/inf, unknown distribution)."""
    with pytest.raises(ValueError, match=_names(field)):
        ArmParams(**{field: value})


VECTOR_FIELDS = {"stiffness": 6, "damping": 6, "rest_pose": 6, "gravity": 2}
GOOD = {
    "stiffness": [1.0] * 6,
    "damping": [0.1] * 6,
    "rest_pose": [0.3, 0.3, 0.3, 0.0, 0.0, 0.0],
    "gravity": [0.0, -9.81],
}


@pytest.mark.parametrize("field", list(VECTOR_FIELDS))
@pytest.mark.parametrize("length_delta", [-1, 1])
def test_armparams_rejects_wrong_length(field, length_delta):
    """stiffness/damping/rest_pose (6) and gravity (2) with one entry too few or too many."""
    n = VECTOR_FIELDS[field] + length_delta
    value = (GOOD[field] + GOOD[field])[:n]
    with pytest.raises(ValueError, match=_names(field)):
        ArmParams(**{field: value})


@pytest.mark.parametrize("field", list(VECTOR_FIELDS))
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_armparams_rejects_non_finite_entries(field, bad):
    """A NaN or +-inf in any entry of any vector field."""
    for index in range(VECTOR_FIELDS[field]):
        value = list(GOOD[field])
        value[index] = bad
        with pytest.raises(ValueError, match=_names(field)):
            ArmParams(**{field: value})


@pytest.mark.parametrize("field", ["stiffness", "damping"])
def test_armparams_rejects_negative_stiffness_or_damping(field):
    """K and D are diagonal with entries >= 0 (MODEL.md): a negative entry anywhere is refused."""
    for index in range(6):
        value = list(GOOD[field])
        value[index] = -1e-6
        with pytest.raises(ValueError, match=_names(field)):
            ArmParams(**{field: value})


def test_armparams_rejects_rest_pose_length_below_min_length():
    """The springs' rest pose must lie inside the domain: rest lengths > min_length."""
    for index in range(3):
        value = list(GOOD["rest_pose"])
        value[index] = 0.01
        with pytest.raises(ValueError, match=_names("rest_pose")):
            ArmParams(rest_pose=value, min_length=0.01)


@pytest.mark.parametrize(
    "masses",
    [
        (0.5, 0.5),  # wrong length
        (0.25, 0.25, 0.25, 0.25),  # wrong length
        (0.5, 0.5, NAN),
        (0.5, INF, 0.5),
        (0.5, 0.6, -0.1),  # sums to 1 but one is negative
        (0.5, 0.5, 0.0),  # a massless section
        (0.3, 0.3, 0.3),  # does not sum to mass = 1
        (0.4, 0.4, 0.4),
    ],
)
def test_armparams_rejects_bad_section_masses(masses):
    """section_masses: 3 finite, positive entries summing to mass."""
    with pytest.raises(ValueError, match=_names("section_masses")):
        ArmParams(mass=1.0, mass_distribution="per_section", section_masses=masses)


def test_armparams_rejects_section_masses_with_uniform_distribution():
    """section_masses only make sense for "per_section"; with "uniform" they are refused, not ignored."""
    with pytest.raises(ValueError, match=_names("section_masses")):
        ArmParams(mass=1.0, section_masses=(0.2, 0.3, 0.5))


def test_armparams_accepts_valid_and_round_trips():
    """Sanity: valid parameters construct, and to_dict rebuilds an equal object (the sidecar relies on it)."""
    p = ArmParams(
        mass=2.0,
        radius=0.0,
        mass_distribution="per_section",
        section_masses=(0.5, 1.0, 0.5),
        stiffness=(1, 2, 3, 0, 0, 0),
        damping=(0, 0, 0, 0.1, 0.1, 0.1),
        gravity=(0.0, -9.81),
    )
    assert ArmParams(**p.to_dict()) == p


# --------------------------------------------------------------------------- model functions

P = ArmParams()
Q = np.array([0.3, 0.4, 0.5, 1.0, -1.0, 2.0])
QD = np.array([0.1, 0.0, -0.1, 0.5, 0.5, -0.5])
TAU = np.zeros(6)

# function, how to call it with (q, qd, tau), which of those it takes
MODEL_FUNCTIONS = {
    "mass_matrix": (lambda q, qd, tau: oa.mass_matrix(q, P), "q"),
    "mass_matrix_derivatives": (lambda q, qd, tau: oa.mass_matrix_derivatives(q, P), "q"),
    "coriolis_matrix": (lambda q, qd, tau: oa.coriolis_matrix(q, qd, P), "q qd"),
    "bias_forces": (lambda q, qd, tau: oa.bias_forces(q, qd, P), "q qd"),
    "generalized_forces": (lambda q, qd, tau: oa.generalized_forces(q, qd, P), "q qd"),
    "energy": (lambda q, qd, tau: oa.energy(q, qd, P), "q qd"),
    "forward_dynamics": (lambda q, qd, tau: oa.forward_dynamics(q, qd, tau, P), "q qd tau"),
    "tip_pose": (lambda q, qd, tau: oa.tip_pose(q), "q"),
    "backbone": (lambda q, qd, tau: oa.backbone(q, 8), "q"),
}


@pytest.mark.parametrize("name", list(MODEL_FUNCTIONS))
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_model_functions_refuse_non_finite_arguments(name, bad):
    """Non-finite q, qd or tau (any entry) is a ValueError naming that argument, never NaN out."""
    fun, takes = MODEL_FUNCTIONS[name]
    fun(Q, QD, TAU)  # the valid call works, so the errors below are due to the bad entry
    for arg in takes.split():
        for index in range(6):
            args = {"q": Q.copy(), "qd": QD.copy(), "tau": TAU.copy()}
            args[arg][index] = bad
            with pytest.raises(ValueError, match=_names(arg)):
                fun(args["q"], args["qd"], args["tau"])


@pytest.mark.parametrize("name", list(MODEL_FUNCTIONS))
def test_model_functions_refuse_wrong_shapes(name):
    """q, qd, tau of the wrong shape (5 or 7 entries, or 2-D) are ValueErrors naming the argument."""
    fun, takes = MODEL_FUNCTIONS[name]
    for arg in takes.split():
        for bad in (np.ones(5), np.ones(7), np.ones((2, 6))):
            args = {"q": Q.copy(), "qd": QD.copy(), "tau": TAU.copy()}
            args[arg] = bad if arg != "q" else np.abs(bad) * 0.3
            with pytest.raises(ValueError, match=_names(arg)):
                fun(args["q"], args["qd"], args["tau"])


@pytest.mark.parametrize("name", [n for n in MODEL_FUNCTIONS if n not in ("tip_pose", "backbone")])
@pytest.mark.parametrize("section", [0, 1, 2])
@pytest.mark.parametrize("length", [P.min_length, 0.5 * P.min_length, 0.0, -0.2])
def test_model_functions_refuse_lengths_at_or_below_min_length(name, section, length):
    """d_i <= min_length (including d_i = min_length exactly, 0, negative): ValueError naming q and d_i."""
    fun, _ = MODEL_FUNCTIONS[name]
    q = Q.copy()
    q[section] = length
    with pytest.raises(ValueError, match=_names("q")) as exc:
        fun(q, QD, TAU)
    assert f"d{section + 1}" in str(exc.value)


@pytest.mark.parametrize("name", ["tip_pose", "backbone"])
@pytest.mark.parametrize("length", [0.0, -0.1])
def test_geometry_refuses_non_positive_lengths(name, length):
    """tip_pose/backbone take no params (no min_length) but still refuse d_i <= 0."""
    fun, _ = MODEL_FUNCTIONS[name]
    for section in range(3):
        q = Q.copy()
        q[section] = length
        with pytest.raises(ValueError, match=_names("q")):
            fun(q, QD, TAU)


@pytest.mark.parametrize("n", [1, 0, -3, 2.5, "8"])
def test_backbone_refuses_bad_point_count(n):
    with pytest.raises(ValueError, match=_names("n")):
        oa.backbone(Q, n)


def test_model_functions_refuse_non_params():
    """params must be an ArmParams (a TypeError, not a confusing failure deep in a kernel)."""
    with pytest.raises(TypeError, match="params"):
        oa.mass_matrix(Q, {"mass": 1.0})


# --------------------------------------------------------------------------- simulate


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(t_end=0.0), "t_end"),
        (dict(t_end=-1.0), "t_end"),
        (dict(t_end=NAN), "t_end"),
        (dict(t_end=INF), "t_end"),
        (dict(t_end="1"), "t_end"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-1e-3), "dt"),
        (dict(dt=NAN), "dt"),
        (dict(dt=INF), "dt"),
        (dict(t_end=1.0, dt=0.3), "dt"),  # not a whole multiple
        (dict(t_end=1e-4, dt=1e-3), "dt"),  # shorter than one step
        (dict(method="euler"), "method"),
        (dict(method=None), "method"),
        (dict(method="RK4"), "method"),
        (dict(method="adaptive", rtol=0.0), "rtol"),
        (dict(method="adaptive", rtol=-1e-8), "rtol"),
        (dict(method="adaptive", rtol=NAN), "rtol"),
        (dict(method="adaptive", atol=0.0), "atol"),
        (dict(method="scipy", atol=-1.0), "atol"),
        (dict(q0=[0.3, 0.3, NAN, 0, 0, 0]), "q0"),
        (dict(q0=[0.3, 0.3, 0.005, 0, 0, 0]), "q0"),  # below min_length
        (dict(q0=[0.3, 0.3, 0.3, 0, 0]), "q0"),
        (dict(qd0=[0, 0, 0, INF, 0, 0]), "qd0"),
        (dict(qd0=[0, 0, 0]), "qd0"),
        (dict(tau=[0, 0, 0, 0, NAN, 0]), "tau"),
        (dict(tau=[0, 0, 0]), "tau"),
    ],
)
def test_simulate_refuses_bad_arguments(kwargs, field):
    """simulate validates t_end, dt, method, rtol/atol, q0, qd0 and tau before integrating."""
    args = dict(params=P, q0=[0.3, 0.3, 0.3, 1.0, 1.0, 1.0], t_end=0.1, dt=1e-3)
    args.update(kwargs)
    with pytest.raises(ValueError, match=_names(field)):
        oa.simulate(**args)


def test_simulate_refuses_callable_returning_non_finite():
    """A callable input that returns NaN is refused with a ValueError naming tau (not integrated)."""
    with pytest.raises(ValueError, match=_names("tau")):
        oa.simulate(P, [0.3, 0.3, 0.3, 1, 1, 1], None, lambda t, q, qd: np.full(6, NAN), t_end=0.01, dt=1e-3)


# --------------------------------------------------------------------------- schedule


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(kind="square"), "kind"),
        (dict(value=NAN), "value"),
        (dict(amplitude=INF), "amplitude"),
        (dict(start=-1.0), "start"),
        (dict(start=2.0, end=1.0), "end"),
        (dict(start=1.0, end=1.0), "end"),
        (dict(kind="ramp"), "ramp"),  # needs a finite end
        (dict(kind="sine", frequency=-1.0), "frequency"),
        (dict(kind="smooth_pulse", start=0.0, end=1.0, rise=0.6), "rise"),
    ],
)
def test_segment_refuses_bad_fields(kwargs, field):
    with pytest.raises(ValueError, match=_names(field)):
        Segment(**kwargs)


def test_schedule_refuses_overlaps_and_wrong_channel_count():
    with pytest.raises(ValueError, match="overlap"):
        Schedule(
            ((Segment(value=1.0, start=0.0, end=2.0), Segment(value=2.0, start=1.0, end=3.0)),) + ((),) * 5
        )
    with pytest.raises(ValueError, match=_names("channels")):
        Schedule(((),) * 5)
