"""Task-specific behaviour of vtrl/InsertHDMI-v0: randomisation, grasp at step 0, what the camera and
the pads show, the success criterion and the scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs.experts.insert_hdmi import InsertHDMIExpert
from envs.tasks.insert_hdmi import (
    SOCKET_NOMINAL,
    SOCKET_TOP,
    TIP_LOCAL,
    InsertHDMIEnv,
)

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def env():
    e = InsertHDMIEnv()
    yield e
    e.close()


def band_angle(depth: np.ndarray) -> float:
    """Angle (rad) of the imprint band on a pad: slope of the column centroid along the rows."""
    cols = np.arange(depth.shape[1])
    rows = np.nonzero(depth.sum(1) > 0)[0]
    centre = (depth[rows] * cols).sum(1) / depth[rows].sum(1)
    return float(np.arctan(np.polyfit(rows, centre, 1)[0]))


def test_randomisation_stays_in_documented_ranges(env):
    for seed in range(15):
        env.reset(seed=seed)
        state = env.privileged_state()
        assert abs(env.grasp_angle) <= 10 * DEG
        assert np.all(np.abs(env.socket_offset) <= 0.005)
        np.testing.assert_allclose(state["slot_top"][:2], SOCKET_NOMINAL + env.socket_offset, atol=1e-12)
        # The plug's actual turn in the hand after settling is the drawn grasp angle.
        rot = state["plug_rot_in_hand"]
        assert abs(np.arctan2(rot[0, 2], rot[2, 2]) - env.grasp_angle) < 0.3 * DEG
        rel = env.hand_pos[:2] - SOCKET_NOMINAL
        assert np.all(np.abs(rel) <= 0.02 + 1e-3)
        height = state["plug_tip"][2] - SOCKET_TOP
        assert 0.044 <= height <= 0.061


def test_extra_overrides_ranges():
    e = InsertHDMIEnv(extra={"grasp_angle_deg": 0.0, "socket_offset": 0.0})
    for seed in range(3):
        e.reset(seed=seed)
        assert e.grasp_angle == 0.0
        assert np.all(e.socket_offset == 0.0)
    e.close()


def test_plug_held_with_imprint_at_step_zero(env):
    obs, info = env.reset(seed=4)
    state = env.privileged_state()
    assert not info["is_success"]
    assert state["pads_touching"] == 2 and not state["socket_contact"]
    for side in ("left", "right"):
        assert obs[f"tactile_depth_{side}"].max() > 1.0  # mm
        assert (obs[f"tactile_depth_{side}"] > 0).mean() > 0.5  # a band across most of the pad
    before = state["tip_in_hand"]
    for _ in range(10):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
    after = env.privileged_state()["tip_in_hand"]
    assert np.linalg.norm(after - before) < 0.001  # held firmly: no slip beyond 1 mm in 0.5 s


def test_imprint_rotation_reveals_grasp_angle(env):
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        for side in ("left", "right"):
            assert abs(band_angle(obs[f"tactile_depth_{side}"]) - env.grasp_angle) < 1.5 * DEG


def test_grasp_angle_hardly_visible_to_camera():
    tilted = InsertHDMIEnv(extra={"grasp_angle_deg": 10.0})
    upright = InsertHDMIEnv(extra={"grasp_angle_deg": 0.0})
    seed = 4  # grasp angle about 8.9 deg; all other variables the same in both envs
    a, _ = tilted.reset(seed=seed)
    b, _ = upright.reset(seed=seed)
    assert abs(tilted.grasp_angle) > 8 * DEG and upright.grasp_angle == 0.0
    np.testing.assert_allclose(tilted.hand_pos, upright.hand_pos, atol=2e-4)
    diff = np.abs(a["rgb"].astype(int) - b["rgb"].astype(int)).max(-1)
    assert (diff > 20).sum() <= 20  # of 4096 pixels: a few at the tip's edges
    assert diff.mean() < 1.0
    # ...while the imprints differ by the whole band's turn.
    assert np.abs(a["tactile_depth_left"] - b["tactile_depth_left"]).max() > 1.0
    tilted.close()
    upright.close()


def _place_plug(env, tip, tilt=0.0):
    """Put the plug's tip at ``tip`` with its axis tilted by ``tilt`` about world y."""
    q = env._plug_qpos
    quat = np.array([np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0])
    c, s = np.cos(tilt), np.sin(tilt)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    env.data.qpos[q : q + 3] = tip - rot @ TIP_LOCAL
    env.data.qpos[q + 3 : q + 7] = quat


def test_success_criterion(env):
    env.reset(seed=0)
    slot = env.privileged_state()["slot_top"]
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


def test_off_slot_touch_shifts_the_imprint():
    """Noise-free expert, socket moved after reset: the contact imprint shows the offset's side."""
    e = InsertHDMIEnv(extra={"socket_offset": 0.0})

    def feel(offset):
        obs, _ = e.reset(seed=3)
        e.model.body_pos[e._socket][:2] = SOCKET_NOMINAL + np.asarray(offset)
        expert = InsertHDMIExpert(e, noise=0.0)
        expert.reset()
        for _ in range(60):
            action = expert(obs)
            if expert.phase == expert.CORRECT:
                return obs
            obs, *_ = e.step(action)
        raise AssertionError("the expert never reached its correction phase")

    cols = np.arange(32)
    rows = np.arange(32)[:, None]

    def col_centre(d):
        return float((d * cols).sum() / d.sum())

    def row_centre(d):
        return float((d * rows).sum() / d.sum())

    px, mx = feel((0.004, 0.0)), feel((-0.004, 0.0))
    for side in ("left", "right"):
        d = f"tactile_depth_{side}"
        assert col_centre(px[d]) - col_centre(mx[d]) > 0.5
    py, my = feel((0.0, 0.004)), feel((0.0, -0.004))
    lp, rp = py["tactile_depth_left"], py["tactile_depth_right"]
    lm, rm = my["tactile_depth_left"], my["tactile_depth_right"]
    assert lp.sum() > 1.02 * rp.sum() and rm.sum() > 1.02 * lm.sum()
    assert row_centre(lp) - row_centre(rp) > 0.2 and row_centre(rm) - row_centre(lm) > 0.2
    e.close()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_expert_touches_then_inserts(env, seed):
    obs, _ = env.reset(seed=seed)
    expert = envs.make_expert(env, seed=seed)
    assert isinstance(expert, InsertHDMIExpert)
    expert.reset()
    phases = []
    for _ in range(120):
        action = expert(obs)
        phases.append(expert.phase)
        obs, reward, terminated, truncated, info = env.step(action)
        assert not info["sim_unstable"]
        if terminated or truncated:
            break
    assert info["is_success"] and terminated and reward == 1.0
    # The correction towards the true slot comes only after the plug has felt the socket.
    assert expert.FEEL in phases
    first_feel = phases.index(expert.FEEL)
    assert all(p in (expert.ALIGN, expert.TOUCH) for p in phases[:first_feel])
