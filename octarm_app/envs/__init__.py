"""Gymnasium environments of the arm (docs/envs.md): ``octarm/Reach-v0`` and ``octarm/Track-v0``.

Importing this module registers both, each with a native vector form::

    import gymnasium
    import octarm_app.envs  # noqa: F401  (or name the module in the id:)
    env = gymnasium.make("octarm_app.envs:octarm/Reach-v0", control_period=0.01)
    envs = gymnasium.make_vec("octarm/Reach-v0", num_envs=256, vectorization_mode="vector_entry_point")

Needs the ``rl`` extra (``pip install "octarm_app[rl]"``: gymnasium).
"""

import gymnasium

from .config import EnvConfig
from .single import ArmEnv, ReachEnv, TrackEnv
from .vector import ArmVectorEnv, ReachVectorEnv, TrackVectorEnv

__all__ = ["ArmEnv", "ArmVectorEnv", "EnvConfig", "ReachEnv", "ReachVectorEnv", "TrackEnv", "TrackVectorEnv"]

for _name, _single, _vector in (
    ("Reach", "ReachEnv", "ReachVectorEnv"),
    ("Track", "TrackEnv", "TrackVectorEnv"),
):
    if f"octarm/{_name}-v0" not in gymnasium.registry:
        gymnasium.register(
            id=f"octarm/{_name}-v0",
            entry_point=f"octarm_app.envs.single:{_single}",
            vector_entry_point=f"octarm_app.envs.vector:{_vector}",
            # Episodes end inside the environment (``episode_steps``), so that the vector form truncates too.
            max_episode_steps=None,
        )
