"""Task-specific behaviour of InsertHDMI (suite v1): the randomisation table, what the camera and the
pads show, a blocked tip sliding into the hand, the success criterion and the expert that feels."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs
from envs.experts.insert_hdmi import END_FACE_ROWS, InsertHDMIExpert, read_band
from envs.rotations import quat_to_mat
from envs.tasks.insert_hdmi import (
    CUTOUT_HALF,
    GRASP_ANGLE_MAX,
    SLOT_HALF,
    SOCKET_NOMINAL,
    SOCKET_OFFSET_MAX,
    SOCKET_TOP,
    TIP_LOCAL,
    InsertHDMIEnv,
)

DEG = np.pi / 180.0
LOW = {"grasp_angle": -GRASP_ANGLE_MAX, "socket_dx": -SOCKET_OFFSET_MAX, "socket_dy": -SOCKET_OFFSET_MAX}
HIGH = {"grasp_angle": GRASP_ANGLE_MAX, "socket_dx": SOCKET_OFFSET_MAX, "socket_dy": SOCKET_OFFSET_MAX}
HOUSING_LOWER_END_MM = -6.0  # the housing's lower end, mm from the pad's centre along the rows


@pytest.fixture(scope="module")
def env():
    e = InsertHDMIEnv(tactile_noise_std=0.0)
    yield e
    e.close()


def in_hand_angle(env) -> float:
    """The plug's turn in the hand about the hand's y axis now (rad), from the simulator."""
    q = env._plug_qpos
    rot = quat_to_mat(env.hand_quat).T @ quat_to_mat(env.data.qpos[q + 3 : q + 7])
    return float(np.arctan2(rot[0, 2], rot[2, 2]))


def plug_in_hand(env) -> np.ndarray:
    """The plug frame's origin in the hand frame now (m)."""
    return quat_to_mat(env.hand_quat).T @ (env.data.qpos[env._plug_qpos : env._plug_qpos + 3] - env.hand_pos)


def test_randomisation_table_and_hidden_variables(env):
    assert set(InsertHDMIEnv.ranges) == {"grasp_angle", "socket_dx", "socket_dy", "start_x", "start_y", "tip_height"}
    assert InsertHDMIEnv.hidden_variables == ("grasp_angle", "socket_dx", "socket_dy")
    for seed in range(10):
        _, info = env.reset(seed=seed)
        s = env.sample
        for name, (lo, hi) in InsertHDMIEnv.ranges.items():
            assert lo <= s[name] <= hi, name
        assert info["hidden"] == {k: s[k] for k in InsertHDMIEnv.hidden_variables}
        truth = env.true_state()
        np.testing.assert_allclose(truth["slot_top"][:2], SOCKET_NOMINAL + [s["socket_dx"], s["socket_dy"]], atol=1e-12)
        # After settling, the plug's turn in the hand is the drawn grasp angle.
        assert abs(in_hand_angle(env) - s["grasp_angle"]) < 0.3 * DEG
        np.testing.assert_allclose(env.hand_pos[:2], SOCKET_NOMINAL + [s["start_x"], s["start_y"]], atol=1e-3)
        assert 0.044 <= truth["plug_tip"][2] - SOCKET_TOP <= 0.061


def test_extra_sets_ranges():
    e = InsertHDMIEnv(extra={"grasp_angle": (0.05, 0.05), "socket_dx": (0.002, 0.002), "socket_dy": (0.0, 0.0)})
    for seed in range(2):
        _, info = e.reset(seed=seed)
        assert info["hidden"] == {"grasp_angle": 0.05, "socket_dx": 0.002, "socket_dy": 0.0}
    e.close()


def test_hidden_variables_change_neither_camera_nor_hand_at_reset(env):
    """The docstring's claim: rgb at reset is identical for any hidden values; only touch differs."""
    for seed in (0, 4, 9):
        a, _ = env.reset(seed=seed, options={"hidden": LOW})
        hand_a = env.hand_pos
        b, _ = env.reset(seed=seed, options={"hidden": HIGH})
        np.testing.assert_array_equal(a["rgb"], b["rgb"])
        np.testing.assert_allclose(env.hand_pos, hand_a, atol=1e-4)
        assert np.abs(a["tactile_depth_left"] - b["tactile_depth_left"]).max() > 0.1  # mm: the band turned
    assert env.privileged_state().keys() == {"slot_nominal"}
    # The panel's cutout (what the camera sees of the socket) contains the slot's mouth at any offset.
    assert np.all(SLOT_HALF + SOCKET_OFFSET_MAX < CUTOUT_HALF)
    for name, axis in (("panel_px", 0), ("panel_py", 1)):
        g = env._id(mujoco.mjtObj.mjOBJ_GEOM, name)
        inner = env.model.geom_pos[g][axis] - env.model.geom_size[g][axis]  # panel frame
        assert abs(inner - CUTOUT_HALF[axis]) < 1e-9


def test_plug_held_with_imprint_at_step_zero(env):
    obs, info = env.reset(seed=4)
    truth = env.true_state()
    assert not info["is_success"]
    assert truth["pads_touching"] == 2 and not truth["socket_contact"]
    for side in ("left", "right"):
        depth = obs[f"tactile_depth_{side}"]
        assert depth.max() > 0.1  # mm
        assert 0.25 < (depth > 0).mean() < 0.75  # a band, narrower than the pad, with an end on it
    before = plug_in_hand(env)
    for _ in range(10):
        env.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
    assert np.linalg.norm(plug_in_hand(env) - before) < 0.0005  # held: no slide beyond 0.5 mm in 0.5 s


def test_imprint_shows_grasp_angle_and_housing_end(env):
    pitch = env.pads["left"].mm_per_pixel
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        for side in ("left", "right"):
            angle, end, *_ = read_band(obs[f"tactile_depth_{side}"], pitch)
            assert abs(angle - info["hidden"]["grasp_angle"]) < 3.0 * DEG, (seed, side)
            assert abs(end - HOUSING_LOWER_END_MM) < 1.0, (seed, side, end)


@pytest.mark.parametrize("angle_deg", [-9.0, -3.0, 6.0])
def test_a_band_slid_far_into_the_hand_reads_the_angle_by_its_end_face(env, angle_deg):
    """Slid 8-10 mm into the hand, the band is shorter than ``END_FACE_ROWS`` (its side edges near the
    palm hardly follow the angle) and its lower end face gives the angle instead."""
    pitch = env.pads["left"].mm_per_pixel
    for slide in (0.008, 0.010):
        env.reset(seed=0, options={"hidden": {**LOW, "grasp_angle": angle_deg * DEG}})
        q = env._plug_qpos
        env.data.qpos[q : q + 3] += quat_to_mat(env.data.qpos[q + 3 : q + 7])[:, 2] * slide  # along the plug
        mujoco.mj_forward(env.model, env.data)
        for _ in range(3):
            obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
        for side in ("left", "right"):
            angle, _, _, rows = read_band(obs[f"tactile_depth_{side}"], pitch)
            assert rows < END_FACE_ROWS, (slide, side, rows)
            assert abs(angle - in_hand_angle(env)) < 2.5 * DEG, (slide, side, angle / DEG, in_hand_angle(env) / DEG)


def test_blocked_tip_slides_into_the_hand_and_the_imprint_shows_it():
    """Pushed onto the receptacle's face, the plug slides into the grasp (the arm is not held up),
    and the band's lower end moves towards the palm by about the slide."""
    e = InsertHDMIEnv(tactile_noise_std=0.0, extra={"grasp_angle": (0.0, 0.0), "socket_dx": (0.005, 0.005),
                                                    "socket_dy": (0.0, 0.0)})
    obs, _ = e.reset(seed=1)
    pitch = e.pads["left"].mm_per_pixel
    end0 = read_band(obs["tactile_depth_left"], pitch)[1]
    start = plug_in_hand(e)[2]
    # Over the receptacle's face beside the slot (the tip's near end 2 mm beyond the slot's wall).
    over = np.array([SOCKET_NOMINAL[0] + 0.005 + 0.023, SOCKET_NOMINAL[1]])
    expert = InsertHDMIExpert(e, noise=0.0)
    expert.reset()
    lag = 0.0
    heights = [SOCKET_TOP + 0.01] * 15 + [*np.linspace(SOCKET_TOP + 0.01, SOCKET_TOP - 0.004, 12)] + [SOCKET_TOP - 0.004] * 4
    for z_tip in heights:
        action = expert.servo(*expert.hand_target([*over, z_tip]), 1.0, max_speed=0.5)
        obs, *_ = e.step(action)
        lag = float(np.linalg.norm(e.hand_pos - e.target_pos))  # at the end: pressed, target still
    slide = 1000.0 * (plug_in_hand(e)[2] - start)
    assert e.true_state()["socket_contact"], e.true_state()
    assert slide > 2.0  # mm: the plug slid into the hand
    end = read_band(obs["tactile_depth_left"], pitch)[1]
    assert abs((end - end0) - slide) < 1.0  # the imprint's end moved with it (0.8 mm ray grid)
    assert lag < 0.0005  # the arm is at its target: proprio hardly tells a blocked tip
    e.close()


def _place_plug(env, tip, tilt=0.0):
    """Put the plug's tip at ``tip`` with its axis tilted by ``tilt`` about world y."""
    q = env._plug_qpos
    quat = np.array([np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0])
    rot = quat_to_mat(quat)
    env.data.qpos[q : q + 3] = tip - rot @ TIP_LOCAL
    env.data.qpos[q + 3 : q + 7] = quat


def test_success_criterion(env):
    env.reset(seed=0)
    slot = env.true_state()["slot_top"]
    cases = [
        (slot - [0, 0, 0.02], 0.0, True),  # 20 mm deep, upright, centred
        (slot + [0.0008, -0.0005, -0.016], 2 * DEG, True),
        (slot - [0, 0, 0.010], 0.0, False),  # only 10 mm deep
        (slot + [0.006, 0, -0.02], 0.0, False),  # 6 mm off the axis
        (slot - [0, 0, 0.02], 20 * DEG, False),  # tilted 20 deg
        (slot + [0, 0, 0.03], 0.0, False),  # above the socket
    ]
    for tip, tilt, expected in cases:
        _place_plug(env, np.asarray(tip), tilt)
        assert env._is_success() is expected, (tip - slot, tilt)
        assert 0.0 <= env._dense_reward() <= 1.0
    _place_plug(env, slot + [0, 0, 0.03])
    far = env._dense_reward()
    _place_plug(env, slot - [0, 0, 0.01])
    assert env._dense_reward() > far


class _Guard(dict):
    """An observation that records which keys are read."""

    def __init__(self, obs):
        super().__init__(obs)
        self.read = set()

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_expert_feels_and_inserts(env, seed):
    obs, info = env.reset(seed=seed)
    expert = envs.make_expert(env, seed=seed)
    assert isinstance(expert, InsertHDMIExpert)
    expert.reset()
    for _ in range(120):
        action = expert(obs)
        if expert.t == 1:  # after step 0: the grasp angle came from the imprint
            assert abs(expert.angle - info["hidden"]["grasp_angle"]) < 3.0 * DEG
        obs, reward, terminated, truncated, info_step = env.step(action)
        assert not info_step["sim_unstable"]
        if terminated or truncated:
            break
    assert info_step["is_success"] and terminated and reward == 1.0


def test_blind_expert_never_reads_touch_and_acts_on_the_prior(env):
    obs, _ = env.reset(seed=3)
    expert = envs.make_expert(env, seed=3, touch=False)
    expert.reset()
    for _ in range(20):
        guarded = _Guard(obs)
        obs, *_ = env.step(expert(guarded))
        assert not {k for k in guarded.read if k.startswith("tactile_")}
    assert expert.angle == 0.0 and expert.slip == 0.0
    # Fed blank touch, the full expert has nothing to feel and keeps the same prior.
    obs, _ = env.reset(seed=3)
    full = envs.make_expert(env, seed=3)
    full.reset()
    for _ in range(5):
        obs, *_ = env.step(full(envs.blank_touch(obs)))
    assert full.angle == 0.0 and full.slip == 0.0


def test_dense_reward_follows_its_formula(env):
    """The docstring's formula, computed from where the plug was put: the slot's axis is the nominal one
    moved by the hidden offset, its top face at 25 mm."""
    env.reset(seed=3)
    h = env.hidden
    slot = np.array([h["socket_dx"], 0.02 + h["socket_dy"], 0.025])
    # (tip - slot top (m), tilt): above and on the axis, above and off it, half in, in and tilted,
    # full depth, deeper than the depth scale, tilted past the upright factor's range, far off.
    cases = [((0.0, 0.0, 0.01), 0.0), ((0.004, -0.003, 0.02), 5 * DEG), ((0.0005, 0.0, -0.0075), 2 * DEG),
             ((0.001, 0.001, -0.01), 20 * DEG), ((0.0, 0.0, -0.015), 0.0), ((0.0, 0.0008, -0.022), 1 * DEG),
             ((0.002, 0.0, 0.005), 40 * DEG), ((0.03, 0.02, 0.06), 10 * DEG)]
    for offset, tilt in cases:
        dx, dy, dz = offset
        _place_plug(env, slot + offset, tilt)
        align = np.exp(-np.hypot(dx, dy) / 0.01)
        upright = max(0.0, 1.0 - tilt / (30 * DEG))
        near = np.exp(-max(dz, 0.0) / 0.03)
        depth_frac = np.clip(-dz / 0.015, 0.0, 1.0)
        expected = 0.3 * align + 0.2 * align * upright + 0.2 * align * near + 0.3 * align * depth_frac
        assert env._dense_reward() == pytest.approx(expected, abs=1e-9), (offset, tilt)
