"""The position-controlled arm: actions integrate a commanded target that the hand tracks stiffly."""

import gymnasium as gym
import numpy as np

import envs
from envs.base import MAX_TRACKING_ERROR
from envs.rotations import quat_error, quat_mul, rotvec_to_quat


def tracking_error(env):
    u = env.unwrapped
    return (
        1000.0 * np.linalg.norm(u.target_pos - u.hand_pos),
        np.degrees(np.linalg.norm(quat_error(u.target_quat, u.hand_quat))),
    )


def test_the_target_integrates_the_actions():
    env = gym.make(envs.TASKS["LiftBottle"].env_id)
    env.reset(seed=0)
    u = env.unwrapped
    start_pos, start_quat = u.target_pos, u.target_quat
    actions = [np.array([0.5, -0.25, 0.3, 0.0, 0.0, 0.2, -1.0], np.float32)] * 4
    for a in actions:
        env.step(a)
    cfg = u.config
    np.testing.assert_allclose(u.target_pos, start_pos + 4 * actions[0][:3] * cfg.max_translation, atol=1e-9)
    quat = start_quat
    for a in actions:
        quat = quat_mul(rotvec_to_quat(a[3:6].astype(np.float64) * cfg.max_rotation), quat)
    np.testing.assert_allclose(u.target_quat, quat, atol=1e-9)
    # Zero actions hold the target, and the hand settles onto it.
    for _ in range(10):
        env.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
    np.testing.assert_allclose(u.target_pos, start_pos + 4 * actions[0][:3] * cfg.max_translation, atol=1e-9)
    mm, deg = tracking_error(env)
    assert mm < 0.05 and deg < 0.05


def test_a_heavy_off_centre_load_does_not_drag_the_hand_off_its_target():
    """The heaviest load of any task: LiftBottle's heaviest bottle, grasped at its visible centre
    (the touch-blind grasp) with the ballast at the end, so that it pulls and twists the hand."""
    env = gym.make(envs.TASKS["LiftBottle"].env_id)
    space = env.unwrapped.hidden_space
    heavy = {k: float(space[k].high) for k in space.spaces}
    obs, _ = env.reset(seed=2, options={"hidden": heavy})
    expert = envs.make_expert(env, noise=0.0, touch=False)
    expert.reset()
    u = env.unwrapped
    for _ in range(env.spec.max_episode_steps):
        obs, _, terminated, truncated, _ = env.step(expert(obs))
        if all(u.pads_touching(u._bottle_geoms)) and u.privileged_state()["rise"] > 0.02:
            break
    assert all(u.pads_touching(u._bottle_geoms)) and u.privileged_state()["rise"] > 0.02, "the bottle was never lifted"
    # Hold still for a second under the load: the hand stays on its target and does not sink or turn.
    hold = np.zeros(7, np.float32)
    hold[6] = 1.0
    worst = (0.0, 0.0)
    for t in range(25):
        env.step(hold)
        if t == 4:  # the lag of the lift has been taken up
            start_pos, start_quat = u.hand_pos, u.hand_quat
        if t >= 4:
            worst = tuple(max(w, e) for w, e in zip(worst, tracking_error(env)))
    assert all(u.pads_touching(u._bottle_geoms)), "the bottle fell out of the grasp"
    assert worst[0] < 2.0 and worst[1] < 1.0, f"hand {worst[0]:.2f} mm / {worst[1]:.2f} deg off its target"
    sink = 1000.0 * np.linalg.norm(u.hand_pos - start_pos)
    turn = np.degrees(np.linalg.norm(quat_error(u.hand_quat, start_quat)))
    assert sink < 0.5 and turn < 0.2, f"the hand moved {sink:.2f} mm / turned {turn:.2f} deg in 1 s at zero action"


def test_a_blocked_hand_keeps_its_target_within_the_error_limit():
    env = gym.make(envs.TASKS["LiftBottle"].env_id)
    env.reset(seed=0)
    u = env.unwrapped
    down = np.array([0, 0, -1, 0, 0, 0, -1], np.float32)
    for _ in range(40):  # far further down than the table allows
        env.step(down)
    assert u.hand_pos[2] > 0.005, "the hand went through the table"
    cfg = u.config
    assert np.linalg.norm(u.target_pos - u.hand_pos) <= MAX_TRACKING_ERROR + cfg.max_translation + 1e-9
    env.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))  # holding: the error limit alone
    assert np.linalg.norm(u.target_pos - u.hand_pos) <= MAX_TRACKING_ERROR + 5e-4  # the gel springs back a little
    # Coming back up starts at once: the target did not wind up below the table.
    z = u.hand_pos[2]
    for _ in range(3):
        env.step(-down * np.array([1, 1, 1, 1, 1, 1, -1], np.float32))
    assert u.hand_pos[2] > z + 0.005
