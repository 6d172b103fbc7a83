"""The tasks' dense-reward tests share one episode: the expert from a given observation until success."""

from __future__ import annotations


def expert_dense_rewards(env, expert, obs, steps: int) -> list[float]:
    """Run ``expert`` (reset here) on the dense-reward ``env`` from ``obs`` for at most ``steps`` steps.
    Checks that every reward lies in [0, 1], that the episode ends in success, and that only the success
    step earns 1.0; returns the rewards."""
    expert.reset()
    rewards, terminated, info = [], False, {}
    for _ in range(steps):
        obs, reward, terminated, _, info = env.step(expert(obs))
        rewards.append(reward)
        assert 0.0 <= reward <= 1.0, reward
        if terminated:
            break
    assert terminated and info["is_success"] and rewards[-1] == 1.0, (terminated, rewards[-3:])
    assert max(rewards[:-1]) < 1.0
    return rewards
