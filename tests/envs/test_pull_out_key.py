"""Task-specific tests of PullOutKey v1: randomisation, the hidden detent (invisible, felt), the
ward's window, the jam, success, and the expert's perception."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (sets MUJOCO_GL before anything renders)
from envs import make_expert
from envs.experts.base import ScriptedExpert
from envs.experts.pull_out_key import RESIST_DEG, hand_yaw, imprint_tilt
from envs.tasks.pull_out_key import (
    BOW_HEIGHT,
    DEG,
    END_STOP_DEG,
    HOUSING_TOP,
    RIDGE_HALF_WIDTH_DEG,
    WITHDRAWN,
    PullOutKeyEnv,
    yaw_quat,
)


@pytest.fixture(scope="module")
def env():
    e = PullOutKeyEnv(rgb=False)
    yield e
    e.close()


def _grasp_point(env) -> np.ndarray:
    return np.array([*env.privileged_state()["housing_pos"][:2], HOUSING_TOP + BOW_HEIGHT])


def _pinch(env) -> ScriptedExpert:
    """Noise-free approach: above the head, down around it, close. Returns the servo helper."""
    ex = ScriptedExpert(env, noise=0.0)
    grasp = _grasp_point(env)
    for dz, grip, n in ((0.05, -1.0, 16), (0.0, -1.0, 14), (0.0, 1.0, 6)):
        for _ in range(n):
            env.step(ex.servo(grasp + [0, 0, dz], yaw_quat(env.privileged_state()["key_yaw"][0]), grip))
    assert all(env.pads_touching({env._bow_geom})), "the pinch missed the head"
    return ex


def _turn_to(env, ex, key_angle: float, rate: float = 0.03, steps: int = 40) -> None:
    """Turn the pinched key until the hand is at the yaw that puts the key at ``key_angle`` (rad)."""
    offset = hand_yaw(env.hand_quat) - env.privileged_state()["key_yaw"][0]
    goal = env.slot_yaw + key_angle + offset
    for _ in range(steps):
        yaw = hand_yaw(env.target_quat)
        env.step(ex.servo(_grasp_point(env), yaw_quat(yaw + np.clip(goal - yaw, -rate, rate)), 1.0))


def _pull(env, ex, steps: int = 10) -> None:
    yaw = yaw_quat(hand_yaw(env.target_quat))
    for _ in range(steps):
        target = _grasp_point(env)
        target[2] = env.hand_pos[2] + 0.008
        env.step(ex.servo(target, yaw, 1.0))


def test_randomisation_in_documented_ranges(env):
    for seed in range(20):
        _, info = env.reset(seed=seed)
        s = env.privileged_state()
        lock = env.model.body_pos[env._lock_body]
        assert np.all(np.abs(lock[:2]) <= 0.03) and lock[2] == 0.0
        assert abs(s["slot_yaw"][0]) <= 45 * DEG
        detent_deg = info["hidden"]["detent_deg"]
        assert 30.0 <= detent_deg <= 90.0 and env.detent == pytest.approx(detent_deg * DEG)
        # The ward (notch and plunger) is turned to the detent.
        assert env.model.body_quat[env._ward_body] == pytest.approx(yaw_quat(env.detent))
        # After settling the key is where it was put: inserted, at its start angle, unheld, free.
        assert 0.0 <= s["key_turn"][0] <= 10 * DEG + 1e-3
        assert s["key_turn"][0] == pytest.approx(env.start_angle, abs=1e-3)
        assert abs(s["key_lift"][0]) < 1e-3 and not env.jammed
        assert not any(env.pads_touching({env._bow_geom}))
        hand_above = env.hand_pos - s["bow_pos"]
        assert 0.085 <= hand_above[2] <= 0.125 and np.all(np.abs(hand_above[:2]) <= 0.031)
        assert "detent" not in " ".join(s), "privileged_state() must hold only what the camera sees"


def test_detent_is_invisible_to_the_camera():
    images, states = [], []
    e = PullOutKeyEnv(tactile=False)
    for detent in (30.0, 90.0):
        obs, _ = e.reset(seed=7, options={"hidden": {"detent_deg": detent}})
        images.append(obs["rgb"])
        states.append(e.privileged_state())
    e.close()
    for key in states[0]:
        np.testing.assert_allclose(states[0][key], states[1][key], atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(images[0], images[1])


def test_ranges_that_overlap_the_ridge_are_refused():
    with pytest.raises(ValueError, match="start_deg high"):
        PullOutKeyEnv(rgb=False, tactile=False, extra={"start_deg": (0.0, 25.0)})
    with pytest.raises(ValueError, match="detent_deg high"):
        PullOutKeyEnv(rgb=False, tactile=False, extra={"detent_deg": (30.0, 100.0)})
    narrow = PullOutKeyEnv(rgb=False, tactile=False, extra={"detent_deg": (40.0, 41.0)})
    _, info = narrow.reset(seed=0)
    assert 40.0 <= info["hidden"]["detent_deg"] <= 41.0


def test_success_criterion_on_hand_made_states(env):
    env.reset(seed=3)
    key_yaw = env.privileged_state()["key_yaw"][0]

    def place(lift: float, pinch: bool) -> bool:
        env.data.qpos[env._turn_qpos] = env.detent
        env.data.qpos[env._lift_qpos] = lift
        env._sync_geometry()
        bow = env.bow_pos()
        hand = bow if pinch else bow + np.array([0.0, 0.0, 0.08])
        # A 7.4 mm gap on the 8 mm head: both gels pressed 0.3 mm.
        env.set_hand_pose(hand, yaw_quat(key_yaw + env.detent - env.start_angle), 0.0074 if pinch else 0.09)
        env._sync_geometry()
        return env._is_success()

    assert place(WITHDRAWN + 0.005, pinch=True)
    assert not place(WITHDRAWN + 0.005, pinch=False)  # raised but not held
    assert not place(WITHDRAWN - 0.01, pinch=True)  # held but not out
    env.jammed = True
    assert not place(WITHDRAWN + 0.005, pinch=True)  # a jammed key never succeeds
    assert env._dense_reward() == 0.0


def test_detent_torque_profile(env):
    """Quasi-static sweep of the key alone (no gripper): the plunger resists the turn over the 8°
    before the detent, pushes the key on over the 8° after it, and does nothing elsewhere."""
    env.reset(seed=0, options={"hidden": {"detent_deg": 50.0}})
    m, d = env.model, env.data
    env.set_hand_pose([0.2, 0.2, 0.3], [1.0, 0.0, 0.0, 0.0], 0.09)
    detent_geoms = {m.geom("ridge").id, m.geom("collar").id}
    dof = m.jnt_dofadr[env._turn_joint]
    f6 = np.zeros(6)

    def torque(rel_deg: float) -> float:
        for _ in range(40):  # the plunger settles with the key held at this angle
            d.qpos[env._turn_qpos] = env.detent + rel_deg * DEG
            d.qvel[dof] = 0.0
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        tau = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 in detent_geoms or c.geom2 in detent_geoms:
                mujoco.mj_contactForce(m, d, i, f6)
                f = c.frame.reshape(3, 3).T @ f6[:3]  # on geom2
                f = f if c.geom2 in detent_geoms else -f
                tau += np.cross(c.pos - d.xpos[env._key_body], f)[2]
        return tau

    resist = [torque(r) for r in (-6.0, -5.0, -3.0)]
    release = [torque(r) for r in (3.0, 5.0, 6.0)]
    assert all(t < -0.005 for t in resist), resist  # against a positive turn
    assert all(t > 0.005 for t in release), release
    assert abs(torque(0.0)) < 0.001
    assert max(abs(torque(r)) for r in (-12.0, -RIDGE_HALF_WIDTH_DEG - 1, RIDGE_HALF_WIDTH_DEG + 1, 12.0)) < 1e-4
    assert 0.008 < -min(resist) < 0.02  # well inside what the pinch transmits (about 25 mN m)


def test_turning_the_hand_turns_the_key_freely(env):
    env.reset(seed=11, options={"hidden": {"detent_deg": 90.0}})
    ex = _pinch(env)
    start = env.key_turn
    _turn_to(env, ex, start + 0.4, rate=0.05, steps=12)
    assert env.key_turn - start == pytest.approx(0.4, abs=0.02)
    assert all(env.pads_touching({env._bow_geom})) and not env.jammed


@pytest.mark.parametrize("offset_deg, comes_out", [(0.0, True), (3.0, True), (-3.0, True), (6.0, False), (-6.0, False)])
def test_the_key_comes_out_only_at_the_detent(env, offset_deg, comes_out):
    env.reset(seed=5, options={"hidden": {"detent_deg": 50.0}})
    ex = _pinch(env)
    _turn_to(env, ex, env.detent + offset_deg * DEG)
    assert env.key_turn == pytest.approx(env.detent + offset_deg * DEG, abs=1.0 * DEG)
    _pull(env, ex)
    if comes_out:
        assert env.key_lift >= WITHDRAWN and env._is_success() and not env.jammed
    else:
        # Pulled off the notch, the pin meets the ward after its 5 mm of play: the key jams.
        assert env.jammed and env.key_lift < 0.0055 and not env._is_success()


def test_a_jammed_key_stays_put(env):
    env.reset(seed=5, options={"hidden": {"detent_deg": 50.0}})
    ex = _pinch(env)
    _turn_to(env, ex, 30 * DEG)
    _pull(env, ex, steps=4)
    assert env.jammed
    held = env.key_turn
    _turn_to(env, ex, env.detent, steps=20)  # turning to the notch no longer helps
    _pull(env, ex)
    assert env.key_turn == pytest.approx(held, abs=0.5 * DEG) and not env._is_success()


def test_over_twisting_against_the_end_stop_jams(env):
    env.reset(seed=2, options={"hidden": {"detent_deg": 40.0}})
    ex = _pinch(env)
    _turn_to(env, ex, (END_STOP_DEG - 3.0) * DEG, rate=0.06, steps=40)
    assert not env.jammed, "turning freely up to the end stop must not jam"
    _turn_to(env, ex, (END_STOP_DEG + 15.0) * DEG, rate=0.05, steps=10)
    assert env.jammed and env.key_turn == pytest.approx(END_STOP_DEG * DEG, abs=1.0 * DEG)


def _twist_deg(obs) -> float | None:
    left, right = imprint_tilt(obs["tactile_depth_left"]), imprint_tilt(obs["tactile_depth_right"])
    return None if left is None or right is None else float(np.degrees(np.arctan(0.5 * (right - left))))


def test_touch_shows_the_detent_before_the_camera_can():
    """Turning slowly through the detent (noise-free): the imprints' opposite tilts rise (resistance)
    and reverse (release) around it, the shear fields move oppositely on the two pads, and the key
    never lags the hand by a degree (the camera cannot tell)."""
    env = PullOutKeyEnv(rgb=False)
    env.reset(seed=0, options={"hidden": {"detent_deg": 40.0}})
    ex = _pinch(env)
    offset = hand_yaw(env.hand_quat) - env.privileged_state()["key_yaw"][0]
    rows = []
    yaw = hand_yaw(env.target_quat)
    while env.key_turn < env.detent + 12 * DEG:
        yaw += 0.025
        obs, *_ = env.step(ex.servo(_grasp_point(env), yaw_quat(yaw), 1.0))
        lag = np.degrees(hand_yaw(env.hand_quat) - offset - env.slot_yaw - env.key_turn)
        inside = obs["tactile_depth_left"] > 0, obs["tactile_depth_right"] > 0
        shear = [float(obs[f"tactile_shear_{s}"][..., 0][m].mean()) for s, m in zip(("left", "right"), inside)]
        rows.append(((env.key_turn - env.detent) / DEG, _twist_deg(obs), lag, shear))
    free = [r for r in rows if r[0] < -RIDGE_HALF_WIDTH_DEG - 1]
    resist = [r for r in rows if -6.5 <= r[0] <= -3.0]
    release = [r for r in rows if 3.0 <= r[0] <= 6.5]
    base = np.mean([r[1] for r in free])
    assert resist and release and all(abs(r[1] - base) < 0.2 for r in free)
    assert all(r[1] - base > RESIST_DEG for r in resist), resist
    assert all(r[1] - base < -0.2 for r in release), release
    assert max(abs(r[2]) for r in rows) < 1.0  # the key never lags the hand visibly
    peak = max(resist, key=lambda r: r[1])
    assert peak[3][0] * peak[3][1] < 0.0 and min(abs(v) for v in peak[3]) > 0.01  # opposite shear, mm
    env.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_feels_the_detent_and_pulls_the_key(seed):
    env = PullOutKeyEnv(rgb=False)
    obs, _ = env.reset(seed=seed)
    expert = make_expert(env, seed=seed)
    expert.reset()
    for _ in range(120):
        obs, _, terminated, truncated, info = env.step(expert(obs))
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and not env.jammed
    assert expert._detent == pytest.approx(env.detent, abs=2.5 * DEG)
    env.close()


class _NoTouch(dict):
    """An observation that fails the test when a tactile key is read (or even looked up)."""

    def _check(self, key):
        if str(key).startswith("tactile_"):
            raise AssertionError(f"the touch-blind expert read {key}")

    def __getitem__(self, key):
        self._check(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._check(key)
        return super().get(key, default)

    def __contains__(self, key):
        self._check(key)
        return super().__contains__(key)


def test_blind_expert_never_reads_touch_and_pulls_at_the_prior():
    env = PullOutKeyEnv(rgb=False)
    lo, hi = env.ranges["detent_deg"]
    results = {}
    for detent in (0.5 * (lo + hi), lo):
        obs, _ = env.reset(seed=4, options={"hidden": {"detent_deg": detent}})
        expert = make_expert(env, seed=4, touch=False)
        expert.reset()
        for _ in range(120):
            obs, _, terminated, truncated, info = env.step(expert(_NoTouch(obs)))
            if terminated or truncated:
                break
        results[detent] = (bool(info["is_success"]), env.jammed)
        assert env.key_turn == pytest.approx(0.5 * (lo + hi) * DEG, abs=3 * DEG)
    assert results == {0.5 * (lo + hi): (True, False), lo: (False, True)}
    env.close()


def test_dense_reward_follows_its_formula(env):
    """The docstring's formula, computed from where key and hand were put: the key's angle from the
    keyway and its lift, the tool centre point's offset from the head's centre, the pinch."""
    env.reset(seed=3)
    detent = env.hidden["detent_deg"] * DEG
    key_yaw = env.privileged_state()["key_yaw"][0] - env.key_turn  # the keyway's yaw
    pads = {env.model.geom(f"pad_{side}").id for side in ("left", "right")}
    # (key angle from the keyway, lift, hand offset from the head's centre, pinched): at the start,
    # near the detent and pinched, lifted off the detent, out, beyond the lift scale, far above.
    cases = [(0.05, 0.0, (0.0, 0.0, 0.05), False), (detent - 10 * DEG, 0.0, (0.0, 0.0, 0.0), True),
             (detent + 3 * DEG, 0.02, (0.0, 0.0, 0.0), True), (detent, WITHDRAWN + 0.005, (0.0, 0.0, 0.0), True),
             (detent - 40 * DEG, 0.01, (0.02, -0.01, 0.03), False), (detent + 1 * DEG, 0.03, (0.0, 0.0, 0.0), False)]
    for angle, lift, offset, pinch in cases:
        env.data.qpos[env._turn_qpos] = angle
        env.data.qpos[env._lift_qpos] = lift
        env._sync_geometry()
        head = env.data.xpos[env.model.body("head").id].copy()
        # A 7.4 mm gap on the 8 mm head, the pads across its thickness; open, 9 cm.
        env.set_hand_pose(head + offset, yaw_quat(key_yaw + angle), 0.0074 if pinch else 0.09)
        env._sync_geometry()
        contacts = env.data.contact.geom[: env.data.ncon].tolist()
        grasp = all(any({pad, env._bow_geom} == set(pair) for pair in contacts) for pad in pads)
        assert grasp == pinch, (angle, lift, offset)
        reach = np.exp(-np.linalg.norm(offset) / 0.03)
        turn = max(0.0, 1.0 - abs(angle - detent) / (30 * DEG))
        expected = 0.2 * reach + 0.2 * grasp + 0.3 * turn + 0.3 * grasp * np.clip(lift / 0.045, 0, 1)
        assert env._dense_reward() == pytest.approx(expected, abs=1e-9), (angle, lift, offset, pinch)
    env.jammed = True  # a jammed key earns nothing
    assert env._dense_reward() == 0.0
    env.reset(seed=3)
