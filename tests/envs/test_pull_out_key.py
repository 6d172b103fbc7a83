"""Task-specific tests of vtrl/PullOutKey-v0: randomisation, the hidden stop, the ward, success."""

from __future__ import annotations

import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs import make_expert
from envs.experts.base import ScriptedExpert
from envs.tasks.pull_out_key import DEG, WITHDRAWN, PullOutKeyEnv, yaw_quat


@pytest.fixture(scope="module")
def env():
    e = PullOutKeyEnv(rgb=False)
    yield e
    e.close()


def _pinch(env, steps_close: int = 6) -> ScriptedExpert:
    """Noise-free approach: above the bow, down around it, close. Returns the servo helper."""
    ex = ScriptedExpert(env, noise=0.0)
    for target_dz, grip, n in ((0.05, -1.0, 12), (0.0, -1.0, 12), (0.0, 1.0, steps_close)):
        for _ in range(n):
            s = env.privileged_state()
            env.step(ex.servo(s["bow_pos"] + [0, 0, target_dz], yaw_quat(s["key_yaw"][0]), grip))
    return ex


def _pull(env, ex, steps: int = 12) -> None:
    for _ in range(steps):
        s = env.privileged_state()
        target = np.array([s["bow_pos"][0], s["bow_pos"][1], env.hand_pos[2] + 0.008])
        env.step(ex.servo(target, yaw_quat(s["key_yaw"][0]), 1.0))


def test_randomisation_in_documented_ranges(env):
    for seed in range(20):
        env.reset(seed=seed)
        s = env.privileged_state()
        lock = env.model.body_pos[env._lock_body]
        assert np.all(np.abs(lock[:2]) <= 0.03) and lock[2] == 0.0
        assert abs(s["slot_yaw"][0]) <= 45 * DEG
        assert 0.0 <= s["start_angle"][0] <= 10 * DEG
        assert 45 * DEG <= s["stop_angle"][0] <= 90 * DEG
        lo, hi = env.model.jnt_range[env._turn_joint]
        assert lo == pytest.approx(-5 * DEG) and hi == pytest.approx(s["stop_angle"][0])
        # The ward's notch (its +x axis) points at the stop.
        assert env.model.body_quat[env._ward_body] == pytest.approx(yaw_quat(s["stop_angle"][0]))
        # After settling the key is still where it was put: inserted, at its start angle, unheld.
        assert s["key_turn"][0] == pytest.approx(s["start_angle"][0], abs=1e-3)
        assert abs(s["key_lift"][0]) < 1e-3
        assert not s["bow_contacts"].any()
        hand_above = env.hand_pos - s["bow_pos"]
        assert 0.085 <= hand_above[2] <= 0.125 and np.all(np.abs(hand_above[:2]) <= 0.031)


def test_stop_is_invisible_to_the_camera():
    """Two episodes that differ only in the stop angle look the same to the camera."""
    images, states = [], []
    for stop in (50.0, 85.0):
        e = PullOutKeyEnv(extra={"stop_deg": (stop, stop)}, tactile=False)
        obs, _ = e.reset(seed=7)
        images.append(obs["rgb"].astype(np.int16))
        states.append(e.privileged_state())
        e.close()
    assert states[0]["stop_angle"][0] != pytest.approx(states[1]["stop_angle"][0])
    for key in ("slot_yaw", "start_angle", "key_turn", "bow_pos"):
        np.testing.assert_allclose(states[0][key], states[1][key], atol=1e-9)
    assert np.abs(images[0] - images[1]).max() <= 2


def test_unknown_extra_key_is_refused():
    with pytest.raises(ValueError, match="unknown config.extra"):
        PullOutKeyEnv(rgb=False, tactile=False, extra={"stop_range": (40, 50)})


def test_success_criterion_on_hand_made_states(env):
    env.reset(seed=3)
    key_yaw = env.privileged_state()["key_yaw"][0]

    def place(lift: float, pinch: bool) -> bool:
        env.data.qpos[env._turn_qpos] = env.stop_angle
        env.data.qpos[env._lift_qpos] = lift
        env._sync_geometry()  # kinematics and contacts of the edited state
        bow = env.bow_pos()
        hand = bow if pinch else bow + np.array([0.0, 0.0, 0.08])
        # A 4 mm gap on the 6 mm bow: both gels pressed 1 mm.
        env.set_hand_pose(hand, yaw_quat(key_yaw + env.stop_angle - env.start_angle), 0.004 if pinch else 0.09)
        env._sync_geometry()  # kinematics and contacts of the edited state
        return env._is_success()

    assert place(WITHDRAWN + 0.005, pinch=True)
    assert not place(WITHDRAWN + 0.005, pinch=False)  # raised but not held
    assert not place(WITHDRAWN - 0.01, pinch=True)  # held but not out


def test_turning_the_hand_turns_the_key(env):
    env.reset(seed=11)
    ex = _pinch(env)
    s = env.privileged_state()
    assert s["bow_contacts"].all()
    start_turn, hand0 = s["key_turn"][0], s["key_yaw"][0]
    for i in range(8):
        env.step(ex.servo(s["bow_pos"], yaw_quat(hand0 + 0.05 * (i + 1)), 1.0))
    s = env.privileged_state()
    assert s["key_turn"][0] - start_turn == pytest.approx(0.4, abs=0.03)
    assert s["bow_contacts"].all()


@pytest.mark.parametrize("short_deg", [30.0, 6.0])
def test_ward_blocks_withdrawal_short_of_the_stop(env, short_deg):
    env.reset(seed=5)
    ex = _pinch(env)
    stop = env.stop_angle
    target = max(stop - short_deg * DEG, env.start_angle)
    for _ in range(30):
        s = env.privileged_state()
        yaw = min(s["key_yaw"][0] + 0.06, s["slot_yaw"][0] + target)
        env.step(ex.servo(s["bow_pos"], yaw_quat(yaw), 1.0))
    assert env.key_turn == pytest.approx(target, abs=1.5 * DEG)
    _pull(env, ex)
    assert env.key_lift < 0.003  # the pin stays under the ward; the pads slip off the bow
    assert not env._is_success()


def test_withdrawal_at_the_stop(env):
    env.reset(seed=5)
    ex = _pinch(env)
    for _ in range(30):
        s = env.privileged_state()
        env.step(ex.servo(s["bow_pos"], yaw_quat(s["key_yaw"][0] + 0.08), 1.0))
    assert env.key_turn == pytest.approx(env.stop_angle, abs=1 * DEG)
    _pull(env, ex, steps=8)
    assert env.key_lift >= WITHDRAWN and env._is_success()


def _column_centroid(depth: np.ndarray) -> float:
    cols = np.arange(depth.shape[1])
    return float((depth.sum(axis=0) * cols).sum() / max(depth.sum(), 1e-9))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_expert_succeeds_and_the_stop_shows_in_touch(seed):
    env = PullOutKeyEnv(rgb=False)
    obs, _ = env.reset(seed=seed)
    expert = make_expert(env, seed=seed)
    expert.reset()
    free, stopped = [], []
    for _ in range(120):
        obs, _, terminated, truncated, info = env.step(expert(obs))
        pair = (obs["tactile_depth_left"], obs["tactile_depth_right"])
        if expert.phase == 3:
            free.append(pair)
        elif expert.phase == 4:
            stopped.append(pair)
        if terminated or truncated:
            break
    assert info["is_success"] and terminated
    assert env.key_lift >= WITHDRAWN
    # Turning freely the bow presses evenly on each gel; at the stop it twists between the pads and
    # the imprint moves to one edge of each pad.
    centre = (obs["tactile_depth_left"].shape[1] - 1) / 2.0
    for side in (0, 1):
        assert abs(_column_centroid(free[len(free) // 2][side]) - centre) < 4.0
        assert abs(_column_centroid(stopped[-1][side]) - centre) > 5.0
    env.close()
