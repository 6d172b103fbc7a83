"""Task-specific tests of WipeBoard v1: a press inside the force window erases the trace and the camera
sees it go, a light one leaves it, a hard one scratches the board; the pad's indentation shows the force
and the tilt; the camera shows neither the drop nor the tilt; and the dense reward."""

from __future__ import annotations

import math

import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs.base import MAX_GAP
from envs.experts.base import ScriptedExpert
from envs.experts.wipe_board import GRIP, LINE_UP, WipeBoardExpert
from envs.tasks.wipe_board import BOARD_TOP, CLEAR_FORCE, HAND_QUAT, MAX_FORCE, N_SEGMENTS, SEGMENT_PITCH, WipeBoardEnv
from tests.envs.dense_episode import expert_dense_rewards


@pytest.fixture(scope="module")
def env():
    e = WipeBoardEnv(rgb=False, tactile_noise_std=0.0)
    yield e
    e.close()


def surface_at(env, y: float) -> float:
    """The real surface's height at ``y`` (m, world): the hidden drop and tilt, for the tests only."""
    s = env.sample
    return BOARD_TOP - 1e-3 * s["surface_drop_mm"] + math.tan(math.radians(s["tilt_deg"])) * (y - s["board_y"])


def wipe(env, depth, drop: float = 0.0, tilt: float = 0.0, seed: int = 0, speed: float = 0.003):
    """Noise-free: slide the open pads around the board's edge, lower the upper pad's commanded face
    ``depth`` m below the real surface (following it along the trace; ``depth`` may be a function of
    the pad's y) and wipe the whole trace once at ``speed`` m a step, lift the pad 6 mm and move the
    hand back off the board. Returns the pad's y and force after each wiping step, the last wiping
    observation and whether the episode terminated."""
    depth_at = depth if callable(depth) else (lambda y: depth)
    env.reset(seed=seed, options={"hidden": {"surface_drop_mm": drop, "tilt_deg": tilt}})
    ex = ScriptedExpert(env, noise=0.0)
    segments = env.segment_centres()
    x, ends = segments[0, 0], (segments[0, 1] - SEGMENT_PITCH - 0.003, segments[-1, 1] + SEGMENT_PITCH + 0.003)
    hover = env.highest_surface() + 0.002

    def go(pos, steps):
        terminated, obs = False, None
        for _ in range(steps):
            obs, _, terminated, _, _ = env.step(ex.servo(pos, HAND_QUAT, GRIP))
            if terminated:
                break
        return obs, terminated

    def tcp(x_, y_, face):
        return np.array([x_, y_, face - MAX_GAP / 2.0])

    go(tcp(env.free_edge_x() - LINE_UP, ends[0], hover), 15)
    go(tcp(x, ends[0], hover), 10)
    for face in np.arange(hover, surface_at(env, ends[0]) - depth_at(ends[0]), -0.001):
        go(tcp(x, ends[0], face), 1)
    go(tcp(x, ends[0], surface_at(env, ends[0]) - depth_at(ends[0])), 3)
    ys, forces, obs = [], [], None
    for y in np.arange(ends[0], ends[1], speed):
        obs, terminated = go(tcp(x, y, surface_at(env, y) - depth_at(y)), 1)
        ys.append(y)
        forces.append(env.press_force)
    _, up = go(tcp(x, ends[1], surface_at(env, ends[1]) + 0.006), 5)
    _, back = go(tcp(env.free_edge_x() - LINE_UP, ends[1], surface_at(env, ends[1]) + 0.006), 15)
    return np.array(ys), np.array(forces), obs, terminated or up or back


def test_a_press_inside_the_window_erases_the_trace_and_succeeds_once_lifted(env):
    _, forces, _, terminated = wipe(env, 0.0015, drop=3.0, tilt=2.0)
    assert terminated and env.erased.all() and not env.scratched
    assert CLEAR_FORCE < np.median(forces) < MAX_FORCE
    assert not env.model.geom_rgba[env._segments, 3].any()  # what the camera renders: the white board


def test_a_light_press_leaves_the_trace(env):
    _, forces, _, terminated = wipe(env, 0.0001, drop=-4.0, tilt=-2.0)  # the face 0.1 mm into the surface
    assert not terminated and not env.erased.any() and not env.scratched
    assert (forces > 0.0).mean() > 0.5 and np.median(forces) < CLEAR_FORCE, forces  # in contact, mostly under 2 N


def test_segments_are_erased_only_where_the_pad_pressed_enough(env):
    """Pressed lightly (in contact, under ``CLEAR_FORCE``) over the trace's first four segments and firmly
    once the pad's face has passed them, it erases the last three only."""
    env.reset(seed=2)
    segments = env.segment_centres()
    half = env.model.geom_size[env.pads["left"].geom_id, 0]  # the face's half width along y
    switch = segments[3, 1] + half + 0.002
    ys, forces, _, terminated = wipe(env, lambda y: 0.0015 if y > switch else 0.0002, seed=2)
    assert not terminated and env.erased.tolist() == [False] * 4 + [True] * (N_SEGMENTS - 4)
    light = forces[(ys > segments[0, 1] - half) & (ys < switch)]
    assert (light > 0.0).mean() > 0.5 and light.max() < CLEAR_FORCE, light  # in contact (it skips a little), too light


def test_a_hard_press_scratches_the_board(env):
    _, forces, _, terminated = wipe(env, 0.005, drop=-2.0)
    assert env.scratched and not terminated
    assert forces.mean() > MAX_FORCE
    assert env._dense_reward() == 0.0


def test_the_force_grows_about_3_4_newtons_per_mm_of_press(env):
    """The docstring's figures: the pad held still, its commanded face 1, 2 and 3 mm into the surface."""
    env.reset(seed=1, options={"hidden": {"surface_drop_mm": 1.0, "tilt_deg": 0.0}})
    ex = ScriptedExpert(env, noise=0.0)
    segments = env.segment_centres()
    x, y = segments[0, 0], segments[0, 1] - SEGMENT_PITCH
    hover = env.highest_surface() + 0.002
    for pos in ((env.free_edge_x() - LINE_UP, y, hover), (x, y, hover)):
        for _ in range(15):
            env.step(ex.servo(np.array(pos) - np.array([0, 0, MAX_GAP / 2.0]), HAND_QUAT, GRIP))
    forces = []
    for depth in (0.001, 0.002, 0.003):
        for _ in range(10):
            obs, *_ = env.step(ex.servo(np.array([x, y, surface_at(env, y) - depth - MAX_GAP / 2.0]), HAND_QUAT, GRIP))
        forces.append(env.press_force)
        pad = env.pads["left"]
        # The indentation map shows the force: k A_px sum(depth) is the pad's normal force (envs.tactile).
        felt = pad.stiffness * pad.pixel_area * obs["tactile_depth_left"].sum()
        np.testing.assert_allclose(felt, env.press_force, rtol=0.02)
    np.testing.assert_allclose(forces, [2.9, 6.3, 9.7], atol=0.5)
    np.testing.assert_allclose(np.diff(forces), 3.4, atol=0.3)


def test_the_imprint_shows_the_tilt(env):
    """Wiping slowly over a tilted surface, the imprint is deeper on the pad's uphill side (its first
    columns lie towards world +y): the sign of the tilt is in the image."""
    sides = []
    for tilt in (-3.0, 3.0):
        _, _, obs, _ = wipe(env, 0.0012, drop=0.0, tilt=tilt, speed=0.0005)
        depth = obs["tactile_depth_left"]
        half = depth.shape[1] // 2
        sides.append(depth[:, :half].mean() - depth[:, half:].mean())  # columns towards +y minus towards -y
    assert sides[0] < -0.1 and sides[1] > 0.1, sides


def test_the_camera_sees_the_trace_erased_and_not_the_surface():
    cam = WipeBoardEnv(tactile=False)
    low, _ = cam.reset(seed=4, options={"hidden": {"surface_drop_mm": -6.0, "tilt_deg": -3.0}})
    high, _ = cam.reset(seed=4, options={"hidden": {"surface_drop_mm": 6.0, "tilt_deg": 3.0}})
    np.testing.assert_array_equal(low["rgb"], high["rgb"])
    cam.model.geom_rgba[cam._segments, 3] = 0.0  # as the wipe leaves it
    cam._sync_geometry()
    erased = cam._get_obs()["rgb"]
    changed = np.abs(erased.astype(int) - high["rgb"].astype(int)).sum(axis=2) > 60
    assert changed.sum() >= 6, changed.sum()  # the 69 mm line, about 6 mm a pixel
    cam.close()


def test_ranges_the_fingers_cannot_straddle_are_refused():
    with pytest.raises(ValueError, match="surface_drop_mm must lie in"):
        WipeBoardEnv(rgb=False, extra={"surface_drop_mm": (-10.0, 0.0)})
    with pytest.raises(ValueError, match="tilt_deg must lie in"):
        WipeBoardEnv(rgb=False, extra={"tilt_deg": (0.0, 5.0)})


def test_dense_reward_rises_with_the_wipe_and_is_zero_once_scratched():
    dense = WipeBoardEnv(rgb=False, reward_type="dense")
    obs, _ = dense.reset(seed=0, options={"hidden": {"surface_drop_mm": 0.0, "tilt_deg": 0.0}})
    rewards = expert_dense_rewards(dense, WipeBoardExpert(dense, noise=0.0), obs, 150)
    assert rewards[len(rewards) // 2] > rewards[0]
    dense.scratched = True
    assert dense._dense_reward() == 0.0
