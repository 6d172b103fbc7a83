"""Task-specific tests of vtrl/InsertHole-v0: randomisation, the hidden tilt, the tactile cue, success."""

from __future__ import annotations

import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs import make_expert
from envs.tasks.insert_hole import (
    ENTRY_BELOW_TOP,
    GRASP_FROM_CENTRE,
    HOUSING_TOP,
    PEG_HALF_LENGTH,
    InsertHoleEnv,
)

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def env():
    e = InsertHoleEnv(rgb=False)
    yield e
    e.close()


def _band_slope(depth: np.ndarray) -> float:
    """Columns the imprinted band's centre moves from the pad's first row to its last."""
    cols = np.arange(depth.shape[1])
    weight = depth.sum(axis=1)
    rows = np.flatnonzero(weight > 0)
    centre = (depth * cols).sum(axis=1)[rows] / weight[rows]
    return float(np.polyfit(rows, centre, 1)[0] * (depth.shape[0] - 1))


def test_randomisation_in_documented_ranges_and_peg_held_at_start(env):
    tilts = []
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        assert not info["is_success"]
        s = env.privileged_state()
        tilt = s["tilt"][0]
        tilts.append(tilt)
        assert abs(tilt) <= 30 * DEG
        # The bore axis is the vertical turned by the tilt about world y; the housing is level.
        np.testing.assert_allclose(s["bore_axis"], [-np.sin(tilt), 0.0, -np.cos(tilt)], atol=1e-9)
        fixture = env.model.body_pos[env._fixture_body]
        assert abs(fixture[0]) <= 0.04 and abs(fixture[1]) <= 0.03 and fixture[2] == 0.0
        np.testing.assert_allclose(s["entry_pos"], fixture + [0, 0, HOUSING_TOP - ENTRY_BELOW_TOP], atol=1e-12)
        offset = env.hand_pos[:2] - s["entry_pos"][:2]
        assert np.all(np.abs(offset) <= 0.0305)
        assert 0.029 <= s["peg_tip"][2] - HOUSING_TOP <= 0.061
        # Held after settling: vertical, between the pads, imprinted on both, not touching the housing.
        assert s["peg_axis"] @ [0, 0, -1] > np.cos(1 * DEG)
        assert s["held"][0] == 1.0 and s["peg_housing_contact"][0] == 0.0
        tip_below = -s["peg_tip_in_hand"][2]
        assert PEG_HALF_LENGTH + GRASP_FROM_CENTRE - 0.0055 <= tip_below <= PEG_HALF_LENGTH + GRASP_FROM_CENTRE + 0.0055
        for side in ("left", "right"):
            assert obs[f"tactile_depth_{side}"].max() > 1.0  # mm
            assert (obs[f"tactile_depth_{side}"] > 0).mean() > 0.3  # a band along the whole pad
    assert min(tilts) < -10 * DEG and max(tilts) > 10 * DEG


def test_grip_holds_the_peg_still(env):
    env.reset(seed=1)
    tip0 = env.privileged_state()["peg_tip_in_hand"]
    for _ in range(20):
        env.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
    s = env.privileged_state()
    assert s["held"][0] == 1.0
    assert np.linalg.norm(s["peg_tip_in_hand"] - tip0) < 0.001


def test_tilt_is_invisible_to_the_camera():
    """Two episodes that differ only in the tilt look the same to the camera."""
    images, states = [], []
    for tilt in (-25 * DEG, 25 * DEG):
        e = InsertHoleEnv(extra={"tilt_range": (tilt, tilt)}, tactile=False)
        obs, _ = e.reset(seed=7)
        images.append(obs["rgb"].astype(np.int16))
        states.append(e.privileged_state())
        e.close()
    assert states[0]["tilt"][0] == pytest.approx(-states[1]["tilt"][0])
    for key in ("entry_pos", "peg_tip", "peg_axis"):
        np.testing.assert_allclose(states[0][key], states[1][key], atol=1e-9)
    assert np.abs(images[0] - images[1]).max() <= 2


def test_touch_reveals_the_tilt():
    """A vertical probe turns the imprint one way or the other with the tilt's sign; not at 0."""
    slopes = {}
    for tilt_deg in (-25, 0, 25):
        e = InsertHoleEnv(rgb=False, tactile_noise_std=0.0, extra={"tilt_range": (tilt_deg * DEG, tilt_deg * DEG)})
        obs, _ = e.reset(seed=3)
        expert = make_expert(e, noise=0.0)
        expert.reset()
        start = _band_slope(obs["tactile_depth_left"])
        while expert.phase < 2:  # approach and probe: the behaviour does not depend on the tilt
            obs, *_ = e.step(expert(obs))
            assert expert.t < 60
        slopes[tilt_deg] = _band_slope(obs["tactile_depth_left"]) - start
        e.close()
    assert abs(slopes[0]) < 0.3
    assert slopes[25] > 1.5 and slopes[-25] < -1.5


def test_unknown_extra_key_is_refused():
    with pytest.raises(ValueError, match="unknown config.extra"):
        InsertHoleEnv(rgb=False, tactile=False, extra={"tilt": (0.1, 0.2)})


def _place_peg(env, depth: float, turn: float = 0.0, lateral: float = 0.0) -> None:
    """Hand and peg together, the peg's tip ``depth`` along the bore axis, turned ``turn`` rad about y."""
    s = env.privileged_state()
    axis = s["bore_axis"]
    tilt = s["tilt"][0] + turn
    quat = np.array([np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0])
    peg_axis = np.array([-np.sin(tilt), 0.0, -np.cos(tilt)])
    tip = s["entry_pos"] + depth * axis + [0.0, lateral, 0.0]
    centre = tip - PEG_HALF_LENGTH * peg_axis
    env.set_hand_pose(centre - GRASP_FROM_CENTRE * peg_axis, quat, gap=0.0117)
    q = env._peg_qpos
    env.data.qpos[q : q + 3] = centre
    env.data.qpos[q + 3 : q + 7] = quat
    env._sync_geometry()


def test_success_criterion_on_hand_made_states(env):
    env.reset(seed=4)
    _place_peg(env, depth=0.035)
    s = env.privileged_state()
    assert s["depth"][0] == pytest.approx(0.035) and s["lateral"][0] < 1e-9 and s["held"][0] == 1.0
    assert env._is_success()
    assert env._dense_reward() == pytest.approx(0.99)

    _place_peg(env, depth=0.025)  # not deep enough
    assert not env._is_success()
    _place_peg(env, depth=0.035, turn=10 * DEG)  # misaligned
    assert not env._is_success()
    _place_peg(env, depth=0.035, lateral=0.012)  # beside the axis
    assert not env._is_success()
    _place_peg(env, depth=0.035)
    env.set_hand_pose(env.hand_pos + [0.0, 0.0, 0.02], env.hand_quat, gap=0.0117)  # slid 2 cm in the grasp
    env._sync_geometry()
    assert not env.privileged_state()["held"][0] and not env._is_success()
    assert env._dense_reward() == 0.0


@pytest.mark.parametrize("tilt_deg", [-30, 30])
def test_expert_inserts_at_the_extreme_tilts(tilt_deg):
    e = InsertHoleEnv(rgb=False, extra={"tilt_range": (tilt_deg * DEG, tilt_deg * DEG)})
    for seed in (0, 1):
        obs, _ = e.reset(seed=seed)
        expert = make_expert(e, seed=seed)
        expert.reset()
        for _ in range(120):
            obs, _, terminated, truncated, info = e.step(expert(obs))
            if terminated or truncated:
                break
        assert info["is_success"], f"tilt {tilt_deg} deg, seed {seed}"
    e.close()
