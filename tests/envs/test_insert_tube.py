"""Task-specific tests of InsertTube v1: the rim that turns a swept tube in the grasp (and where it
says the bore is), the push that misses the bore and jams the tube, the push at the bore that
succeeds, the dense reward, and an expert that follows the rim it feels."""

from __future__ import annotations

import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs.experts.base import ScriptedExpert
from envs.experts.imprint import band_pose
from envs.experts.insert_tube import SWEEP_HEIGHT, InsertTubeExpert
from envs.tasks.insert_tube import (
    COLLAR_HALF,
    COLLAR_TOP,
    BOARD_TOP,
    PLATE_TOP,
    TUBE_RADIUS,
    InsertTubeEnv,
)
from tests.envs.dense_episode import expert_dense_rewards

VERTICAL = np.array([1.0, 0.0, 0.0, 0.0])
#: The rim's distance from the bore's axis, for the tube's axis: the collar's half width and the tube's radius.
RIM = COLLAR_HALF + TUBE_RADIUS


@pytest.fixture(scope="module")
def env():
    e = InsertTubeEnv(rgb=False, tactile_noise_std=0.0)
    yield e
    e.close()


class Tip:
    """Noise-free moves of the tube's tip to points in the slot's frame (the tube as grasped at reset)."""

    def __init__(self, env, socket_dx: float, seed: int = 0):
        self.env = env
        self.obs, _ = env.reset(seed=seed, options={"hidden": {"socket_dx": socket_dx}})
        state = env.privileged_state()
        self.slot, self.tip0 = state["slot_centre"], state["tube_tip_in_hand"]
        self.servo = ScriptedExpert(env, noise=0.0).servo
        self.terminated = False

    def go(self, x: float, z: float, steps: int = 1) -> dict:
        for _ in range(steps):
            action = self.servo(self.slot + [x, 0.0, z] - self.tip0, VERTICAL, 1.0)
            self.obs, _, self.terminated, _, _ = self.env.step(action)
        return self.obs

    def turn(self) -> float:
        """The band's angle (deg), both pads averaged: the tube's angle in the grasp as the imprint shows it."""
        return float(np.degrees(np.mean([band_pose(self.obs[f"tactile_depth_{s}"], self.env.pads[s].mm_per_pixel)[0]
                                         for s in ("left", "right")])))


def sweep(env, socket_dx: float, start: float):
    """Through the slot at ``start`` (m along it), the tip down to the sweep height, then along +x at
    1.5 mm a step. Returns, per sweep step, the commanded tip x, the true tip x, whether the tube
    touches the socket, the felt turn (deg, since the sweep began), the mean x shear inside both
    contacts (mm) and the hand's distance from its target (m)."""
    tip = Tip(env, socket_dx)
    sweep_z = BOARD_TOP + SWEEP_HEIGHT - PLATE_TOP
    tip.go(start, 0.012, 20)
    tip.go(start, sweep_z, 12)
    ref = tip.turn()
    rows = []
    for i in range(30):
        x = start + 0.0015 * (i + 1)
        obs = tip.go(x, sweep_z)
        shear = [obs[f"tactile_shear_{s}"][..., 0][obs[f"tactile_depth_{s}"] > 0].mean() for s in ("left", "right")]
        contact = env.privileged_state()["rim_contact"][0]
        rows.append((x, env.tube_tip[0] - tip.slot[0], contact, tip.turn() - ref, float(np.mean(shear)),
                     float(np.linalg.norm(env.hand_pos - env.target_pos))))
    return np.array(rows)


@pytest.mark.parametrize("socket_dx", [-0.02, 0.01])
def test_a_swept_tube_turns_in_the_grasp_where_its_tip_meets_the_rim(env, socket_dx):
    rows = sweep(env, socket_dx, socket_dx - RIM - 0.012)
    x, tip_x, contact, turn, shear, tracking = rows.T
    met = int(np.argmax(contact))
    assert 5 < met < 20 and contact[met:].all()  # the sweep reached the rim and stays on it
    assert abs(turn[:met]).max() < 0.1 and abs(shear[:met]).max() < 0.05  # free: nothing moves in the grasp
    # The tip stays at the rim while the hand moves on: the tube turns (0.9 deg per mm of travel) ...
    assert abs(tip_x[met] - (socket_dx - RIM)) < 0.001 and np.all(tip_x[met : met + 8] < socket_dx - RIM + 0.0005)
    assert turn[met + 1] > 0.5 and turn[met + 5] > turn[met + 1] + 4.0, turn[met:]
    rate = (turn[met + 5] - turn[met + 1]) / (1000 * (x[met + 5] - x[met + 1]))
    assert 0.7 < rate < 1.1, rate
    # ... which the shear fields show too (the gel under the band moves with the turning tube) ...
    assert abs(shear[met + 5]) > 0.2
    # ... while the hand itself follows its target (the turn is in the grasp).
    assert tracking.max() < 0.002


def test_the_tip_where_the_turn_is_first_felt_is_the_rim(env):
    """The expert's estimate: the tip (measured hand pose, felt turn) when the turn exceeds 0.5 deg,
    plus the rim's distance, is the bore's axis."""
    for socket_dx in (-0.025, 0.0, 0.025):
        expert = InsertTubeExpert(env, noise=0.0)
        obs, _ = env.reset(seed=1, options={"hidden": {"socket_dx": socket_dx}})
        expert.reset()
        while expert.phase <= expert.SWEEP:
            obs, *_ = env.step(expert(obs))
        assert expert.estimate == pytest.approx(socket_dx, abs=0.0008)


@pytest.mark.parametrize("offset", [0.010, 0.020])
def test_a_push_that_misses_the_bore_slides_the_tube_into_the_hand_and_jams_it(env, offset):
    """10 mm off the axis the tip lands on the collar's top, 20 mm off beside it on the board: either
    holds it up above the success depth, so the tube slides into the hand until it jams."""
    tip = Tip(env, 0.0)
    tip.go(offset, 0.012, 20)
    for z in np.linspace(0.0, COLLAR_TOP - 0.019 - PLATE_TOP, 12):
        obs = tip.go(offset, z)
    state = env.privileged_state()
    assert state["jammed"][0] and state["slip"][0] < -0.005 and not tip.terminated
    assert state["depth"][0] < (0.001 if offset < RIM else 0.011)  # held up on the collar's top or the board
    # The tube pushed towards the palm: the markers under the band move along +rows on both pads.
    for side in ("left", "right"):
        assert obs[f"tactile_shear_{side}"][..., 1][obs[f"tactile_depth_{side}"] > 0].mean() > 1.0
    tip.go(0.0, 0.012, 10)  # a jam is for the rest of the episode
    assert not env._is_success()


@pytest.mark.parametrize("offset", [0.0, 0.002, 0.004])
def test_a_straight_push_within_the_rounded_tips_reach_of_the_axis_succeeds(env, offset):
    tip = Tip(env, 0.0)
    tip.go(offset, 0.012, 20)
    for z in np.linspace(0.0, COLLAR_TOP - 0.019 - PLATE_TOP, 12):
        tip.go(offset, z)
        if tip.terminated:
            break
    assert tip.terminated


def test_socket_range_beyond_the_slot_is_refused():
    with pytest.raises(ValueError, match="socket_dx must lie in"):
        InsertTubeEnv(rgb=False, extra={"socket_dx": (-0.03, 0.03)})


def test_dense_reward_rises_to_success_and_is_zero_once_jammed():
    dense = InsertTubeEnv(rgb=False, reward_type="dense")
    obs, _ = dense.reset(seed=0, options={"hidden": {"socket_dx": 0.01}})
    rewards = expert_dense_rewards(dense, InsertTubeExpert(dense, noise=0.0), obs, 120)
    assert rewards[-2] > rewards[0]
    dense.jammed = True
    assert dense._dense_reward() == 0.0
    dense.close()


def test_the_expert_inserts_where_it_felt_the_rim_and_the_blind_one_at_the_prior(env):
    """The same seed, two offsets: the full expert's insertion point follows the offset it never
    reads, and it succeeds both times; the touch-blind one inserts at 0 and fails the far offset."""
    for socket_dx in (-0.018, 0.012):
        for touch in (True, False):
            obs, _ = env.reset(seed=3, options={"hidden": {"socket_dx": socket_dx}})
            expert = InsertTubeExpert(env, noise=0.0, touch=touch)
            expert.reset()
            for _ in range(120):
                obs, _, terminated, _, _ = env.step(expert(obs))
                if terminated:
                    break
            assert terminated == touch, (socket_dx, touch)
            assert expert.estimate == pytest.approx(socket_dx if touch else 0.0, abs=0.001)
