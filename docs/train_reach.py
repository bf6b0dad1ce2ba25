"""Train a policy on ``octarm/Reach-v0`` with stable-baselines3's PPO on the native vector environment.

    pip install "octarm_app[rl]" "stable-baselines3>=2.3"
    python docs/train_reach.py [--envs 64] [--steps 2000000] [--show]

The native vector environment (one Numba call steps every arm) is handed to
stable-baselines3 through `SB3VecEnv`, a thin adapter: stable-baselines3 has
its own vector API, which restarts an episode in the step that ends it and
passes the last observation as ``info["terminal_observation"]``; the
environment is made with ``autoreset_mode="SameStep"``, which does exactly
that. After training, the tip error of the deterministic policy is measured
on 20 new episodes and, with ``--show``, one episode plays in the browser in
this project's scene (``render_mode="human"``, a URL on 127.0.0.1).

Not part of the test suite. Written against stable-baselines3's documented
``VecEnv`` and ``PPO`` API (2.x).
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

import octarm_app.envs  # noqa: F401  (registers octarm/Reach-v0)


class SB3VecEnv(VecEnv):
    """A Gymnasium 1.x vector environment in SAME_STEP autoreset mode as a stable-baselines3 VecEnv."""

    def __init__(self, envs: gymnasium.vector.VectorEnv):
        self.envs = envs
        super().__init__(envs.num_envs, envs.single_observation_space, envs.single_action_space)
        self._actions = None
        self._seed = None

    def reset(self):
        obs, _ = self.envs.reset(seed=self._seed)
        self._seed = None
        return obs

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.envs.step(self._actions)
        dones = terminated | truncated
        infos = [{"tip_error_mm": float(info["tip_error_mm"][i])} for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self):
        self.envs.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.envs, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        raise NotImplementedError("the native vector environment has no per-arm attributes")

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError("the native vector environment has no per-arm methods")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))


def evaluate(model, episodes: int = 20) -> float:
    """Mean final tip error [mm] of the deterministic policy over new episodes."""
    env = gymnasium.make("octarm/Reach-v0")
    errors = []
    for seed in range(10_000, 10_000 + episodes):
        obs, _ = env.reset(seed=seed)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        errors.append(info["tip_error_mm"])
    return float(np.mean(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64, help="arms stepped together (default 64)")
    parser.add_argument("--steps", type=int, default=2_000_000, help="environment steps to train for")
    parser.add_argument("--show", action="store_true", help="play one episode in the browser afterwards")
    parser.add_argument("--out", default="reach_ppo.zip", help="where to save the policy")
    args = parser.parse_args()
    envs = gymnasium.make_vec(
        "octarm/Reach-v0",
        num_envs=args.envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
    )
    venv = VecMonitor(SB3VecEnv(envs))
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=4096, gamma=0.99, verbose=1, seed=0)
    model.learn(total_timesteps=args.steps)
    model.save(args.out)
    print(f"saved {args.out}; mean final tip error over 20 new episodes: {evaluate(model):.1f} mm")
    if args.show:
        env = gymnasium.make("octarm/Reach-v0", render_mode="human")  # prints the viewer's URL
        obs, _ = env.reset(seed=0)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        input("episode shown; press Enter to close the viewer ")
        env.close()


if __name__ == "__main__":
    main()
