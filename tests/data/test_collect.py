"""Collection: rows equal a direct rollout; a killed collection resumes to the same dataset."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import envs
from vtrl.data import CollectConfig, collect, open_dataset, read_episode

ROOT = Path(__file__).resolve().parents[2]


def config(out, **kw):
    base = dict(tasks=["LiftBottle"], episodes=2, out=str(out), workers=2, bc_per_task=1, heldout_per_task=0)
    return CollectConfig(**{**base, **kw})


def test_collected_rows_equal_a_direct_expert_rollout(tmp_path):
    ds = open_dataset(collect(config(tmp_path / "ds"), progress=False), verify="full")
    assert ds.meta["seeds"] == {"LiftBottle": [0, 1]} and ds.meta["failures"] == {"LiftBottle": 0}
    assert ds.meta["env_ids"] == {"LiftBottle": "vtrl/LiftBottle-v1"} and ds.meta["expert"]["noise"] == 0.1
    env = gym.make("vtrl/LiftBottle-v1")
    for episode in ds.episodes():
        expert = envs.make_expert(env, noise=0.1, seed=episode.seed)
        obs, info = env.reset(seed=episode.seed)
        assert episode.hidden == info["hidden"] and set(episode.hidden) == set(env.unwrapped.hidden_variables)
        expert.reset()
        for row in range(episode.start, episode.start + episode.length):
            action = expert(obs)
            for key in obs:
                np.testing.assert_array_equal(ds.td[key][row].numpy(), obs[key], err_msg=key)
            np.testing.assert_array_equal(ds.td["action"][row].numpy(), expert.intended)  # the label, not the noise
            obs, _, terminated, truncated, info = env.step(action)
            assert bool(ds.td["success"][row]) == info["is_success"]
        assert terminated and episode.success
    assert not (tmp_path / "ds.staging").exists()
    assert collect(config(tmp_path / "ds"), progress=False) == tmp_path / "ds"  # rerun: nothing to do


def test_other_settings_cannot_reuse_a_staging_folder(tmp_path):
    staging = tmp_path / "ds.staging"
    staging.mkdir()
    (staging / "collect.json").write_text('{"noise": 0.5}')
    with pytest.raises(RuntimeError, match="other settings"):
        collect(config(tmp_path / "ds"), progress=False)


def test_failures_are_counted_and_optionally_kept(tmp_path):
    """At noise 0.2 the LiftBottle expert fails seed 4 of seeds 0-5 (and succeeds on the others). Kept or
    not, that failure is counted in the metadata; kept, it is the dataset's last episode."""
    small = {"image_size": 16, "tactile_shape": (8, 8)}  # the expert reads the state, not the images
    kept = open_dataset(collect(config(tmp_path / "kept", episodes=5, noise=0.2, keep_failures=True, **small),
                                progress=False))
    assert kept.meta["seeds"]["LiftBottle"] == [0, 1, 2, 3, 4]
    assert [e.success for e in kept.episodes()] == [True, True, True, True, False]
    assert kept.meta["failures"]["LiftBottle"] == 1
    skipped = open_dataset(collect(config(tmp_path / "skipped", episodes=5, noise=0.2, **small), progress=False))
    assert skipped.meta["seeds"]["LiftBottle"] == [0, 1, 2, 3, 5]  # seed 4 left out
    assert all(e.success for e in skipped.episodes()) and skipped.meta["failures"]["LiftBottle"] == 1


def test_a_truncated_staging_episode_is_collected_again(tmp_path, monkeypatch):
    """An episode file cut short in the staging folder (a full disk, a copy interrupted) is dropped and its
    seed collected again: the dataset holds the episode the expert plays on that seed."""
    import vtrl.data.collection as collection

    cfg = config(tmp_path / "ds", workers=1, image_size=16, tactile_shape=(8, 8))

    def fail(*args, **kwargs):
        raise RuntimeError("stop before publishing")

    with monkeypatch.context() as m:
        m.setattr("vtrl.data.dataset.build_dataset", fail)
        with pytest.raises(RuntimeError, match="stop before publishing"):
            collect(cfg, progress=False)
    episode = tmp_path / "ds.staging" / "LiftBottle" / "0000001.npz"
    steps, *_ = read_episode(episode)
    episode.write_bytes(episode.read_bytes()[: episode.stat().st_size // 2])
    ds = open_dataset(collection.collect(cfg, progress=False), verify="full")
    assert ds.meta["seeds"] == {"LiftBottle": [0, 1]}
    last = ds.episodes()[1]
    assert last.seed == 1 and last.length == len(steps["action"])
    for key, value in steps.items():
        np.testing.assert_array_equal(ds.td[key][last.start:last.start + last.length].numpy(), value, err_msg=key)


@pytest.mark.slow
def test_a_killed_collection_resumes_to_the_uninterrupted_result(tmp_path):
    args = ["--tasks", "LiftBottle", "--episodes", "6", "--workers", "1", "--bc-per-task", "2", "--heldout-per-task", "1"]
    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "recipes.collect", *args, "--out", str(killed)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    staging = tmp_path / "killed.staging" / "LiftBottle"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(staging.glob("*.npz"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = len(list(staging.glob("*.npz")))
    assert 2 <= done_before < 6 and not killed.exists()

    cfg = CollectConfig(tasks=["LiftBottle"], episodes=6, out=str(killed), workers=2, bc_per_task=2, heldout_per_task=1)
    resumed = open_dataset(collect(cfg, progress=False), verify="full")
    cfg.out = str(tmp_path / "straight")
    straight = open_dataset(collect(cfg, progress=False), verify="full")
    for key in resumed.td.keys():
        np.testing.assert_array_equal(resumed.td[key].numpy(), straight.td[key].numpy(), err_msg=key)
    drop = {"created"}
    assert {k: v for k, v in resumed.meta.items() if k not in drop} == {k: v for k, v in straight.meta.items() if k not in drop}
