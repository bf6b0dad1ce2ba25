"""Sweep files: every class of bad key or value is refused naming the file and the key path;
grid, random and Latin hypercube expansion (counts, bounds, stratification, seeds)."""

from __future__ import annotations

import itertools
import textwrap

import numpy as np
import pytest

from octarm_app.io.presets import preset_dir
from octarm_app.sweeps import SweepError, load_sweep, sweep_names

GRID = """
base = "paper_step_extension"
[sweep]
method = "grid"
[[sweep.axis]]
key = "params.mass"
values = [0.5, 1.0, 2.0]
[[sweep.axis]]
key = "inputs.tau3[0].value"
values = [1e-4, 2e-4]
"""

RANDOM = """
base = "paper_step_extension"
[sweep]
method = "{method}"
samples = {samples}
seed = {seed}
[[sweep.axis]]
key = "params.mass"
range = [0.5, 2.0]
[[sweep.axis]]
key = "initial.q0[2]"
range = [0.2, 0.4]
[[sweep.axis]]
key = "params.damping[5]"
range = [0.0, 1e-3]
"""


def write(tmp_path, text: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def refused(tmp_path, text: str) -> str:
    path = write(tmp_path, text)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message
    return message


def replace_axis(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("edit", "where", "reason"),
    [
        (("[sweep]", "colour = 1\n[sweep]"), "colour", "unknown key"),
        (
            ('method = "grid"', 'method = "sobol"'),
            "sweep.method",
            "one of 'grid', 'latin_hypercube' or 'random'",
        ),
        (
            ('key = "params.mass"', 'key = "params.mas"'),
            "sweep.axis[0].key",
            "unknown key (allowed: keys mass",
        ),
        (('key = "params.mass"', 'key = "params..mass"'), "sweep.axis[0].key", "is not a key path"),
        (('key = "params.mass"', 'key = "cheese.mass"'), "sweep.axis[0].key", "unknown key (allowed: keys"),
        (('key = "params.mass"', 'key = "params.mass_distribution"'), "sweep.axis[0].key", "is not a number"),
        (('key = "params.mass"', 'key = "params.stiffness"'), "sweep.axis[0].key", "is not a number"),
        (('key = "params.mass"', 'key = "initial.q0[6]"'), "sweep.axis[0].key", "has 6 entries"),
        (('key = "params.mass"', 'key = "inputs.tau1[0].value"'), "sweep.axis[0].key", "has 0 entries"),
        (('key = "params.mass"', 'key = "params.section_masses[0]"'), "sweep.axis[0].key", "no default"),
        (('key = "params.mass"', 'key = "params.mass.x"'), "sweep.axis[0].key", "is not a table"),
        (('key = "params.mass"', 'key = "inputs.tau3[0].value"'), "sweep.axis[1].key", "swept twice"),
        (("values = [0.5, 1.0, 2.0]", "range = [0.5, 2.0]"), "sweep.axis[0].values", "needs values"),
        (("values = [0.5, 1.0, 2.0]", "values = []"), "sweep.axis[0].values", "expected"),
        (("values = [0.5, 1.0, 2.0]", "values = [0.5, nan]"), "sweep.axis[0].values[1]", "must be finite"),
        (("values = [0.5, 1.0, 2.0]", 'values = ["a"]'), "sweep.axis[0].values[0]", "expected a number"),
        (("values = [0.5, 1.0, 2.0]", "values = [1e7]"), "sweep.axis[0].values[0]", "too large"),
        (('method = "grid"', 'method = "grid"\nsamples = 3'), "sweep.samples", "only for random"),
        (('base = "paper_step_extension"', 'base = "no_such_preset"'), "base", "unknown preset"),
        (('base = "paper_step_extension"', 'base = "missing.toml"'), "base", "no such preset file"),
        (
            ("[sweep]", "[outputs]\ntrajectory_every = 0.0015\n[sweep]"),
            "outputs.trajectory_every",
            "multiple",
        ),
        (("[sweep]", "[outputs]\ntrajectory_every = -1.0\n[sweep]"), "outputs.trajectory_every", "> 0"),
        (("[sweep]", "[run]\nt_end = 0.0015\n[sweep]"), "run.t_end", "whole multiple"),
        (("[sweep]", '[run]\nmethod = "euler"\n[sweep]'), "run.method", "got 'euler'"),
    ],
)
def test_bad_grid_files_name_the_key(tmp_path, edit, where, reason):
    message = refused(tmp_path, replace_axis(GRID, *edit))
    assert f": {where}: " in message, message
    assert reason in message, message


@pytest.mark.parametrize(
    ("edit", "where", "reason"),
    [
        (("samples = 7\n", ""), "sweep.samples", "required"),
        (("samples = 7", "samples = 0"), "sweep.samples", "expected a number > 0"),
        (("samples = 7", "samples = 2.5"), "sweep.samples", "got 2.5"),
        (("range = [0.5, 2.0]", "range = [2.0, 0.5]"), "sweep.axis[0].range", "must be < high"),
        (("range = [0.5, 2.0]", "range = [0.5]"), "sweep.axis[0].range", "expected an array of 2 numbers"),
        (("range = [0.5, 2.0]", "values = [0.5, 2.0]"), "sweep.axis[0].range", "needs a range"),
        (("seed = 3", "seed = -1"), "sweep.seed", ">= 0"),
    ],
)
def test_bad_random_files_name_the_key(tmp_path, edit, where, reason):
    message = refused(tmp_path, replace_axis(RANDOM.format(method="random", samples=7, seed=3), *edit))
    assert f": {where}: " in message, message
    assert reason in message, message


def test_not_toml_and_missing_file(tmp_path):
    assert "not valid TOML" in refused(tmp_path, "base = ")
    with pytest.raises(SweepError, match="no such sweep file"):
        load_sweep(tmp_path / "nope.toml")
    with pytest.raises(SweepError, match=r"unknown sweep 'nope'.*shipped sweeps: "):
        load_sweep("nope")


def test_a_key_the_schema_allows_with_a_default_and_a_relative_base(tmp_path):
    """params.stiffness is absent from straight_start? No: use a base file without [params] at all."""
    text = (preset_dir() / "paper_step_extension.toml").read_text()
    base = text.split("[params]")[0] + "[initial]" + text.split("[initial]")[1]
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets" / "base.toml").write_text(base)
    spec = load_sweep(
        write(
            tmp_path,
            GRID.replace('"paper_step_extension"', '"presets/base.toml"').replace(
                "params.mass", "params.radius"
            ),
        )
    )
    assert spec.base.params.radius == 0.03 and spec.keys[0].path == ("params", "radius")


def test_grid_is_the_cartesian_product_first_axis_slowest(tmp_path):
    spec = load_sweep(write(tmp_path, GRID))
    expected = list(itertools.product([0.5, 1.0, 2.0], [1e-4, 2e-4]))
    assert spec.n_runs == 6
    assert spec.values.tolist() == [list(v) for v in expected]


@pytest.mark.parametrize("method", ["random", "latin_hypercube"])
def test_sampling_is_in_bounds_and_reproducible(tmp_path, method):
    a = load_sweep(write(tmp_path, RANDOM.format(method=method, samples=500, seed=11), "a.toml")).values
    b = load_sweep(write(tmp_path, RANDOM.format(method=method, samples=500, seed=11), "b.toml")).values
    c = load_sweep(write(tmp_path, RANDOM.format(method=method, samples=500, seed=12), "c.toml")).values
    assert a.shape == (500, 3)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    low, high = np.array([0.5, 0.2, 0.0]), np.array([2.0, 0.4, 1e-3])
    assert np.all(a >= low) and np.all(a <= high)
    # Both spread over the whole box (each half of each range gets runs).
    assert np.all(((a - low) / (high - low) < 0.5).mean(axis=0) > 0.4)
    assert np.all(((a - low) / (high - low) < 0.5).mean(axis=0) < 0.6)


def test_random_is_numpys_uniform_with_the_seed(tmp_path):
    values = load_sweep(write(tmp_path, RANDOM.format(method="random", samples=50, seed=5))).values
    expected = np.random.default_rng(5).uniform([0.5, 0.2, 0.0], [2.0, 0.4, 1e-3], size=(50, 3))
    assert np.array_equal(values, expected)


def test_latin_hypercube_puts_one_point_in_each_stratum(tmp_path):
    n = 64
    values = load_sweep(write(tmp_path, RANDOM.format(method="latin_hypercube", samples=n, seed=1))).values
    low, high = np.array([0.5, 0.2, 0.0]), np.array([2.0, 0.4, 1e-3])
    strata = np.floor((values - low) / (high - low) * n).astype(int)
    for j in range(3):
        assert sorted(strata[:, j].tolist()) == list(range(n))
    # ... which a plain uniform sample of the same size almost never does.
    uniform = np.random.default_rng(1).uniform(low, high, size=(n, 3))
    assert len(set(np.floor((uniform[:, 0] - low[0]) / (high[0] - low[0]) * n).astype(int))) < n


def test_the_shipped_sweeps_load():
    assert set(sweep_names()) >= {"workspace_map", "paper_step_monte_carlo"}
    for name in sweep_names():
        spec = load_sweep(name)
        assert spec.description and spec.n_runs > 0
