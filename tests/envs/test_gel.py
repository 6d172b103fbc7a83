"""The gel's material model (one for every pad) and the legibility of its images.

A sphere pressed with a known force into each task's left pad gives the documented depth
(``envs.tactile``: a Winkler layer, ``F = pi k delta^2 (R - delta / 3)``); the images show a small
imprint, an edge and a flat face over the whole pad (``envs.gel_shading``).
"""

from importlib import import_module

import mujoco
import numpy as np
import pytest

import envs
from envs.gel_shading import GelShader, no_contact_image
from envs.tactile import GEL_MODULUS_MPA, winkler_depth

#: Where the hand waits, open, for the probe: inside every task's workspace, away from its objects.
FAR = np.array([-0.12, -0.12, 0.24])
K = GEL_MODULUS_MPA / 4.0  # N/mm^3, E / h for the 4 mm gel


def sphere_depth(force, radius_mm):
    """The documented peak depth (mm) of a sphere of radius R under force F."""
    lo, hi = 0.0, 4.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.pi * K * mid**2 * (radius_mm - mid / 3) < force else (lo, mid)
    return 0.5 * (lo + hi)


def task_class(task):
    module, name = envs.registry.BUILTIN_TASKS[task][1].split(":")
    return getattr(import_module(module), name)


def press(task, force, radius=0.004, offset=(0.0, 0.0), steps=12, box=None, **cfg):
    """Press a sphere of ``radius`` m (or a box of half sizes ``box``), on a slide joint along the
    pad normal and pushed by a constant force (N), into the left pad of the task's gripper, held
    open away from the task's objects; ``offset``: (x, z) of its centre on the pad, m. Returns the
    env and the last observation."""

    class Probe(task_class(task)):
        def _build_spec(self):
            spec = super()._build_spec()
            half = radius if box is None else box[1]
            pos = FAR + [offset[0], 0.045 - half - 0.001, offset[1]]
            body = spec.worldbody.add_body(name="probe_sphere", pos=pos.tolist())
            body.add_joint(name="probe_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0], damping=3.0)
            if box is None:
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=0.2)
            else:
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(box), mass=0.2)
            return spec

    env = Probe(**{"tactile_noise_std": 0.0, "rgb": False, **cfg})
    env.reset(seed=0)
    env.set_hand_pose(FAR, [1.0, 0.0, 0.0, 0.0], 0.09)
    body = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "probe_sphere")
    env.data.xfrc_applied[body, 1] = force  # N along +y, into the left pad
    obs = None
    for _ in range(steps):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
    return env, obs


@pytest.mark.parametrize("task", list(envs.TASKS))
@pytest.mark.parametrize("force", [1.44, 6.0])
def test_a_sphere_pressed_with_a_known_force_gives_the_documented_depth(task, force):
    env, obs = press(task, force)
    expected = sphere_depth(force, 4.0)  # 1.0 mm at 1.44 N, 2.0 mm at 6 N
    depth = obs["tactile_depth_left"]
    assert env.pads["left"].normal_force == pytest.approx(force, rel=0.03)  # the measured force
    assert depth.max() == pytest.approx(expected, rel=0.08), (task, force, depth.max(), expected)
    assert not obs["tactile_depth_right"].any()
    # The imprint's area is the cap's: pi a^2 with a^2 = 2 R delta - delta^2.
    area = (depth > 0).sum() * np.prod(env.pads["left"].mm_per_pixel)
    assert area == pytest.approx(np.pi * (8.0 * expected - expected**2), rel=0.2)


def test_a_hundredth_of_a_newton_shows():
    """0.01 N on the 4 mm sphere: half a cubic millimetre of gel, an imprint 0.08 mm deep (at the image's pitch, a
    dozen pixels), that balances the force."""
    env, obs = press("LiftBottle", 0.01, steps=20)
    pad, depth = env.pads["left"], obs["tactile_depth_left"]
    assert pad.normal_force == pytest.approx(0.01, rel=1e-3)
    assert depth.max() == pytest.approx(sphere_depth(0.01, 4.0), rel=0.15) and (depth > 0).sum() > 5
    assert pad.stiffness * depth.sum() * pad.pixel_area == pytest.approx(0.01, rel=1e-3)


def test_the_depth_follows_the_law_not_mujocos_penetration():
    """Doubling the sphere's mass changes MuJoCo's penetration, not the sensor's depth."""
    depths = [press("LiftBottle", 3.0, radius=r)[1]["tactile_depth_left"].max() for r in (0.003, 0.006)]
    assert depths[0] == pytest.approx(sphere_depth(3.0, 3.0), rel=0.08)
    assert depths[1] == pytest.approx(sphere_depth(3.0, 6.0), rel=0.08)


def test_winkler_solve_balances_the_force_and_bottoms_out():
    rng = np.random.default_rng(0)
    gap = rng.uniform(-1.0, 3.0, (48, 36)).astype(np.float32)
    d = winkler_depth(gap, 5.0, 0.125, 0.15, 4.0)
    assert 0.125 * 0.15 * d.sum() == pytest.approx(5.0, rel=1e-4)
    assert np.all(d[gap > gap.min() + d.max() + 1e-4] == 0)  # only the deepest points take load
    flat = winkler_depth(np.zeros((10, 10), np.float32), 1e6, 0.125, 1.0, 4.0)
    assert np.all(flat == 4.0)  # bottomed out
    assert not winkler_depth(gap, 0.0, 0.125, 0.15, 4.0).any()
    # Gaps of any float dtype and layout (the kernel reads contiguous float32): the same solve.
    for other in (gap.astype(np.float64), np.asfortranarray(gap)):
        np.testing.assert_array_equal(winkler_depth(other, 5.0, 0.125, 0.15, 4.0), d)


def contact_change(img, blank, depth):
    inside = depth > 0
    return np.abs(img.astype(float) - blank).mean(axis=2)[inside].mean()


def test_a_small_sphere_pressed_1mm_changes_a_32x32_image_by_20_grey_levels():
    env, obs = press("LiftBottle", sphere_depth_force(1.0), tactile_shape=(32, 32), tactile_noise_std=3.0)
    depth = obs["tactile_depth_left"]
    assert depth.max() == pytest.approx(1.0, rel=0.08)
    blank = no_contact_image((32, 32))
    change = contact_change(obs["tactile_left"], blank, depth)
    assert change >= 20.0, change
    # Outside the contact only the noise (and the blur's fringe) remains.
    far = np.ones_like(depth, bool)
    rows, cols = np.nonzero(depth)
    far[max(rows.min() - 4, 0) : rows.max() + 5, max(cols.min() - 4, 0) : cols.max() + 5] = False
    assert np.abs(obs["tactile_left"].astype(float) - blank)[far].mean() < 4.0


def sphere_depth_force(delta, radius_mm=4.0):
    return np.pi * K * delta**2 * (radius_mm - delta / 3)


def test_an_edge_across_the_pad_is_visible():
    """A box's flat face pressed into the palm half of the pad, its edge across the pad's middle."""
    env, obs = press("InsertHole", 8.0, box=(0.012, 0.005, 0.01), offset=(0.0, 0.0101))
    depth = obs["tactile_depth_left"]
    rows = np.nonzero(depth.any(axis=1))[0]
    assert rows.min() == pytest.approx(24, abs=1) and rows.max() == 47  # the face covers rows 24-47
    img = obs["tactile_left"].astype(float)
    profile = np.abs(img - no_contact_image(depth.shape)).mean(axis=(1, 2))  # mean change per row
    assert profile[:18].max() < 2.0, profile  # the free half: as without contact
    edge = rows.min()
    assert profile[edge - 2 : edge + 3].max() > 20.0, profile  # a step of > 20 grey levels ...
    assert profile[edge + 2 :].mean() > 15.0, profile  # onto the pressed face


def test_a_flat_face_over_the_whole_pad_is_legible_and_grows_with_force():
    shader = GelShader((48, 36), (18.6 / 48, 14.3 / 36))
    blank = no_contact_image((48, 36)).astype(float)
    changes = []
    for force in (2.0, 10.0, 30.0):  # N over the 266 mm^2 pad: 0.06, 0.30, 0.90 mm
        depth = np.full((48, 36), force / (K * 18.6 * 14.3), np.float32)
        changes.append(np.abs(shader.render(depth).astype(float) - blank).mean())
    assert changes[0] > 6.0, changes
    assert changes[1] > 20.0 and changes[2] > changes[1] + 5.0, changes


def test_the_env_image_without_contact_is_blank_touchs():
    env, obs = press("PullOutKey", 0.0, steps=3)
    assert not obs["tactile_depth_left"].any() and not obs["tactile_shear_left"].any()
    blank = envs.blank_touch(obs)
    np.testing.assert_array_equal(obs["tactile_left"], blank["tactile_left"])
