"""Task-specific tests of InsertHole (v1): randomisation, the hidden tilt, the tactile cue, the jam,
success, and what the expert may read."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs import make_expert
from envs.experts.imprint import band_pose
from envs.rotations import quat_mul, quat_to_mat, rotvec_to_quat
from envs.tasks.insert_hole import (
    ENTRY_BELOW_TOP,
    GRASP_FROM_CENTRE,
    HOUSING_TOP,
    MAX_TURN_DEG,
    PEG_HALF_LENGTH,
    InsertHoleEnv,
)

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def env():
    e = InsertHoleEnv(rgb=False)
    yield e
    e.close()


def _episode(env, expert, seed, tilt=None, max_steps=120):
    options = None if tilt is None else {"hidden": {"tilt": tilt}}
    obs, _ = env.reset(seed=seed, options=options)
    expert.reset()
    info = {"is_success": False}
    for _ in range(max_steps):
        obs, _, terminated, truncated, info = env.step(expert(obs))
        if terminated or truncated:
            break
    return info["is_success"]


def test_randomisation_in_documented_ranges_and_peg_held_at_start(env):
    assert env.hidden_variables == ("tilt",)
    assert env.ranges["tilt"] == pytest.approx((-30 * DEG, 30 * DEG))
    tilts = []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        assert not info["is_success"] and info["hidden"]["tilt"] == env.tilt
        s = env.privileged_state()
        tilt = s["tilt"][0]
        tilts.append(tilt)
        assert abs(tilt) <= 30 * DEG
        # The bore axis is the vertical turned by the tilt about world y; the housing is level.
        np.testing.assert_allclose(s["bore_axis"], [-np.sin(tilt), 0.0, -np.cos(tilt)], atol=1e-9)
        fixture = s["housing_pos"]
        assert abs(fixture[0]) <= 0.04 and abs(fixture[1]) <= 0.03 and fixture[2] == 0.0
        np.testing.assert_allclose(s["entry_pos"], fixture + [0, 0, HOUSING_TOP - ENTRY_BELOW_TOP], atol=1e-12)
        np.testing.assert_allclose(s["entry_pos"], env.entry_pos, atol=1e-12)
        assert np.all(np.abs(env.hand_pos[:2] - s["entry_pos"][:2]) <= 0.0305)
        assert 0.029 <= s["peg_tip"][2] - HOUSING_TOP <= 0.061
        # Held after settling: vertical, between the pads, imprinted on both, not touching the housing.
        assert s["peg_axis"] @ [0, 0, -1] > np.cos(1 * DEG)
        assert s["held"][0] == 1.0 and s["jammed"][0] == 0.0 and s["peg_housing_contact"][0] == 0.0
        tip_below = -s["peg_tip_in_hand"][2]
        assert abs(tip_below - (PEG_HALF_LENGTH + GRASP_FROM_CENTRE)) <= 0.0055
        for side in ("left", "right"):
            depth = obs[f"tactile_depth_{side}"]
            assert depth.max() > 0.2  # mm
            assert (depth.sum(axis=1) > 0).mean() > 0.9  # a band along the whole pad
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
    """Two episodes that differ only in the tilt render the same first image."""
    e = InsertHoleEnv(tactile=False)
    images, states = [], []
    for tilt in (-25 * DEG, 25 * DEG):
        obs, _ = e.reset(seed=7, options={"hidden": {"tilt": tilt}})
        images.append(obs["rgb"].copy())
        states.append(e.privileged_state())
    e.close()
    assert states[0]["tilt"][0] == pytest.approx(-states[1]["tilt"][0])
    for key in ("entry_pos", "peg_tip", "peg_axis"):
        np.testing.assert_allclose(states[0][key], states[1][key], atol=1e-9)
    np.testing.assert_array_equal(images[0], images[1])


def test_band_pose_reads_the_peg_turn_in_the_grasp():
    """Turning the peg in the hand by a known angle turns the imprinted band by that angle on both pads."""
    e = InsertHoleEnv(rgb=False, tactile_noise_std=0.0)
    for deg in (-5.0, 0.0, 3.0):
        e.reset(seed=0)
        q = e._peg_qpos
        rot = rotvec_to_quat(np.array([0.0, deg * DEG, 0.0]))
        tcp = e.hand_pos
        e.data.qpos[q : q + 3] = tcp + quat_to_mat(rot) @ (e.data.qpos[q : q + 3] - tcp)
        e.data.qpos[q + 3 : q + 7] = quat_mul(rot, e.data.qpos[q + 3 : q + 7])
        mujoco.mj_forward(e.model, e.data)
        for _ in range(3):
            mujoco.mj_step(e.model, e.data)
        e._capture_touch()
        e._sync_geometry()
        obs = e._get_obs()
        for side in ("left", "right"):
            angle, _ = band_pose(obs[f"tactile_depth_{side}"], e.pads[side].mm_per_pixel)
            assert angle == pytest.approx(deg * DEG, abs=0.3 * DEG), (deg, side)
    e.close()


def test_touch_reveals_the_tilt():
    """The expert's vertical probe turns the peg in the grasp with the tilt's sign; hardly at 0."""
    felt = {}
    for tilt_deg in (-25, 0, 25):
        e = InsertHoleEnv(rgb=False, tactile_noise_std=0.0)
        obs, _ = e.reset(seed=3, options={"hidden": {"tilt": tilt_deg * DEG}})
        expert = make_expert(e, noise=0.0)
        expert.reset()
        largest = 0.0
        while expert.phase <= expert.PROBE:  # approach and probe: the motion does not depend on the tilt
            obs, *_ = e.step(expert(obs))
            turn, *_ = expert.felt(obs)
            largest = turn if abs(turn) > abs(largest) else largest
            assert expert.t < 80
        felt[tilt_deg] = largest
        e.close()
    assert abs(felt[0]) < 1.0 * DEG
    assert felt[25] > 2.0 * DEG and felt[-25] < -2.0 * DEG


def test_probe_estimates_the_tilt_from_touch():
    """After the probe, the expert's estimate (from the felt turn rate alone) has the tilt's sign
    and is typically within a few degrees (single errors reach about 12°: the insert phase's
    following corrects them)."""
    e = InsertHoleEnv(rgb=False)
    errors = []
    for seed, tilt_deg in enumerate((-28, -22, -16, -10, 10, 16, 22, 28)):
        obs, _ = e.reset(seed=seed, options={"hidden": {"tilt": tilt_deg * DEG}})
        expert = make_expert(e, seed=seed)
        expert.reset()
        while expert.phase <= expert.PROBE:
            obs, *_ = e.step(expert(obs))
            assert expert.t < 80
        assert len(expert._samples) >= 4
        assert np.sign(expert.estimate) == np.sign(tilt_deg), (seed, tilt_deg, expert.estimate)
        errors.append(abs(expert.estimate - tilt_deg * DEG))
    e.close()
    assert np.median(errors) < 5 * DEG, np.degrees(errors)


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
    _place_peg(env, depth=0.035, turn=5 * DEG)  # misaligned (and the hand with it: no in-hand turn)
    assert not env._is_success()
    _place_peg(env, depth=0.035, lateral=0.006)  # beside the axis
    assert not env._is_success()


def test_a_jam_latches(env):
    """A peg turned or slid too far in the grasp fails for the rest of the episode."""
    env.reset(seed=4)
    _place_peg(env, depth=0.035)
    assert env._is_success()
    # Turn the peg in the hand beyond the jam limit, the hand kept: jammed.
    hand_pos, hand_quat = env.hand_pos, env.hand_quat
    s = env.privileged_state()
    tilt = s["tilt"][0] + (MAX_TURN_DEG + 1.0) * DEG
    q = env._peg_qpos
    env.data.qpos[q + 3 : q + 7] = [np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0]
    env._sync_geometry()
    assert not env._is_success() and env.jammed
    assert env.privileged_state()["turn"][0] > MAX_TURN_DEG * DEG
    # Put it back: still jammed, no success, no reward.
    _place_peg(env, depth=0.035)
    np.testing.assert_allclose(env.hand_pos, hand_pos, atol=1e-9)
    np.testing.assert_allclose(env.hand_quat, hand_quat, atol=1e-9)
    assert not env._is_success() and env._dense_reward() == 0.0
    # Sliding 2 cm in the grasp jams too; a reset clears it.
    env.reset(seed=4)
    _place_peg(env, depth=0.035)
    env.set_hand_pose(env.hand_pos + [0.0, 0.0, 0.02], env.hand_quat, gap=0.0117)
    env._sync_geometry()
    assert not env._is_success() and env.jammed
    env.reset(seed=4)
    assert not env.jammed


@pytest.mark.parametrize("tilt_deg", [-30, 30])
def test_expert_inserts_at_the_extreme_tilts(tilt_deg):
    e = InsertHoleEnv(rgb=False)
    for seed in (0, 1):
        assert _episode(e, make_expert(e, seed=seed), seed, tilt_deg * DEG), f"tilt {tilt_deg} deg, seed {seed}"
    e.close()


def test_touch_blind_expert_inserts_straight_down_and_fails_at_large_tilts():
    e = InsertHoleEnv(rgb=False)
    blind = make_expert(e, seed=0, touch=False)
    assert _episode(e, blind, 0, 0.0)
    assert not _episode(e, blind, 0, 20 * DEG)
    assert e.privileged_state()["jammed"][0] == 1.0
    e.close()


class _NoTouch(dict):
    def __getitem__(self, key):
        if key.startswith("tactile_"):
            raise AssertionError(f"the touch-blind expert read {key}")
        return super().__getitem__(key)


def test_expert_reads_only_what_it_may():
    """The blind expert never reads touch; no expert reads hidden privileged keys, nor any after reset."""
    e = InsertHoleEnv(rgb=False)
    read: list[tuple[int, set]] = []
    original = e.privileged_state

    class Recorder(dict):
        def __getitem__(self, key):
            read[-1][1].add(key)
            return super().__getitem__(key)

    def recording():
        read.append((expert.t, set()))
        return Recorder(original())

    e.privileged_state = recording
    for touch in (False, True):
        expert = make_expert(e, seed=2, touch=touch)
        obs, _ = e.reset(seed=2, options={"hidden": {"tilt": 20 * DEG}})
        expert.reset()
        for _ in range(60):
            obs, *_ = e.step(expert(_NoTouch(obs) if not touch else obs))
    e.close()
    assert read, "the expert reads the housing's pose from privileged_state at reset"
    assert all(t == 0 for t, _ in read)
    assert set().union(*(keys for _, keys in read)) <= {"entry_pos", "peg_tip_in_hand"}


def test_dense_reward_follows_its_formula(env):
    """The docstring's formula, computed from where the peg was put (its tip ``depth`` along the bore
    axis and ``lateral`` off it, its axis ``turn`` from the bore's), and 0 when the pads let go."""
    env.reset(seed=4)
    pads = {env.model.geom(f"pad_{side}").id for side in ("left", "right")}
    peg = env.model.geom(env._peg_geom).id
    # (depth, turn, lateral, gap): above the entry, partly in, aligned or not, beside the axis,
    # past the depth scale, turned beyond the alignment factor's range, the gripper open.
    cases = [(-0.01, 0.0, 0.0, 0.0117), (0.012, 1.5 * DEG, 0.0, 0.0117), (0.02, 0.0, 0.003, 0.0117),
             (0.025, 10 * DEG, 0.001, 0.0117), (0.035, 0.0, 0.0, 0.0117), (0.005, 40 * DEG, 0.0, 0.0117),
             (0.02, 0.0, 0.0, 0.09)]
    for depth, turn, lateral, gap in cases:
        _place_peg(env, depth=depth, turn=turn, lateral=lateral)
        if gap != 0.0117:
            env.set_hand_pose(env.hand_pos, env.hand_quat, gap=gap)
            env._sync_geometry()
        contacts = env.data.contact.geom[: env.data.ncon].tolist()
        held = all(any({pad, peg} == set(pair) for pair in contacts) for pad in pads)  # both pads on the peg
        assert held == (gap < 0.05), (depth, turn, lateral, gap)
        shaped = (0.3 * (1 - np.tanh(50 * lateral))
                  + 0.3 * np.clip((np.cos(turn) - 0.8) / (np.cos(2.5 * DEG) - 0.8), 0, 1)
                  + 0.4 * np.clip(depth / 0.03, 0, 1))
        assert env._dense_reward() == pytest.approx(0.99 * held * shaped, abs=1e-9), (depth, turn, lateral, gap)
