"""A task of "someone else's" package for the ``register_task`` tests: its import registers a Gymnasium id,
as a user's package does; nothing in ``envs`` knows it. (It is LiftBottle at small sizes, under its own id.)"""

import gymnasium as gym

import envs  # noqa: F401  (the entry point's module; a user's package imports its own)

ENV_ID = "custom/SmallLift-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="envs.tasks.lift_bottle:LiftBottleEnv", max_episode_steps=20,
                 kwargs={"image_size": 16, "tactile_shape": (8, 8)})
