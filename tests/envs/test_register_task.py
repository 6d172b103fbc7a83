"""Any Gymnasium task: ``envs.register_task`` makes it a task the recipes run by name, a Gymnasium id works as
it is, success is the step info's ``is_success``, and spawned workers receive the ``Task`` whole."""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import envs
from envs.experts.lift_bottle import LiftBottleExpert

ROOT = Path(__file__).resolve().parents[2]
GYM_ID = "tests.envs.custom_task:custom/SmallLift-v0"


@pytest.fixture
def registered():
    """``SmallLift`` registered with LiftBottle's expert (taken out again after the test)."""
    task = envs.register_task("SmallLift", GYM_ID, expert=LiftBottleExpert)
    yield task
    del envs.TASKS["SmallLift"]


def test_a_registered_task_runs_by_name_with_its_expert(registered):
    assert registered == envs.Task("SmallLift", "custom/SmallLift-v0", "tests.envs.custom_task",
                                   "envs.experts.lift_bottle:LiftBottleExpert")
    assert envs.resolve_task("SmallLift") is registered and envs.resolve_task(GYM_ID) is registered
    env = envs.make_env("SmallLift")
    assert env.observation_space["rgb"].shape == (16, 16, 3) and env.spec.max_episode_steps == 20
    episode = envs.run_expert(env, seed=0, keep=True)  # make_expert finds the expert by the env's class
    assert episode.length <= 20 and len(episode.successes) == episode.length
    env.close()


def test_an_env_id_is_a_task_without_an_expert():
    task = envs.resolve_task("vtrl/InsertHole-v1")
    assert task is envs.TASKS["InsertHole"]  # a built-in's id is the built-in
    bare = envs.resolve_task(GYM_ID)  # not registered as a task: named by its id, no expert
    assert (bare.name, bare.env_id, bare.module, bare.expert) == (GYM_ID, "custom/SmallLift-v0",
                                                                  "tests.envs.custom_task", None)
    with pytest.raises(ValueError, match="has no scripted expert"):
        envs.make_expert(envs.make_env(bare), task=bare)
    with pytest.raises(ValueError, match="unknown task 'Nope'.*register_task"):
        envs.make_env("Nope")
    with pytest.raises(ValueError, match="a built-in task"):
        envs.register_task("LiftBottle", "vtrl/LiftBottle-v1")


def test_success_is_the_step_infos_is_success():
    class NoSuccess(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {k: v for k, v in info.items() if k != "is_success"}

    env = NoSuccess(envs.make_env("LiftBottle", image_size=16, tactile_shape=(8, 8)))
    with pytest.raises(KeyError, match=r"no 'is_success'.*info\['is_success'\]"):
        envs.run_episode(env, lambda obs: env.action_space.sample(), seed=0)


#: A fresh interpreter (the user's script): registers the task, then steps it in a ParallelEnv of 2 spawned
#: workers through vtrl's factory. The workers' envs have never heard of "SmallLift".
SPAWNED = f"""
import functools
import envs
from torchrl.envs import ParallelEnv
from vtrl.rl.env import make_task_env
envs.register_task("SmallLift", "{GYM_ID}")
env = ParallelEnv(2, functools.partial(make_task_env, envs.resolve_task("SmallLift")), mp_start_method="spawn")
td = env.rollout(3)
assert td["next", "rgb"].shape == (2, 3, 16, 16, 3), td
assert td["next", "is_success"].shape == (2, 3, 1)
env.close()
print("ok")
"""


@pytest.mark.slow
def test_spawned_parallel_env_workers_make_a_registered_task():
    proc = subprocess.run([sys.executable, "-c", SPAWNED], cwd=ROOT, capture_output=True, text=True, timeout=500,
                          env={"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), proc.stderr[-3000:]
