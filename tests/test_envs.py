"""The learning environments (`octarm_app.envs`): Gymnasium's checks, seeds, the vector form, the physics.

The physics is checked against `simulate` (an independent caller of the same
RK4 kernel), the observation against `tip_pose`, the reward against its
formula evaluated here, the vector form against Gymnasium's own
`SyncVectorEnv` of the single environment (which defines the autoreset).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import urllib.request
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import octarm_app.envs  # noqa: F401  (registers the ids)
from octarm_app import simulate
from octarm_app.core.model import tip_pose
from octarm_app.core.trajectory import SimulationError
from octarm_app.envs import ReachEnv, ReachVectorEnv, TrackEnv
from octarm_app.envs.picture import SECTION_COLORS, ArmPicture
from octarm_app.io.presets import DEFAULT_PRESET, load_preset
from octarm_app.kernels.layout import STATUS_MIN_LENGTH

IDS = ("octarm/Reach-v0", "octarm/Track-v0")
ACTION = np.array([0.5, -0.3, 0.8, 0.4, -0.6, 0.2])


def _equal(a, b) -> bool:
    """The same bits (arrays or scalars)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gymnasium.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_make_names_the_module_without_importing_it():
    code = (
        "import sys, gymnasium\n"
        "assert 'octarm_app.envs' not in sys.modules\n"
        "env = gymnasium.make('octarm_app.envs:octarm/Reach-v0')\n"
        "vec = gymnasium.make_vec('octarm/Track-v0', num_envs=3, vectorization_mode='vector_entry_point')\n"
        "print(type(env.unwrapped).__name__, type(vec).__name__, vec.num_envs)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ReachEnv", "TrackVectorEnv", "3"]


@pytest.mark.parametrize("env_cls", [ReachEnv, TrackEnv])
def test_same_seed_and_actions_give_the_same_bits(env_cls):
    actions = np.random.default_rng(5).uniform(-1.2, 1.2, (40, 6))
    runs = []
    for _ in range(2):
        env = env_cls(obs_noise=1e-3)
        obs, _ = env.reset(seed=11)
        record = [obs]
        for a in actions:
            obs, reward, *_ = env.step(a)
            record += [obs, reward]
        runs.append(record)
    assert all(_equal(x, y) for x, y in zip(*runs))
    other = env_cls().reset(seed=12)[0]
    assert not _equal(other[15:17], runs[0][0][15:17])  # another seed, another target


@pytest.mark.parametrize(
    ("env_id", "mode"),
    [(IDS[0], AutoresetMode.NEXT_STEP), (IDS[1], AutoresetMode.NEXT_STEP), (IDS[0], AutoresetMode.SAME_STEP)],
)
def test_vector_env_equals_gymnasiums_sync_vector_env_of_the_single_env_bit_for_bit(env_id, mode):
    """Native vector env = SyncVectorEnv (Gymnasium's autoreset) over single envs, with episodes ending
    inside the run (truncation) and observation noise (the random generators' order)."""
    n, options = 4, {"episode_steps": 7, "obs_noise": 1e-4}
    native = gymnasium.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **options
    )
    sync = SyncVectorEnv(
        [lambda: gymnasium.make(env_id, **options).unwrapped for _ in range(n)], autoreset_mode=mode
    )
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    got, want = native.reset(seed=3), sync.reset(seed=3)
    assert _equal(got[0], want[0])
    actions = np.random.default_rng(0).uniform(-1, 1, (20, n, 6))
    for a in actions:
        got, want = native.step(a), sync.step(a)
        for x, y in zip(got[:4], want[:4]):  # obs, rewards, terminated, truncated
            assert _equal(x, y)
        assert _equal(got[4]["tip_error_mm"], want[4]["tip_error_mm"])
        assert _equal(got[4]["saturated"], want[4]["saturated"])
        if mode == AutoresetMode.SAME_STEP and "final_obs" in want[4]:
            assert _equal(got[4]["_final_obs"], want[4]["_final_obs"])
            for x, y in zip(got[4]["final_obs"], want[4]["final_obs"]):
                assert (x is None and y is None) or _equal(x, y)
    assert native.single_observation_space == sync.single_observation_space


def test_autoreset_next_step_ignores_the_action_and_starts_the_next_episode():
    envs = ReachVectorEnv(num_envs=3, episode_steps=3)
    first, _ = envs.reset(seed=0)
    for _ in range(3):
        obs, rewards, terminated, truncated, _ = envs.step(np.full((3, 6), 0.7))
    assert truncated.all() and not terminated.any()
    obs, rewards, terminated, truncated, _ = envs.step(np.ones((3, 6)))  # ignored: the episodes restart
    assert not (terminated.any() or truncated.any())
    assert np.all(rewards == 0.0)
    assert np.all(obs[:, :12] == envs.config.y0)
    assert not np.array_equal(obs[:, 15:17], first[:, 15:17])  # each draws a new target
    obs, *_ = envs.step(np.full((3, 6), 0.5))
    assert np.all(np.any(obs[:, :12] != envs.config.y0, axis=1))  # and the one after moves again


def test_constant_action_for_one_second_equals_simulate():
    env = ReachEnv()
    obs, _ = env.reset(seed=0)
    preset = load_preset(DEFAULT_PRESET)
    tau = ACTION * np.array(preset.torque_limits)
    traj = simulate(preset.params, preset.q0, preset.qd0, tau=tau, t_end=1.0, dt=1e-3, method="rk4")
    for k in range(100):
        obs, *_ = env.step(ACTION)
        state = np.concatenate([traj.q[10 * (k + 1)], traj.qd[10 * (k + 1)]])
        assert np.max(np.abs(obs[:12] - state)) <= 1e-12
    assert np.max(np.abs(env.state - np.concatenate([traj.q[-1], traj.qd[-1]]))) <= 1e-12


def test_action_is_clipped_and_scaled_and_the_reward_is_its_formula():
    env = ReachEnv(tip_weight=3.0, effort_weight=0.7)
    clipped = ReachEnv(tip_weight=3.0, effort_weight=0.7)
    env.reset(seed=4)
    clipped.reset(seed=4)
    wild = np.array([2.0, -3.0, 0.5, 1.0, -0.25, 7.0])
    obs, reward, _, _, info = env.step(wild)
    obs_c, reward_c, _, _, info_c = clipped.step(np.clip(wild, -1, 1))
    assert _equal(obs, obs_c) and reward == reward_c
    assert info["saturated"] and info_c["saturated"]
    x, z, _ = tip_pose(env.state[:6])
    error = np.hypot(x - obs[15], z - obs[16])
    expected = -3.0 * error - 0.7 * np.mean(np.clip(wild, -1, 1) ** 2)
    assert reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert info["tip_error_mm"] == pytest.approx(1e3 * error, rel=1e-12)
    assert not env.step(np.full(6, 0.5))[4]["saturated"]
    with pytest.raises(ValueError, match="action: expected shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="action: expected finite"):
        env.step(np.full(6, np.nan))


@pytest.mark.parametrize("env_cls", [ReachEnv, TrackEnv])
def test_observation_is_the_state_the_tip_and_the_target_within_the_bounds(env_cls):
    env = env_cls()
    space = env.observation_space
    assert space.dtype == np.float64 and env.action_space.dtype == np.float32
    assert np.all(space.low[:3] == env.config.arm.params.min_length)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        assert space.contains(obs)
        assert np.array_equal(obs[:12], env.state)
        assert np.allclose(obs[12:15], tip_pose(env.state[:6]), rtol=0, atol=1e-14)
        obs, *_ = env.step(rng.uniform(-1, 1, 6))
    if env_cls is TrackEnv:  # the target's velocity is the derivative of its path
        period = env.config.control_period
        previous = obs[15:17]
        nxt, *_ = env.step(np.zeros(6))
        mid_rate = 0.5 * (obs[17:19] + nxt[17:19])
        assert np.allclose((nxt[15:17] - previous) / period, mid_rate, rtol=1e-4, atol=1e-9)
        assert np.hypot(*obs[17:19]) == pytest.approx(2 * np.pi * 0.05 / 5.0, rel=1e-12)
    noisy = env_cls(obs_noise=1e6)  # 1e6 standard deviations: beyond the bounds: clipped to them
    assert noisy.observation_space.contains(noisy.reset(seed=0)[0])


def test_episode_terminates_when_a_section_reaches_min_length():
    preset = load_preset(DEFAULT_PRESET)
    preset = dataclasses.replace(preset, params=dataclasses.replace(preset.params, min_length=0.25))
    env = ReachEnv(preset=preset, termination_penalty=50.0)
    env.reset(seed=0)
    push = np.array([-1.0, 0, 0, 0, 0, 0])  # shortens section 1 toward 0.3 - 0.08 m
    k, terminated, truncated = 0, False, False
    while not (terminated or truncated) and k < 300:
        obs, reward, terminated, truncated, info = env.step(push)
        k += 1
    assert terminated and not truncated
    assert info["status"] == STATUS_MIN_LENGTH
    assert reward < -50.0
    assert obs[0] > 0.25  # the last valid substep
    tau = push * np.array(preset.torque_limits)
    with pytest.raises(SimulationError) as stop:
        simulate(preset.params, preset.q0, preset.qd0, tau=tau, t_end=3.0, dt=1e-3, method="rk4")
    valid = len(stop.value.trajectory)  # sample `valid` is the first one too short
    assert k == -(-valid // 10)
    assert np.max(np.abs(obs[:6] - stop.value.trajectory.q[-1])) <= 1e-12


def test_rgb_array_draws_the_arm_where_the_model_puts_it():
    env = ReachEnv(render_mode="rgb_array")
    env.reset(seed=2)
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    for _ in range(60):
        env.step(np.array([0.8, 0.8, 0.8, 1.0, 1.0, 1.0]))
    moved = env.render()
    assert np.mean(np.any(moved != first, axis=-1)) > 0.002  # > 0.2 % of the pixels changed
    picture = ArmPicture(reach=1.2 * float(np.sum(env.config.y0[:3])))
    rows, cols = picture.pixels(np.array([tip_pose(env.state[:6])[:2]]))
    assert np.array_equal(moved[rows[0], cols[0]], SECTION_COLORS[2])
    vec = ReachVectorEnv(num_envs=2, render_mode="rgb_array")
    vec.reset(seed=2)
    frames = vec.render()
    assert frames is not None and len(frames) == 2 and np.array_equal(frames[0], first)


def test_human_mode_serves_the_scene_on_loopback():
    env = ReachEnv(render_mode="human")
    try:
        env.reset(seed=0)
        env.step(np.zeros(6))
        url = env._view.url
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
    finally:
        env.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"control_period": -0.01}, r"control_period: expected a number in \(0, 1\] s"),
        ({"substep": 0.003}, "substep: expected control_period / substep to be a whole number"),
        ({"episode_steps": 0}, r"episode_steps: expected a whole number in \[1, 1e9\]"),
        ({"tip_weight": float("nan")}, r"tip_weight: expected a number in \[0, 1e\+06\]"),
        ({"preset": "no_such_preset"}, "unknown preset 'no_such_preset'"),
    ],
)
def test_bad_options_are_refused_naming_the_field(options, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make("octarm/Reach-v0", **options)


@pytest.mark.filterwarnings("ignore:.*precision lowered by casting to float32")  # the wrapper's own Box
def test_vector_env_works_under_gymnasiums_vector_wrappers():
    envs = gymnasium.make_vec(
        "octarm/Reach-v0", num_envs=3, vectorization_mode="vector_entry_point", episode_steps=5
    )
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gymnasium.wrappers.vector.DtypeObservation(envs, np.float32)
    obs, _ = envs.reset(seed=0)
    assert obs.dtype == np.float32
    for _ in range(5):
        obs, _, _, truncated, info = envs.step(envs.action_space.sample())
    assert truncated.all()
    assert np.all(info["episode"]["l"] == 5)
