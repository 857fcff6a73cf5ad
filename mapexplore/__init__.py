"""mapexplore: reinforcement learning for autonomous exploration and mapping of floor plans."""

from __future__ import annotations

from mapexplore.config import register_resolvers

__version__ = "0.1.0"

GYM_ID = "mapexplore/Explore-v0"


def _register_gymnasium() -> None:
    import gymnasium

    if GYM_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYM_ID,
            entry_point="mapexplore.envs.gym_env:ExploreGymEnv",
            max_episode_steps=1000,
        )


_register_gymnasium()
register_resolvers(schema=False)  # the schema imports torch: registered where configs are composed
