"""Task-specific tests of PressToaster v1: the latch (a catch that holds a lever pressed past it),
the short press that springs back, the over-press that jams, the one stroke, the click as a drop in the pad's
force, the camera that does not show the latch, and the dense reward (against its formula)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs.experts.base import ScriptedExpert
from envs.experts.press_toaster import GRIP, HOVER, LIFT, PAD_GAP, PressToasterExpert
from envs.tasks.press_toaster import CATCH_IN, HAND_QUAT, KNOB_RADIUS, OVERTRAVEL, PressToasterEnv
from tests.envs.dense_episode import expert_dense_rewards

LATCH_MM = 18.0


@pytest.fixture(scope="module")
def env():
    e = PressToasterEnv(rgb=False, tactile_noise_std=0.0)
    yield e
    e.close()


def press(env, depth: float, latch_mm: float = LATCH_MM, seed: int = 0, reset: bool = True):
    """Noise-free (after ``env.reset`` unless ``reset`` is False: a press again): line the pads up around the knob, press the commanded hand ``depth`` m below the
    upper pad's first contact at 1 mm a step, hold it there for 5 steps, lift it off. Returns, per
    pressing step, the upper pad's force as its indentation shows it, its mean shear along the rows
    inside the contact and the lever's depth; and whether the episode terminated."""
    if reset:
        env.reset(seed=seed, options={"hidden": {"latch_depth_mm": latch_mm}})
    ex = ScriptedExpert(env, noise=0.0)
    over = env.knob_rest() + np.array([0.0, 0.0, KNOB_RADIUS + HOVER - 0.5 * PAD_GAP])
    pad = env.pads["left"]
    forces, shears, depths = [], [], []

    def go(pos, steps):
        for _ in range(steps):
            obs, _, terminated, _, _ = env.step(ex.servo(pos, HAND_QUAT, GRIP))
            if terminated:
                return obs, True
        return obs, False

    go(over - np.array([0.035, 0.0, 0.0]), 15)
    go(over, 10)
    for i in range(round(1000 * (depth + HOVER))):
        obs, _ = go(over - np.array([0.0, 0.0, 0.001 * (i + 1)]), 1)
        forces.append(pad.stiffness * pad.pixel_area * float(obs["tactile_depth_left"].sum()))
        inside = obs["tactile_depth_left"] > 0
        shears.append(float(obs["tactile_shear_left"][..., 1][inside].mean()) if inside.any() else 0.0)
        depths.append(env.lever_depth)
    go(over - np.array([0.0, 0.0, depth + HOVER]), 5)  # hold: the hand catches up with its command
    _, terminated = go(over + np.array([0.0, 0.0, LIFT]), 10)
    return np.array(forces), np.array(shears), np.array(depths), terminated


def test_a_press_past_the_click_latches_and_the_lever_stays_down(env):
    _, _, _, terminated = press(env, 1e-3 * LATCH_MM + 0.003)
    assert terminated and not env.jammed and not env.released_early
    assert 1e-3 * LATCH_MM <= env.lever_depth <= 1e-3 * LATCH_MM + OVERTRAVEL  # held down, above the stop
    assert not any(env.pads_touching({env._knob_geom}))


def test_a_short_press_springs_back(env):
    _, _, depths, terminated = press(env, 1e-3 * LATCH_MM - 0.004)
    assert not terminated and not env.jammed
    assert depths.max() > 1e-3 * LATCH_MM - 0.006  # it was pressed most of the way
    assert env.lever_depth < 0.003  # the spring returned it (less what the catch ball's friction holds)


def test_an_over_press_jams_the_toaster(env):
    _, _, _, terminated = press(env, 1e-3 * LATCH_MM + OVERTRAVEL + 0.004)
    assert env.jammed and not terminated
    env.step(np.zeros(7, np.float32))
    assert not env._is_success()


def test_one_stroke_a_press_let_go_short_of_the_click_spends_the_toaster(env):
    """The touch-blind probe (press, let go, look whether the lever stayed down, press deeper) fails:
    the deeper press latches the lever, but the first one was released early."""
    _, _, _, terminated = press(env, 1e-3 * LATCH_MM - 0.004)
    assert not terminated and env.released_early and env.lever_depth < 0.003
    _, _, _, terminated = press(env, 1e-3 * LATCH_MM + 0.003, reset=False)  # alone, this press succeeds (above)
    assert env._latched() and not env.jammed and not any(env.pads_touching({env._knob_geom}))
    assert not terminated and not env._is_success() and env._dense_reward() == 0.0


def test_the_click_is_a_drop_in_the_pads_force_and_a_shear_event_at_the_latch(env):
    for latch in (8.0, 18.0, 30.0):
        forces, shears, depths, _ = press(env, 1e-3 * latch + 0.004, latch_mm=latch)
        peak = int(np.argmax(forces))
        # The spring alone: about 100 N/m; the ramp lifts the force well above that, the click drops it.
        assert forces[peak] > 100.0 * depths[peak] + 2.0, (forces[peak], depths[peak])
        assert forces[peak + 1 : peak + 3].min() < 0.6 * forces[peak]  # within two steps
        assert abs(depths[peak] - 1e-3 * latch) < 0.003  # the click is at the hidden depth
        assert np.all(np.diff(forces[: peak - 4]) > -0.05)  # before the ramp, the force only rises
        # The ramp pushes the knob along the pad's rows (the lever's play), the click lets it back.
        assert abs(shears[: peak - 4]).max() < 0.01
        assert shears[peak] > 0.05 and shears[peak + 1 : peak + 3].min() < shears[peak] - 0.05, shears[peak - 2 : peak + 3]


def test_the_camera_does_not_show_the_latch():
    cam = PressToasterEnv(tactile=False)
    low, _ = cam.reset(seed=4, options={"hidden": {"latch_depth_mm": 8.0}})
    high, _ = cam.reset(seed=4, options={"hidden": {"latch_depth_mm": 28.0}})
    np.testing.assert_array_equal(low["rgb"], high["rgb"])
    cam.close()


def test_latch_range_outside_the_carriage_is_refused():
    with pytest.raises(ValueError, match="latch_depth_mm must lie in"):
        PressToasterEnv(rgb=False, extra={"latch_depth_mm": (2.0, 20.0)})


def test_dense_reward_rises_with_the_press_and_is_zero_once_jammed():
    dense = PressToasterEnv(rgb=False, reward_type="dense")
    dense.reset(seed=0, options={"hidden": {"latch_depth_mm": LATCH_MM}})
    rewards = expert_dense_rewards(dense, PressToasterExpert(dense, noise=0.0), dense._obs, 100)
    assert rewards[len(rewards) // 2] > rewards[0]
    dense.jammed = True
    assert dense._dense_reward() == 0.0
    dense.close()


def _touching(env, a: int, b: int) -> bool:
    """Whether geoms ``a`` and ``b`` are in contact, read from MuJoCo's contact list."""
    return any({g1, g2} == {a, b} for g1, g2 in env.data.contact.geom[: env.data.ncon].tolist())


def test_dense_reward_follows_its_formula_at_every_step():
    """Every step of an expert episode before its success (which earns 1), the reward is the docstring's
    ``0.2 exp(-d / 0.03) + 0.2 press + 0.4 clip(q / latch_depth, 0, 1) + 0.2 latched``, each term computed from
    the model by name (the knob's top, the lever's and the catch's joints, the contact list); each term takes its
    values on the way."""
    dense = PressToasterEnv(rgb=False, reward_type="dense", tactile_noise_std=0.0)
    obs, _ = dense.reset(seed=0, options={"hidden": {"latch_depth_mm": LATCH_MM}})
    m, d = dense.model, dense.data
    qpos = {name: m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)] for name in ("lever", "catch")}
    knob = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "knob")
    lever = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "lever")
    pads = [dense.pads[side].geom_id for side in ("left", "right")]
    ex = PressToasterExpert(dense, noise=0.0)
    ex.reset()
    seen = set()
    for _ in range(100):
        obs, reward, terminated, _, _ = dense.step(ex(obs))
        top = d.xpos[lever] + [0.0, 0.0, KNOB_RADIUS]
        press = any(_touching(dense, knob, pad) for pad in pads)
        q = d.qpos[qpos["lever"]]
        latched = q >= 1e-3 * LATCH_MM - 0.0015 and d.qpos[qpos["catch"]] > CATCH_IN
        expected = (0.2 * np.exp(-np.linalg.norm(d.geom_xpos[pads[0]] - top) / 0.03) + 0.2 * press
                    + 0.4 * np.clip(q / (1e-3 * LATCH_MM), 0.0, 1.0) + 0.2 * latched)
        if terminated:  # success: the sparse 1
            break
        assert reward == pytest.approx(expected, abs=1e-12)
        seen |= {("press", press), ("latched", latched), ("depth", 0.0 < q < 1e-3 * LATCH_MM)}
    assert terminated and reward == 1.0
    assert seen >= {("press", True), ("press", False), ("latched", True), ("latched", False), ("depth", True)}
    dense.close()


def test_the_expert_reads_the_click_not_the_latch(env):
    """Two latch depths, the same seed: the expert lets go at each one's click (its press depth
    follows the hidden depth it never reads), and succeeds both times."""
    released = {}
    for latch in (10.0, 24.0):
        obs, _ = env.reset(seed=2, options={"hidden": {"latch_depth_mm": latch}})
        ex = PressToasterExpert(env, noise=0.0)
        ex.reset()
        for _ in range(100):
            obs, _, terminated, _, _ = env.step(ex(obs))
            if ex.phase == ex.LIFT_OFF and latch not in released:
                released[latch] = ex._descent
            if terminated:
                break
        assert terminated, latch
    assert released[24.0] - released[10.0] == pytest.approx(0.014, abs=0.003)
