"""Task-specific tests of PullOutDrawer v1: the randomisation, the hidden friction (set on the slide,
invisible, felt as slip in the shear), the pinch's holding force, the over-squeeze, success and reward."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs.experts.base import ScriptedExpert
from envs.experts.pull_out_drawer import FINGER_KP, gripper_action, shear_along_pull
from envs.tasks.pull_out_drawer import (
    HANDLE_FRICTION,
    HANDLE_HALF_THICKNESS,
    OPEN_TARGET,
    SQUEEZE_FLOOR,
    SQUEEZE_RATIO,
    PullOutDrawerEnv,
    grasp_quat,
)
from tests.envs.dense_episode import expert_dense_rewards


@pytest.fixture(scope="module")
def env():
    e = PullOutDrawerEnv(rgb=False, tactile_noise_std=0.0)
    yield e
    e.close()


def pinch(env, friction_log2: float, squeeze: float, seed: int = 4) -> ScriptedExpert:
    """Noise-free: above the handle, down around it, close with ``squeeze`` N per pad."""
    env.reset(seed=seed, options={"hidden": {"friction_log2": friction_log2}})
    ex = ScriptedExpert(env, noise=0.0)
    handle = env.handle_pos()
    for dz, n in ((0.05, 14), (0.0, 12)):
        for _ in range(n):
            env.step(ex.servo(handle + [0, 0, dz], grasp_quat(), -1.0))
    for _ in range(4):
        env.step(ex.servo(handle, grasp_quat(), gripper_action(HANDLE_HALF_THICKNESS - squeeze / FINGER_KP)))
    assert env._grasped(), "the pinch missed the handle"
    return ex


def pull(env, ex, squeeze: float, steps: int, speed: float = 0.002) -> list[dict]:
    """Pull along -y at ``speed`` m a step holding ``squeeze`` N; the observations."""
    start = env.target_pos
    frames = []
    for t in range(steps):
        target = start + [0.0, -speed * (t + 1), 0.0]
        obs, *_ = env.step(ex.servo(target, grasp_quat(), gripper_action(env.gap / 2 - squeeze / FINGER_KP)))
        frames.append(obs)
    return frames


def test_randomisation_and_the_hidden_friction_on_the_slide(env):
    assert PullOutDrawerEnv.hidden_variables == ("friction_log2",)
    for seed in range(5):
        _, info = env.reset(seed=seed)
        s = env.sample
        assert info["hidden"] == {"friction_log2": s["friction_log2"]}
        assert env.model.dof_frictionloss[env._drawer_dof] == pytest.approx(2.0 ** s["friction_log2"])
        np.testing.assert_allclose(env.privileged_state()["cabinet_pos"], [s["cabinet_x"], s["cabinet_y"], 0.0])
        assert env.opening == 0.0 and not env.over_squeezed
        assert "friction" not in str(sorted(env.privileged_state()))
    with pytest.raises(ValueError, match="friction_log2"):
        PullOutDrawerEnv(rgb=False, extra={"friction_log2": (1.0, 5.0)})


def test_a_pinch_holds_a_light_drawer_and_slips_on_a_stiff_one_and_the_shear_shows_it(env):
    """The pinch holds up to 2 x 0.5 x its squeeze: 8 N holds a 4 N drawer, not a 16 N one."""
    squeeze = 8.0
    ex = pinch(env, 2.0, squeeze)  # 4 N
    frames = pull(env, ex, squeeze, 8)
    held = env.opening
    assert held > 0.012, held  # follows the hand (16 mm of pull), up to the hand's lag and creep
    s = shear_along_pull(frames[-1])
    assert s is not None and s < 0.3, s  # held: the markers barely move

    ex = pinch(env, 4.0, squeeze)  # 16 N: more than the pinch's 8 N
    frames = pull(env, ex, squeeze, 8)
    assert env.opening < 0.003, env.opening  # the drawer stays, the pads slide along the handle
    slipped = [shear_along_pull(f) for f in frames[:2]]
    # The slip shows in the markers at once (over 1 mm in the first step: 0.1 mm held), while the
    # drawer has not moved 3 mm (half a camera pixel at the drawer).
    assert all(v is not None for v in slipped) and slipped[0] > 1.0, slipped
    assert 2 * HANDLE_FRICTION * squeeze < 16.0


def test_the_runners_resist_with_their_friction_while_the_drawer_slides(env):
    ex = pinch(env, 3.0, 14.0)  # 8 N, held by 14 N
    pull(env, ex, 14.0, 6)
    assert env.opening > 0.008
    assert env.runner_load == pytest.approx(8.0, rel=0.01)
    assert env.peak_load == pytest.approx(8.0, rel=0.01)
    assert env.squeeze_limit() == pytest.approx(SQUEEZE_FLOOR + SQUEEZE_RATIO * 8.0 / (2 * HANDLE_FRICTION))
    assert env.over_squeezed  # (14 N before any pull: over the 2 N floor; see the next test)


def test_a_hard_squeeze_before_any_pull_is_an_over_squeeze_that_forbids_success(env):
    ex = pinch(env, 1.7, 10.0)  # a 3 N drawer pinched with 10 N before any load: over the 2 N floor
    assert env.over_squeezed
    pull(env, ex, 10.0, 40, speed=0.003)
    assert env.opening >= OPEN_TARGET  # pulled out, but over-squeezed: no success, no reward
    assert not env._is_success() and env._dense_reward() == 0.0


def test_success_and_dense_reward():
    env = PullOutDrawerEnv(rgb=False, reward_type="dense", tactile_noise_std=0.0)
    env.reset(seed=2)
    _, reward, *_ = env.step(np.zeros(7, np.float32))
    d = np.linalg.norm(env.hand_pos - env.handle_pos())
    assert reward == pytest.approx(0.2 * np.exp(-d / 0.03))  # not grasped: reach only
    expert = envs.make_expert(env, noise=0.1, seed=2)  # the collection's noise (the expert is tuned at it)
    obs, _ = env.reset(seed=2)
    rewards = expert_dense_rewards(env, expert, obs, 120)
    assert env.opening >= OPEN_TARGET and env._grasped() and not env.over_squeezed
    assert 0.8 < max(rewards[:-1]) < 1.0  # 0.2 reach + 0.2 grasp + 0.6 x nearly open, before success
    env.close()


def test_dense_reward_follows_its_formula_at_every_step():
    """Every step of an expert episode before its success (which earns 1), the reward is the docstring's
    ``0.2 exp(-d / 0.03) + 0.2 grasp + 0.6 grasp clip(opening / 0.06, 0, 1)``, the grasp read from MuJoCo's
    contact list and the opening from the drawer's joint by name; 0 once over-squeezed."""
    env = PullOutDrawerEnv(rgb=False, reward_type="dense", tactile_noise_std=0.0)
    m, d = env.model, env.data
    handle = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "handle")
    slide = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "drawer")]
    pads = {env.pads[side].geom_id for side in ("left", "right")}
    expert = envs.make_expert(env, noise=0.1, seed=2)  # the collection's noise (the expert is tuned at it)
    obs, _ = env.reset(seed=2)
    expert.reset()
    seen = set()
    for _ in range(120):
        obs, reward, terminated, truncated, info = env.step(expert(obs))
        if terminated:
            break
        touching = {g2 if g1 == handle else g1 for g1, g2 in d.contact.geom[: d.ncon].tolist() if handle in (g1, g2)}
        grasp = pads <= touching
        opened = np.clip(d.qpos[slide] / 0.06, 0.0, 1.0)
        reach = np.exp(-np.linalg.norm(env.hand_pos - d.geom_xpos[handle]) / 0.03)
        assert reward == pytest.approx(0.2 * reach + 0.2 * grasp + 0.6 * grasp * opened, abs=1e-12)
        seen |= {("grasp", grasp), ("open", 0.0 < opened < 1.0)}
    assert terminated and info["is_success"] and reward == 1.0
    assert env.opening >= OPEN_TARGET and env._grasped() and not env.over_squeezed
    assert seen == {("grasp", True), ("grasp", False), ("open", True), ("open", False)}
    env.over_squeezed = True
    assert env._dense_reward() == 0.0
    env.close()
