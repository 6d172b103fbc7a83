"""Tactile physics: contact, force, location, orientation and side of the imprint; the shading model."""

import mujoco
import numpy as np
import pytest

import envs
from envs.base import ASSETS
from envs.gel_shading import MARKER_ALPHA, GelShader, no_contact_image
from envs.rotations import rotvec_to_quat
from envs.tactile import GelPads, GelPadSensor

from tests.envs.scene_env import SceneEnv

PROBE_XML = f"""
<mujoco model="tactile_probe">
  <include file="{ASSETS}/common.xml"/>
  <worldbody>
    <include file="{ASSETS}/gripper.xml"/>
    <body name="probe" mocap="true" pos="0 0 0.5">
      <geom name="probe" type="box" size="0.003 0.003 0.003" rgba="0.9 0.9 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
"""

HAND = np.array([0.0, 0.0, 0.15])


class ProbeEnv(SceneEnv):
    """The gripper with a rigid, immovable (mocap) box of chosen size and pose in the hand frame."""

    settle_steps = 0

    def __init__(self, tmp_path, half_size, probe_pos, probe_rotvec=(0, 0, 0), gap=0.09, extra_body=""):
        path = tmp_path / "probe.xml"
        xml = PROBE_XML.replace('size="0.003 0.003 0.003"', 'size="{} {} {}"'.format(*half_size))
        path.write_text(xml.replace("</worldbody>", extra_body + "</worldbody>"))
        self.xml_file = str(path)
        self.probe_pos = HAND + np.asarray(probe_pos)
        self.probe_quat = rotvec_to_quat(np.asarray(probe_rotvec, dtype=float))
        self.start_gap = gap
        super().__init__(tactile_noise_std=0.0, rgb=False)

    def _reset_task(self):
        self.set_hand_pose(HAND, [1, 0, 0, 0], self.start_gap)
        self.data.mocap_pos[1] = self.probe_pos
        self.data.mocap_quat[1] = self.probe_quat


def hold(env, gripper, steps=12):
    obs = None
    for _ in range(steps):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, gripper], np.float32))
    return obs


def test_no_contact_gives_zero_indentation_and_background_image(tmp_path):
    env = ProbeEnv(tmp_path, (0.003, 0.003, 0.003), (0.0, 0.0, -0.2))  # probe far below the fingers
    obs, _ = env.reset(seed=0)
    obs = hold(env, 1.0)  # fingers fully closed on nothing
    assert all(pad.normal_force == 0.0 and pad.partner_body == -1 for pad in env.pads.values())  # no partner
    blank = envs.blank_touch(obs)
    for side in ("left", "right"):
        assert obs[f"tactile_depth_{side}"].shape == (48, 36) and obs[f"tactile_depth_{side}"].dtype == np.float32
        assert obs[f"tactile_shear_{side}"].dtype == np.float32
        assert not obs[f"tactile_depth_{side}"].any() and not obs[f"tactile_shear_{side}"].any()
        np.testing.assert_array_equal(obs[f"tactile_{side}"], blank[f"tactile_{side}"])
        np.testing.assert_array_equal(obs[f"tactile_{side}"], no_contact_image((48, 36)))


def test_harder_grip_indents_deeper_and_balances_the_force(tmp_path):
    env = ProbeEnv(tmp_path, (0.005, 0.015, 0.005), (0.0, 0.0, 0.0))  # a 30 mm wide block between the pads
    env.reset(seed=0)
    depths = []
    for command in (0.5, 0.75, 1.0):  # targets inside the block by 3, 9 and 14 mm
        obs = hold(env, command, steps=15)
        depths.append([obs[f"tactile_depth_{s}"].max() for s in ("left", "right")])
        for side, pad in env.pads.items():  # the Winkler law: k * sum(d) * pixel area = F
            d = obs[f"tactile_depth_{side}"]
            assert pad.stiffness * d.sum() * pad.pixel_area == pytest.approx(pad.normal_force, rel=1e-3)
            # The block's 10 x 10 mm face presses flat: the depth is uniform, F / (k A).
            assert d.max() == pytest.approx(pad.normal_force / (pad.stiffness * 100.0), rel=0.1)
    depths = np.array(depths)  # (commands, pads)
    assert (depths[0] > 0.2).all(), depths  # millimetre scale
    assert (np.diff(depths, axis=0) > 0.1).all(), depths
    assert (depths < 4.0).all(), depths  # never through the 4 mm gel


@pytest.mark.parametrize("weld", [True, False])
@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_each_pad_s_force_is_the_normal_force_of_its_contacts_and_its_partner_the_body_pressing(tmp_path, cone, weld):
    """``GelPads.capture`` under either friction cone: each pad's normal force is the sum of MuJoCo's contact normal
    forces (``mj_contactForce``) over the pad's contacts, and its partner the block squeezed between the pads. With
    the hand's weld off for the last physics step, a pad's contact holds the first constraint row."""
    env = ProbeEnv(tmp_path, (0.005, 0.015, 0.005), (0.0, 0.0, 0.0))
    env.model.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{cone.upper()}")
    gel = GelPads(env.model, list(env.pads.values()))  # reads the cone
    env.reset(seed=0)
    hold(env, 0.75, steps=15)
    env.data.eq_active[:] = weld
    mujoco.mj_step(env.model, env.data)  # a physics step: its contacts and their forces belong together
    assert (env.data.contact.efc_address[0] == 0) == (not weld)
    gel.capture(env.model, env.data)
    probe = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "probe")
    force = np.zeros(6)
    for pad in env.pads.values():
        total = 0.0
        for i in range(env.data.ncon):
            if pad.geom_id in env.data.contact.geom[i]:
                mujoco.mj_contactForce(env.model, env.data, i, force)
                total += force[0]
        assert total > 1.0 and pad.normal_force == pytest.approx(total, rel=1e-9) and pad.partner_body == probe
    env.close()


def test_contacts_without_constraint_rows_carry_no_force(tmp_path):
    """The block squeezed between the pads, the env's step done: its contact list is the one ``mj_collision`` found
    for the state after the sub-steps, not yet through the solver (no constraint rows: ``efc_address`` -1). Read
    there, ``capture`` finds no force on either pad and no partner."""
    env = ProbeEnv(tmp_path, (0.005, 0.015, 0.005), (0.0, 0.0, 0.0))
    gel = GelPads(env.model, list(env.pads.values()))
    env.reset(seed=0)
    hold(env, 0.75, steps=15)
    assert all(pad.normal_force > 1.0 for pad in env.pads.values())  # measured after the sub-steps
    pads = {pad.geom_id for pad in env.pads.values()}
    on_pads = [i for i in range(env.data.ncon) if pads & set(env.data.contact.geom[i].tolist())]
    assert len(on_pads) >= 2 and all(env.data.contact.efc_address[i] == -1 for i in on_pads)
    gel.capture(env.model, env.data)
    assert gel.normal_force.tolist() == [0.0, 0.0] and all(pad.partner_body == -1 for pad in env.pads.values())
    env.close()


def test_pads_of_other_shapes_or_ray_grids_are_refused(tmp_path):
    model = ProbeEnv(tmp_path, (0.003, 0.003, 0.003), (0.0, 0.0, -0.2)).model
    left = GelPadSensor(model, "pad_left", -1, (48, 36))  # 0.8 mm rays: a 23 x 18 grid
    for right in (GelPadSensor(model, "pad_right", 1, (48, 30)), GelPadSensor(model, "pad_right", 1, (48, 36), 0.0)):
        with pytest.raises(ValueError, match="^all pads of a GelPads must share their shape and ray grid$"):
            GelPads(model, [left, right])
    assert GelPads(model, [left, GelPadSensor(model, "pad_right", 1, (48, 36))]).shape == (48, 36)


def test_a_light_touch_under_a_newton_shows_on_both_pads(tmp_path):
    """Half a newton on each pad (the servo's target 0.3 mm inside the block): a faint imprint that still carries
    the force (the Winkler law) and names the block as the pads' partner."""
    env = ProbeEnv(tmp_path, (0.005, 0.015, 0.005), (0.0, 0.0, 0.0))
    env.reset(seed=0)
    obs = hold(env, 0.37, steps=15)
    probe = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "probe")
    for side, pad in env.pads.items():
        d = obs[f"tactile_depth_{side}"]
        assert 0.1 < pad.normal_force < 1.0 and pad.partner_body == probe
        assert 0.0 < d.max() < 0.1
        assert pad.stiffness * d.sum() * pad.pixel_area == pytest.approx(pad.normal_force, rel=1e-3)
    env.close()


def test_left_only_contact_shows_only_on_the_left(tmp_path):
    # The open left pad's surface is at y = +45 mm; a block reaching 1.5 mm into it, nothing near the right.
    env = ProbeEnv(tmp_path, (0.005, 0.005, 0.005), (0.0, 0.045 - 0.005 + 0.0015, 0.0))
    env.reset(seed=0)
    obs = hold(env, -1.0, steps=5)
    assert obs["tactile_depth_left"].max() > 0.1
    assert not obs["tactile_depth_right"].any()
    assert (obs["tactile_right"] == no_contact_image((48, 36))).all()
    # the pixels in contact the kernel counts (the shear fields read them)
    assert env.unwrapped._gel.contact_pixels == [int((obs["tactile_depth_left"] > 0).sum()), 0]


def test_a_pad_whose_contact_is_gone_at_the_step_s_end_reads_zero(tmp_path):
    """The force is measured after the physics sub-steps, the maps are read on the state after them (after
    ``mj_collision``): a block pressed on the left pad, its force captured, then moved 3 mm off the gel before the
    read (as when it leaves during the last sub-step). No contact is left, so both maps are zero without a ray,
    though the left pad measured a force and still sees the block 1.5 mm beyond its gel."""
    env = ProbeEnv(tmp_path, (0.005, 0.005, 0.005), (0.0, 0.045 - 0.005 + 0.0015, 0.0))
    gel = GelPads(env.model, list(env.pads.values()))
    env.reset(seed=0)
    assert hold(env, -1.0, steps=5)["tactile_depth_left"].max() > 0.1
    mujoco.mj_step(env.model, env.data)
    gel.capture(env.model, env.data)
    assert env.pads["left"].normal_force > 1.0 and env.pads["right"].normal_force == 0.0
    env.data.mocap_pos[1, 1] -= 0.003
    mujoco.mj_kinematics(env.model, env.data)
    mujoco.mj_collision(env.model, env.data)
    assert env.data.ncon == 0
    depth = gel.read(env.model, env.data)
    assert depth.shape == (2, 48, 36) and not depth.any() and gel.contact_pixels == [0, 0]
    env.data.mocap_pos[1, 1] += 0.003  # back: the same read with its contact shows the block
    mujoco.mj_kinematics(env.model, env.data)
    mujoco.mj_collision(env.model, env.data)
    assert gel.read(env.model, env.data)[0].max() > 0.1
    env.close()


@pytest.mark.parametrize("dx, dz", [(0.005, -0.004), (-0.006, 0.005)])
def test_imprint_sits_where_the_object_touches(tmp_path, dx, dz):
    env = ProbeEnv(tmp_path, (0.002, 0.005, 0.002), (dx, 0.045 - 0.005 + 0.0015, dz))
    env.reset(seed=0)
    depth = hold(env, -1.0, steps=5)["tactile_depth_left"]
    rows, cols = np.nonzero(depth)
    w = depth[rows, cols]
    half_x, _, half_z = 1000 * env.model.geom_size[env.pads["left"].geom_id]  # mm: 7.15 across, 9.3 along
    expected_col = (1000 * dx + half_x) / (2 * half_x) * 36 - 0.5
    expected_row = (1000 * dz + half_z) / (2 * half_z) * 48 - 0.5  # row 0 at the fingertip (-z)
    assert np.average(cols, weights=w) == pytest.approx(expected_col, abs=1.0)
    assert np.average(rows, weights=w) == pytest.approx(expected_row, abs=1.0)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, -50.0])
def test_rotated_object_gives_rotated_imprint(tmp_path, angle_deg):
    theta = np.radians(angle_deg)
    # A thin bar along the hand's x, turned about the pad normal (hand y), pressed into the left pad.
    env = ProbeEnv(tmp_path, (0.008, 0.005, 0.0012), (0.0, 0.045 - 0.005 + 0.0015, 0.0), (0.0, theta, 0.0))
    env.reset(seed=0)
    depth = hold(env, -1.0, steps=5)["tactile_depth_left"]
    rows, cols = np.nonzero(depth)
    w = depth[rows, cols]
    pitch_row, pitch_col = env.pads["left"].mm_per_pixel  # non-square pixels: measure in mm
    x = (cols - np.average(cols, weights=w)) * pitch_col
    z = (rows - np.average(rows, weights=w)) * pitch_row
    mu20, mu02, mu11 = np.average(x * x, weights=w), np.average(z * z, weights=w), np.average(x * z, weights=w)
    measured = 0.5 * np.arctan2(2 * mu11, mu20 - mu02)  # principal axis in (col, row) = (x, z)
    # Rotating about +y by theta takes the x axis to (cos theta, 0, -sin theta): angle -theta in (x, z).
    expected = -theta
    diff = (measured - expected + np.pi / 2) % np.pi - np.pi / 2
    assert abs(np.degrees(diff)) < 6.0


def test_shader_background_noise_and_shape_checks():
    shader = GelShader((48, 36), mm_per_pixel=(18.6 / 48, 14.3 / 36), noise_std=0.0)
    flat = shader.render(np.zeros((48, 36), np.float32))
    np.testing.assert_array_equal(flat, no_contact_image((48, 36)))
    np.testing.assert_array_equal(flat, np.clip(np.rint(shader.rest_image), 0, 255).astype(np.uint8))
    assert (flat.astype(int) < np.rint(shader.background) - 40).any()  # the markers are drawn, dark
    bump = np.zeros((48, 36), np.float32)
    bump[20:28, 14:22] = 1.5
    img = shader.render(bump)
    assert np.abs(img.astype(int) - flat).max() > 20  # an imprint is visible
    assert (img[:6, :6] == flat[:6, :6]).all()  # and only near the contact
    noisy = GelShader((48, 36), (18.6 / 48, 14.3 / 36), noise_std=3.0)
    a = noisy.render(bump, np.random.default_rng(0))
    b = noisy.render(bump, np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)
    assert 2.0 < np.std(a.astype(float) - img) < 4.0
    with pytest.raises(ValueError, match="shape"):
        shader.render(np.zeros((16, 16), np.float32))
    with pytest.raises(ValueError, match="shear field"):
        shader.render(bump, None, np.zeros((48, 36), np.float32))
    with pytest.raises(ValueError, match="random generator"):
        noisy.render(bump)


def test_shading_follows_the_documented_model():
    """One pixel of a linear slope, computed by hand from the documented formula."""
    shader = GelShader((9, 9), mm_per_pixel=1.0, noise_std=0.0)
    ramp = np.tile(np.arange(9, dtype=np.float32) * 0.1, (9, 1))  # d grows along x by 0.1 mm per mm
    # height = -d, so dh/dx = -0.1 and n = normalise(0.1, 0, 1).
    n = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
    lights = np.array([[0.0, 1.0, 0.344], [1.0, 0.0, 0.344], [0.0, -1.0, 0.344]])
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)

    def phong(normal):
        ndl = lights @ normal
        r_v = 2 * ndl * normal[2] - lights[:, 2]
        return 155 * (0.6 * np.maximum(ndl, 0) + 0.1 * np.maximum(r_v, 0) ** 5)

    darkening = 22.0 * (1 - np.exp(-0.4 / 0.25)), 27.0 * (1 - np.exp(-0.4 / 0.25)), 32.0 * (1 - np.exp(-0.4 / 0.25))
    darkening = np.array(darkening) + 0.4 * np.array([10.0, 12.0, 14.0])
    marker = 1.0 - float(MARKER_ALPHA) * shader.markers.rest_mask[4, 4]
    expected = (shader.background[4, 4] + phong(n) - phong(np.array([0.0, 0.0, 1.0])) - darkening) * marker
    # Interior of a constant slope: blurring a constant difference changes nothing.
    np.testing.assert_allclose(shader.render(ramp)[4, 4], np.clip(np.rint(expected), 0, 255), atol=1)


@pytest.mark.parametrize("dx", [0.003, -0.003])
def test_both_pads_index_their_images_alike(tmp_path, dx):
    """The image convention (``envs.tactile``): on both pads row 0 is at the fingertip and column j runs along
    the pad's x axis, the same hand axis for both, so a block between the pads, off centre by ``dx`` and
    ``dz``, shows at the same (row, column) on the left and the right image, where the left test above puts
    it (seen from the object, one image is the other's mirror)."""
    dz = -0.003
    env = ProbeEnv(tmp_path, (0.004, 0.015, 0.004), (dx, 0.0, dz))
    env.reset(seed=0)
    obs = hold(env, 0.5, steps=15)
    half_x, _, half_z = 1000 * env.model.geom_size[env.pads["left"].geom_id]  # mm
    expected = ((1000 * dz + half_z) / (2 * half_z) * 48 - 0.5, (1000 * dx + half_x) / (2 * half_x) * 36 - 0.5)
    for side in ("left", "right"):
        depth = obs[f"tactile_depth_{side}"]
        rows, cols = np.nonzero(depth)
        assert 0.1 < depth.max() < 4.0, side  # pressed, not through the gel
        centre = np.average(rows, weights=depth[rows, cols]), np.average(cols, weights=depth[rows, cols])
        np.testing.assert_allclose(centre, expected, atol=1.0, err_msg=side)


HIGH_HAND = HAND + [0.0, 0.0, 0.1]  # far above the table, the other static geom (its top at 0.14 m)
STATIC_XML = f"""
<mujoco model="tactile_static">
  <include file="{ASSETS}/common.xml"/>
  <worldbody>
    <include file="{ASSETS}/gripper.xml"/>
    <geom name="post" type="box" size="0.004 0.015 0.004" pos="{HIGH_HAND[0] + 0.003} {HIGH_HAND[1]} {HIGH_HAND[2] - 0.003}"/>
  </worldbody>
</mujoco>
"""


class StaticPostEnv(SceneEnv):
    """The gripper around a box that is part of the world (no body of its own: a static geom)."""

    settle_steps = 0

    def __init__(self, tmp_path):
        path = tmp_path / "static.xml"
        path.write_text(STATIC_XML)
        self.xml_file = str(path)
        super().__init__(tactile_noise_std=0.0, rgb=False)

    def _reset_task(self):
        self.set_hand_pose(HIGH_HAND, [1, 0, 0, 0], 0.09)


def _pressed_on_the_post(tmp_path):
    env = StaticPostEnv(tmp_path)
    env.reset(seed=0)
    obs = hold(env, 0.5, steps=15)
    half_x, _, half_z = 1000 * env.model.geom_size[env.pads["left"].geom_id]  # mm
    # Where the post (x in [-1, 7] mm, z in [-7, 1] mm of the pad's centre) covers the image, less the
    # edge pixels: rows, cols.
    covered = (slice(round((-7 + half_z) / (2 * half_z) * 48) + 1, round((1 + half_z) / (2 * half_z) * 48) - 1),
               slice(round((-1 + half_x) / (2 * half_x) * 36) + 1, 36))
    return env, obs, covered


def test_a_pad_pressed_on_a_static_geom_feels_it(tmp_path):
    """Geoms welded to the world take another ray path (MuJoCo's static flag): pressed on one, off centre,
    both pads read its imprint where it touches, and an indentation whose force balances the pad's contact
    force."""
    env, obs, covered = _pressed_on_the_post(tmp_path)
    for side, pad in env.pads.items():
        depth = obs[f"tactile_depth_{side}"]
        assert (depth[covered] > 0.1).all() and 0.1 < (depth > 0).mean() < 0.6, side  # the post's patch
        assert not depth[20:, :12].any(), side  # beside the post, nothing
        assert pad.stiffness * depth.sum() * pad.pixel_area == pytest.approx(pad.normal_force, rel=1e-3)


def test_a_static_geom_leaves_no_imprint_where_it_does_not_touch(tmp_path):
    """The static rays also see the table, half a metre below; the fingertip row's rays hit it, beyond their
    cutoff (``GelPadSensor.cast``), and must read as misses: kept, their gap collapsed the perspective and that
    row read the post's depth."""
    env, obs, covered = _pressed_on_the_post(tmp_path)
    for side in env.pads:
        depth = obs[f"tactile_depth_{side}"]
        assert not depth[0].any(), side  # the fingertip row, 2.6 mm from the post


def test_static_geoms_stay_unseen_while_none_touches_a_pad(tmp_path):
    """The rays test the geoms welded to the world only while one touches a pad (``GelPads._cast``). A block pressed
    on the left pad, a free cube resting on the table (a static geom's contact, on no pad), and a post of the world
    2 mm beyond the gel beside the block, in the rays' reach: the left map is the one read without the post."""
    cube = '<body name="cube" pos="0.2 0.2 0.0099"><freejoint/><geom type="box" size="0.01 0.01 0.01"/></body>'
    post = f'<geom name="post" type="box" size="0.005 0.004 0.003" pos="{HAND[0]} {HAND[1] + 0.039} {HAND[2] - 0.009}"/>'
    reads = []
    for extra_body in (cube, cube + post):
        env = ProbeEnv(tmp_path, (0.005, 0.005, 0.005), (0.0, 0.045 - 0.005 + 0.0015, 0.0), extra_body=extra_body)
        env.reset(seed=0)
        reads.append(hold(env, -1.0, steps=5)["tactile_depth_left"])
        table = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, "table")
        assert any(table in pair for pair in env.data.contact.geom[: env.data.ncon].tolist())  # the cube on the table
    assert reads[0].max() > 0.1
    np.testing.assert_array_equal(reads[1], reads[0])


def test_a_geom_beyond_the_rays_cutoff_changes_nothing(tmp_path):
    """A wide plate beyond the right finger, out of the gripper's reach, is big enough that MuJoCo's ray
    cutoff (which drops whole geoms by their bounding sphere) keeps it: the left pad's rays that miss the
    block hit it 85 mm beyond the gel. Both pads must read what they read without it (InsertHDMI's plug
    gave such hits, and a phantom strip along the fingertip row)."""
    plate = (f'<body name="plate" mocap="true" pos="{HAND[0]} {HAND[1] - 0.07} {HAND[2]}">'
             '<geom name="plate" type="box" size="0.08 0.001 0.02"/></body>')
    reads = []
    for extra_body in ("", plate):
        env = ProbeEnv(tmp_path, (0.004, 0.015, 0.004), (0.003, 0.0, -0.003), extra_body=extra_body)
        env.reset(seed=0)
        reads.append(hold(env, 0.5, steps=15))
    for side in ("left", "right"):
        assert reads[0][f"tactile_depth_{side}"].max() > 0.1, side  # pressed
        np.testing.assert_array_equal(reads[1][f"tactile_depth_{side}"], reads[0][f"tactile_depth_{side}"], err_msg=side)



def _ray_gaps(env, pad, geoms):
    """Each ray's gap (mm, along the pad's inward normal from the gel surface) to the nearest of the front faces
    (towards the pad) of the box ``geoms``: the ray, from the sensor camera 11 mm behind the pad's back face through
    its point of the gel surface, intersected with each face's plane in the world; NaN where it hits none."""
    rot, centre = env.data.geom_xmat[pad.geom_id].reshape(3, 3), env.data.geom_xpos[pad.geom_id]
    half, normal = pad.half_size, rot[:, 1] * pad.inward
    (rr, rc), surface = pad.ray_shape, centre + normal * half[1]
    xs = (np.arange(rc) + 0.5) / rc * 2.0 * half[0] - half[0]
    zs = (np.arange(rr) + 0.5) / rr * 2.0 * half[2] - half[2]
    zz, xx = np.meshgrid(zs, xs, indexing="ij")
    local = np.stack([xx, np.full_like(xx, pad.inward * half[1]), zz], axis=-1)  # (rr, rc, 3) on the gel surface
    origin = centre - normal * (half[1] + 0.011)
    dirs = (centre + local @ rot.T) - origin
    gaps = np.full((rr, rc), np.inf)
    for name in geoms:
        g = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, name)
        frame, size = env.data.geom_xmat[g].reshape(3, 3), env.model.geom_size[g]
        face_normal = -frame[:, 1] * pad.inward  # the box's face towards the pad
        face = env.data.geom_xpos[g] + face_normal * size[1]
        hit = origin + dirs * (((face - origin) @ face_normal) / (dirs @ face_normal))[..., None]
        lateral = (hit - env.data.geom_xpos[g]) @ frame  # in the box's frame
        on = (np.abs(lateral[..., 0]) < size[0]) & (np.abs(lateral[..., 2]) < size[2])
        gaps = np.where(on, np.minimum(gaps, 1000.0 * (hit - surface) @ normal), gaps)
    return np.where(np.isinf(gaps), np.nan, gaps)


def _bilinear(grid, rows, cols):
    """``grid`` (rr, rc) at fractional ray-grid positions (clamped to the grid), as the kernel interpolates."""
    rr, rc = grid.shape
    rows, cols = np.clip(rows, 0, rr - 1), np.clip(cols, 0, rc - 1)
    r0, c0 = np.minimum(rows.astype(int), rr - 2), np.minimum(cols.astype(int), rc - 2)
    fr, fc = rows - r0, cols - c0
    top = grid[r0, c0] * (1 - fc) + grid[r0, c0 + 1] * fc
    bottom = grid[r0 + 1, c0] * (1 - fc) + grid[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


# Pressed into the left pad (its gel surface at y = 45 mm from the hand's centre), with the geoms whose front faces
# the rays see and the rows (mm along the pad) of the pixels checked: a rigid step, a face and, 1 mm
# behind it, a second face beyond an edge 5 mm off the pad's centre; and a pressing plate (gap 1.5 mm) with,
# in front of it, a non-colliding face 9 mm behind the gel's surface (past the perspective's floor at D / 2 =
# 7.5 mm: its pixels read the rays at twice their offset, not 1 / (1 - 9 / 15) = 2.5 times) whose edge, 3 mm
# off the pad's centre, the floor's scale images at 3.75 mm.
PRESSED = {
    "step": ('<body name="pressed" mocap="true" pos="0 0.047 0.15">'
             '<geom name="deep" type="box" size="0.005 0.005 0.005"/>'
             '<geom name="shallow" type="box" size="0.005 0.005 0.002" pos="0 -0.001 0.007"/></body>', ("deep", "shallow"),
             -3.0, 8.0),
    "past_the_floor": ('<body name="pressed" mocap="true" pos="0 0.047 0.15">'
                       '<geom name="plate" type="box" size="0.012 0.005 0.012"/>'
                       '<geom name="far" type="box" size="0.02 0.00175 0.0115" pos="0 0.01075 -0.0085" contype="0"'
                       ' conaffinity="0"/></body>', ("plate", "far"),
                       -2.0, 6.0),
}


@pytest.mark.parametrize("scene", list(PRESSED))
def test_the_depth_is_the_offset_less_the_gaps_seen_through_the_camera_s_perspective(tmp_path, scene):
    """A rigid step pressed into the left pad: the map is ``clip(s - g, 0, h)`` with one offset ``s`` (the
    Winkler law) at every pixel of the object's faces and of their edges. The gaps ``g`` are computed here,
    independently: each ray's hit on the faces' planes (the sensor camera ``D`` = 15 mm behind the gel surface),
    the hits' perspective undone by one fixed-point step (a pixel reads the ray grid at ``centre + offset /
    (1 + max(g, -D / 2) / D)``, ``g`` the gap of the rays at its own position, the gaps floored at -D / 2),
    bilinearly between rays. A gap scale off by 0.1 % shifts the step's faces apart by 1 um, and the pixels read
    between a ray of each face by more. A face 9 mm behind the surface (``past_the_floor``) is read at the
    floor's scale: a floor at -1.5 D would move its edge's image 0.75 mm (two rows) inwards."""
    body, geoms, low, high = PRESSED[scene]
    env = ProbeEnv(tmp_path, (0.003, 0.003, 0.003), (0.0, 0.0, -0.2), extra_body=body)  # the probe far below
    env.reset(seed=0)
    depth = hold(env, -1.0, steps=5)["tactile_depth_left"]
    pad = env.pads["left"]
    gaps = _ray_gaps(env, pad, geoms)
    (rr, rc), (rows, cols) = pad.ray_shape, depth.shape
    region = (np.abs(pad.pixel_x) < 3.0) & (pad.pixel_z > low) & (pad.pixel_z < high)  # the faces and their edges
    own_r, own_c = (grid[region] for grid in np.meshgrid((np.arange(rows) + 0.5) * (rr / rows) - 0.5,
                                                         (np.arange(cols) + 0.5) * (rc / cols) - 0.5, indexing="ij"))
    scale = _bilinear(1.0 / (1.0 + np.maximum(gaps, -7.5) / 15.0), own_r, own_c)
    assert np.isfinite(scale).all()  # the pixels' own rays all hit the object
    cr, cc = (rr - 1) / 2.0, (rc - 1) / 2.0
    gap = _bilinear(gaps, cr + (own_r - cr) * scale, cc + (own_c - cc) * scale)
    d, h = depth[region], pad.thickness * 1000.0
    loaded = (d > 0) & (d < h)
    offset = np.median(d[loaded] + gap[loaded])
    np.testing.assert_allclose(d, np.clip(offset - gap, 0.0, h), atol=2e-5)
    if scene == "step":
        assert d.min() > 0.05 and np.ptp(gap) > 0.9  # both faces pressed, 1 mm apart
    else:  # the far face's own rays past the floor; its image pressed, the plate's beyond its edge not
        assert (_bilinear(gaps, own_r, own_c) < -8.5).any() and (d > 0.5).any() and (d == 0).any()
