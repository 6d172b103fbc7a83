"""Task-specific tests of LiftBottle: randomisation, the hidden centre of mass, the imprint's rotation,
the success criterion, the dense reward and the expert's gap over its touch-blind variant."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs import blank_touch, make_expert
from envs.experts.lift_bottle import imprint
from envs.rotations import rotvec_to_quat
from envs.tasks.lift_bottle import (
    HALF_LENGTH,
    HOLD_STEPS,
    LEVEL_DEG,
    LIFT,
    RADIUS,
    WALL_REACH,
    WALL_X,
    LiftBottleEnv,
)

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def env():
    e = LiftBottleEnv(rgb=False)
    yield e
    e.close()


def test_randomisation_in_documented_ranges_and_bottle_at_rest(env):
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        assert not info["is_success"]
        assert set(info["hidden"]) == {"com_offset", "mass"}
        for key, (lo, hi) in env.ranges.items():
            assert lo <= env.sample[key] <= hi, key
        s = env.privileged_state()
        # Lying flat on the table, base towards the wall, whatever the ballast.
        assert s["tilt_deg"] < 0.5 and abs(s["bottle_centre"][2] - RADIUS) < 0.001
        assert 0.0 <= s["wall_distance"] <= 0.021
        assert abs(np.degrees(np.arctan2(s["bottle_axis"][1], s["bottle_axis"][0]))) <= 10.01
        com = s["bottle_centre"] + info["hidden"]["com_offset"] * s["bottle_axis"]
        np.testing.assert_allclose(env.data.xipos[env._bottle], com, atol=1e-6)
        assert env.model.body_mass[env._bottle] == info["hidden"]["mass"]
        assert not obs["tactile_depth_left"].any() and not obs["tactile_depth_right"].any()
        for i, key in enumerate(("hand_x", "hand_y", "hand_z")):
            assert abs(env.hand_pos[i] - env.sample[key]) < 0.002
    for end in (-0.05, 0.05):  # the extremes of the ballast still lie flat
        env.reset(seed=0, options={"hidden": {"com_offset": end, "mass": 1.4}})
        for _ in range(20):
            env.step(np.array([0, 0, 0, 0, 0, 0, -1.0]))
        assert env.privileged_state()["tilt_deg"] < 0.5


def test_config_ranges_are_validated():
    with pytest.raises(ValueError, match="unknown config.extra"):
        LiftBottleEnv(rgb=False, tactile=False, extra={"com": (0.0, 0.01)})
    with pytest.raises(ValueError, match="straight part"):
        LiftBottleEnv(rgb=False, tactile=False, extra={"com_offset": (-0.08, 0.08)})
    narrow = LiftBottleEnv(rgb=False, tactile=False, extra={"com_offset": (0.01, 0.01), "hand_z": (0.15, 0.15)})
    _, info = narrow.reset(seed=2)
    assert info["hidden"]["com_offset"] == 0.01 and narrow.sample["hand_z"] == 0.15


def test_hidden_variables_are_invisible_to_the_camera():
    e = LiftBottleEnv(tactile=False)
    images, states = [], []
    for hidden in ({"com_offset": -0.05, "mass": 0.6}, {"com_offset": 0.05, "mass": 1.4}):
        obs, _ = e.reset(seed=7, options={"hidden": hidden})
        images.append(obs["rgb"])
        states.append(e.privileged_state())
    e.close()
    np.testing.assert_array_equal(images[0], images[1])
    for key in ("bottle_centre", "bottle_axis"):
        np.testing.assert_allclose(states[0][key], states[1][key], atol=1e-9)


def _probe(com_offset: float, mass: float = 1.0):
    """Grasp at the visible centre (the expert, noise-free) and lift 2 cm: the imprint's rotation
    since closing (deg, mean of both pads) and the expert's felt lever arm (m)."""
    e = LiftBottleEnv(rgb=False, tactile_noise_std=0.0)
    obs, _ = e.reset(seed=3, options={"hidden": {"com_offset": com_offset, "mass": mass}})
    expert = make_expert(e, noise=0.0)
    expert.reset()
    while expert.phase <= expert.PROBE:
        obs, *_ = e.step(expert(obs))
        assert expert.t < 60
    now = np.mean([imprint(obs[f"tactile_depth_{s}"], *expert.pad_mm)[0] for s in ("left", "right")])
    e.close()
    return now - expert.reference[0], expert.felt_lever


def test_imprint_rotation_tells_the_side_of_the_centre_of_mass():
    """Ballast towards the base: the grasp at the centre is on the neck's side (lever < 0), the
    neck end rises and the band turns clockwise in (column, row); towards the neck the other way."""
    base_side, base_lever = _probe(+0.03)
    neck_side, neck_lever = _probe(-0.03)
    centred, centred_lever = _probe(0.0)
    assert base_side < -1.0 and neck_side > 1.0
    assert abs(centred) < 0.2
    # The felt lever arm (rotation over slide) is the true one, within a few mm.
    assert base_lever == pytest.approx(-0.03, abs=0.004) and neck_lever == pytest.approx(0.03, abs=0.004)
    assert abs(centred_lever) < 0.003
    # Mass changes how fast the band turns, not the lever arm read from it.
    heavy_side, heavy_lever = _probe(+0.03, mass=1.4)
    assert heavy_side < base_side
    assert heavy_lever == pytest.approx(-0.03, abs=0.004)


def _place(env, rise: float, tilt_deg: float = 0.0, wall_gap: float = 0.005):
    """Put the bottle (at rest) with its centre ``rise`` above its resting height, its axis tilted
    ``tilt_deg`` (base up) and its base ``wall_gap`` from the wall."""
    yaw = env.sample["yaw"]
    c, z = np.cos(tilt_deg * DEG), np.sin(tilt_deg * DEG)
    axis = np.array([np.cos(yaw) * c, np.sin(yaw) * c, z])
    base = np.array([WALL_X - wall_gap, env.sample["y"], 0.0])
    centre = base - axis * HALF_LENGTH
    centre[2] = RADIUS + rise
    q = env._bottle_qpos
    env.data.qpos[q : q + 3] = centre
    yaw_q = rotvec_to_quat(np.array([0.0, 0.0, yaw]))
    tilt_q = rotvec_to_quat(np.array([0.0, -tilt_deg * DEG, 0.0]))
    quat = np.empty(4)
    mujoco.mju_mulQuat(quat, yaw_q, tilt_q)
    env.data.qpos[q + 3 : q + 7] = quat
    mujoco.mj_forward(env.model, env.data)
    env._sync_geometry()


def _next_instant(env):
    env.data.time += 1.0 / env.config.control_hz


def test_success_needs_the_bottle_held_lifted_and_level(env):
    env.reset(seed=4)
    env.set_hand_pose([-0.15, 0.15, 0.25], [1.0, 0.0, 0.0, 0.0], 0.08)
    _place(env, rise=LIFT + 0.005, tilt_deg=0.5 * LEVEL_DEG)
    s = env.privileged_state()
    assert s["rise"] == pytest.approx(LIFT + 0.005) and s["tilt_deg"] == pytest.approx(0.5 * LEVEL_DEG)
    assert s["wall_distance"] == pytest.approx(0.005)
    assert env.lifted_level()
    for step in range(1, HOLD_STEPS + 1):
        _next_instant(env)
        assert env._is_success() == (step >= HOLD_STEPS)
        assert env._is_success() == (step >= HOLD_STEPS)  # asking twice about one state counts once
    assert env.privileged_state()["hold_steps"] == HOLD_STEPS
    # Each condition fails it on its own, and a failing step restarts the count.
    failing = (
        dict(rise=LIFT - 0.002),
        dict(rise=LIFT + 0.01, tilt_deg=LEVEL_DEG + 0.5),
        dict(rise=LIFT + 0.01, tilt_deg=-(LEVEL_DEG + 0.5)),
        dict(rise=LIFT + 0.01, wall_gap=WALL_REACH + 0.002),
    )
    for kwargs in failing:
        _place(env, **kwargs)
        assert not env.lifted_level(), kwargs
        _next_instant(env)
        assert not env._is_success() and env.privileged_state()["hold_steps"] == 0
    _place(env, rise=LIFT + 0.01)
    for _ in range(HOLD_STEPS - 1):
        _next_instant(env)
        assert not env._is_success()
    # A new episode starts the count again.
    env.reset(seed=4)
    assert env.privileged_state()["hold_steps"] == 0


def test_dense_reward_follows_its_formula():
    e = LiftBottleEnv(rgb=False, reward_type="dense")
    e.reset(seed=5, options={"hidden": {"com_offset": 0.02, "mass": 1.0}})
    # (rise m, tilt deg, base's gap to the wall m): on the table, half lifted and tilted, lifted
    # and level, too far from the wall, tilted beyond the level factor's range.
    cases = [(0.0, 0.0, 0.005), (0.03, 12.0, 0.005), (0.06, 3.0, 0.005), (0.06, 3.0, 0.06), (0.06, 40.0, 0.005)]
    for rise, tilt, gap in cases:
        hand = np.array([-0.02, 0.01, 0.2])
        e.set_hand_pose(hand, [1.0, 0.0, 0.0, 0.0], 0.08)
        _place(e, rise=rise, tilt_deg=tilt, wall_gap=gap)
        _next_instant(e)
        assert not e._is_success()  # as a step does: success first, then the reward
        d = np.linalg.norm(e.hand_pos - e.data.xipos[e._bottle])
        lift = np.clip(rise / 0.05, 0, 1) * max(0.0, 1 - tilt / 30.0) * (gap < 0.05)
        hold = min(e.privileged_state()["hold_steps"], HOLD_STEPS) / HOLD_STEPS
        expected = 0.2 * np.exp(-d / 0.05) + 0.5 * lift + 0.1 * hold
        assert e._dense_reward() == pytest.approx(expected, abs=1e-9), (rise, tilt, gap)
    # Both pads on the bottle add 0.2: close on it where it lies.
    e.reset(seed=5)
    s = e.privileged_state()
    yaw = np.arctan2(s["bottle_axis"][1], s["bottle_axis"][0])
    e.set_hand_pose([*s["bottle_centre"][:2], RADIUS], rotvec_to_quat(np.array([0.0, 0.0, yaw])), 0.08)
    for _ in range(6):
        e.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))
    assert all(e.pads_touching(e._bottle_geoms))
    d = np.linalg.norm(e.hand_pos - e.data.xipos[e._bottle])
    assert e._dense_reward() == pytest.approx(0.2 * np.exp(-d / 0.05) + 0.2, abs=1e-9)
    e.close()


class _NoTouch(dict):
    """An observation that fails the test if a tactile key is read."""

    def __getitem__(self, key):
        assert not key.startswith("tactile_"), f"the touch-blind expert read {key}"
        return super().__getitem__(key)


def _episode(e, seed, touch=True, blank=False, guard=False):
    obs, _ = e.reset(seed=seed)
    expert = make_expert(e, noise=0.1, seed=seed, touch=touch)
    expert.reset()
    # After planning, the expert may not read the simulator (the pose it read is the camera's).
    e.privileged_state = lambda: pytest.fail("the expert read privileged_state() after reset")
    try:
        while True:
            o = blank_touch(obs) if blank else obs
            obs, _, terminated, truncated, info = e.step(expert(_NoTouch(o) if guard else o))
            if terminated or truncated or expert.t >= 120:
                return bool(info["is_success"]), expert
    finally:
        del e.privileged_state


def test_expert_feels_and_the_blind_one_does_not():
    e = LiftBottleEnv(rgb=False)
    seeds = range(6)
    full = [_episode(e, s) for s in seeds]
    blind = [_episode(e, s, touch=False, guard=True) for s in seeds]
    blank = [_episode(e, s, blank=True) for s in seeds]
    e.close()
    assert sum(ok for ok, _ in full) >= 5, [ok for ok, _ in full]
    assert sum(ok for ok, _ in blind) <= 2, [ok for ok, _ in blind]
    assert all(x.regrasps == 0 for _, x in blind + blank)  # nothing felt: the prior, no search
    assert abs(sum(ok for ok, _ in blank) - sum(ok for ok, _ in blind)) <= 1
    assert any(x.regrasps > 0 for _, x in full)
