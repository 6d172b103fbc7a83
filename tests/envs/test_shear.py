"""The shear field and its markers: a slide shows, a press does not, a release resets (envs.shear)."""

import mujoco
import numpy as np
import pytest

from envs.base import ASSETS
from envs.rotations import rotvec_to_quat
from envs.shear import STICK_MM

from tests.envs.scene_env import SceneEnv
from tests.envs.test_tactile import ProbeEnv as BlockEnv
from tests.envs.test_tactile import StaticPostEnv, hold

PROBE_XML = f"""
<mujoco model="shear_probe">
  <include file="{ASSETS}/common.xml"/>
  <worldbody>
    <include file="{ASSETS}/gripper.xml"/>
    <body name="probe" mocap="true" pos="0 0 0.5">
      <geom name="probe" GEOM rgba="0.9 0.9 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
"""
HAND = np.array([0.0, 0.0, 0.15])
SURFACE_Y = 0.045  # the open left pad's gel surface, m from the hand's centre along y
SPHERE = 'type="sphere" size="0.006"'
FLAT = 'type="box" size="0.005 0.005 0.005"'  # a 10 x 10 mm face
BOX = 'type="box" size="0.004 0.005 0.004"'


class ProbeEnv(SceneEnv):
    """The open gripper and a kinematic (mocap) probe pressed into the left pad; ``first``: the probe's body
    comes first in the model (body 1, before the hand's mocap target)."""

    settle_steps = 0

    def __init__(self, tmp_path, geom=SPHERE, first=False, **cfg):
        path = tmp_path / "shear_probe.xml"
        xml = PROBE_XML.replace("GEOM", geom)
        if first:
            probe = xml[xml.index("    <body name=\"probe\""):xml.index("  </worldbody>")]
            xml = xml.replace(probe, "").replace("<mujoco model=\"shear_probe\">", f"<mujoco model=\"shear_probe\">\n  <worldbody>\n{probe}  </worldbody>")
        path.write_text(xml)
        self.xml_file = str(path)
        self.half_y = float(geom.split('size="')[1].split('"')[0].split()[-1 if "box" in geom else 0])
        super().__init__(**{"tactile_noise_std": 0.0, "rgb": False, **cfg})
        self.probe = self._id(mujoco.mjtObj.mjOBJ_BODY, "probe")
        self.mocap = self.model.body_mocapid[self.probe]
        self.start = np.zeros(3)  # m, where the next reset puts the probe, from 2 mm off the gel's centre

    def _reset_task(self):
        self.set_hand_pose(HAND, [1, 0, 0, 0], 0.09)
        self.data.mocap_pos[self.mocap] = HAND + [0.0, SURFACE_Y - self.half_y - 0.002, 0.0] + self.start

    def move(self, dx=0.0, dy=0.0, dz=0.0, steps=1, rotvec=None):
        """Move the probe by (dx, dy, dz) m in the hand frame (= world) over ``steps`` control steps."""
        obs = None
        for i in range(steps):
            self.data.mocap_pos[self.mocap] += np.array([dx, dy, dz]) / steps
            if rotvec is not None:
                self.data.mocap_quat[self.mocap] = rotvec_to_quat(np.asarray(rotvec) * (i + 1) / steps)
            obs, *_ = self.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
        return obs

    def relative(self):
        """The probe's position relative to the left pad (m, pad frame = world here)."""
        return self.data.mocap_pos[self.mocap] - self.data.geom_xpos[self.pads["left"].geom_id]


def pressed(tmp_path, geom=SPHERE, depth=0.0015, **cfg):
    """The probe pressed ``depth`` m into the left gel (MuJoCo's penetration), held 5 steps."""
    env = ProbeEnv(tmp_path, geom, **cfg)
    env.reset(seed=0)
    env.move(dy=0.002 + depth, steps=5)
    obs = env.move(steps=5)
    return env, obs


def test_a_pure_normal_press_gives_about_zero_shear(tmp_path):
    env, obs = pressed(tmp_path)
    assert obs["tactile_depth_left"].max() > 0.3
    for _ in range(3):  # press 1 mm deeper, then back
        obs = env.move(dy=0.001, steps=3)
        assert np.abs(obs["tactile_shear_left"]).max() < 0.02
    obs = env.move(dy=-0.0015, steps=3)
    assert obs["tactile_depth_left"].max() > 0.1
    assert np.abs(obs["tactile_shear_left"]).max() < 0.02
    assert not obs["tactile_shear_right"].any()


@pytest.mark.parametrize("axis, slide", [(2, 0.001), (2, -0.0008), (0, 0.0012)])
def test_a_tangential_slide_moves_the_markers_in_the_contact_by_the_slide(tmp_path, axis, slide):
    env, obs = pressed(tmp_path, FLAT)  # a contact wide enough to hold several markers
    start = env.relative()
    delta = np.zeros(3)
    delta[axis] = slide
    obs = env.move(*delta, steps=4)
    moved = 1000.0 * (env.relative() - start)  # mm: the probe's slide relative to the pad
    assert abs(moved[axis]) == pytest.approx(1000.0 * abs(slide), rel=0.15)  # the hand barely yields
    depth, shear = obs["tactile_depth_left"], obs["tactile_shear_left"]
    inside = depth > 0.05
    component = 0 if axis == 0 else 1  # [..., 0] along pad x (cols), [..., 1] along pad z (rows)
    np.testing.assert_allclose(shear[inside][:, component], moved[axis], atol=0.05)
    np.testing.assert_allclose(shear[inside][:, 1 - component], 0.0, atol=0.05)
    # The drawn markers inside the contact moved by the slide: the centroid of each dot's mask.
    markers = env._shader.markers
    mask = markers.mask(shear)
    pitch = env.pads["left"].mm_per_pixel  # (rows, cols) mm per pixel
    shift_px = np.array([moved[2] / pitch[0], moved[0] / pitch[1]])  # (rows, cols)
    rr, cc = np.mgrid[0:48, 0:36]
    measured = []
    for r, c in markers.rest:
        r1, c1 = r + shift_px[0], c + shift_px[1]  # look around where the dot should be now
        window = (np.abs(rr - r1) <= 2.5) & (np.abs(cc - c1) <= 2.5)
        if not inside[window].all() or not inside[int(round(r)), int(round(c))]:
            continue  # only dots well inside the contact (the field decays at its rim)
        w = mask * window
        measured.append([(w * rr).sum() / w.sum() - r, (w * cc).sum() / w.sum() - c])
    assert len(measured) >= 2
    np.testing.assert_allclose(np.array(measured) * pitch, np.broadcast_to(moved[[2, 0]], (len(measured), 2)), atol=0.08)
    np.testing.assert_array_equal(obs["tactile_left"], env._shader.render(depth, None, shear))


def test_the_right_pad_alone_shows_its_slide(tmp_path):
    """The flat probe on the right pad, the left pad touching nothing: the right field moves by the slide (a pad
    without contact leaves only its own field at zero)."""
    env = ProbeEnv(tmp_path, FLAT)
    env.reset(seed=0)
    env.data.mocap_pos[env.mocap] = HAND - [0.0, SURFACE_Y - env.half_y - 0.002, 0.0]  # 2 mm off the right gel
    env.move(dy=-0.0035, steps=5)
    env.move(steps=5)
    start = env.data.mocap_pos[env.mocap] - env.data.geom_xpos[env.pads["right"].geom_id]
    obs = env.move(dz=0.001, steps=4)
    moved = 1000.0 * (env.data.mocap_pos[env.mocap] - env.data.geom_xpos[env.pads["right"].geom_id] - start)[2]  # mm
    inside = obs["tactile_depth_right"] > 0.05
    assert inside.sum() > 10 and not obs["tactile_depth_left"].any() and not obs["tactile_shear_left"].any()
    assert moved == pytest.approx(1.0, rel=0.15)
    np.testing.assert_allclose(obs["tactile_shear_right"][inside][:, 1], moved, atol=0.05)


def test_the_field_decays_outside_the_contact(tmp_path):
    env = ProbeEnv(tmp_path)
    env.reset(seed=0)
    env.data.mocap_pos[env.mocap, 2] -= 0.004  # 4 mm towards the fingertip: the contact ends near the pad's middle
    env.move(dy=0.0035, steps=5)
    env.move(steps=5)
    obs = env.move(dz=0.001, steps=4)
    depth, shear = obs["tactile_depth_left"], obs["tactile_shear_left"]
    rows = np.nonzero(depth.any(axis=1))[0]
    inside = shear[depth > 0][:, 1].mean()
    near = shear[rows.max() + 3, 18, 1]  # ~1.2 mm beyond the contact's edge, towards the palm
    far = shear[47, 18, 1]
    assert inside > near > far > 0
    assert near / inside == pytest.approx(np.exp(-1.2 / 2.0), abs=0.15)
    # Down the contact's middle column to the pad's edge (over 20 pixels, 8 mm): exp(-dist / 2 mm), the pixel distance
    # in mm at the pads' mean pitch, all the way out (the table reaches 12 decay lengths).
    edge, pitch = rows.max(), float(np.mean(env.pads["left"].mm_per_pixel))
    beyond = np.arange(edge + 1, 48)
    assert len(beyond) > 20, edge
    np.testing.assert_allclose(shear[beyond, 18, 1], shear[edge, 18, 1] * np.exp(-(beyond - edge) * pitch / 2.0),
                               rtol=1e-3)


@pytest.mark.parametrize("first", [False, True])
def test_a_release_resets_the_field_and_a_new_contact_starts_from_zero(tmp_path, first):
    """``first``: the probe is body 1 (no body id stands for "no partner": the first press, the press after the release
    and a reset with the probe pressed in each anchor afresh)."""
    env, obs = pressed(tmp_path, first=first)
    assert (env.probe == 1) == first and env.pads["left"].partner_body == env.probe
    assert np.abs(obs["tactile_shear_left"]).max() < 0.02  # the first press anchored: no displacement
    obs = env.move(dz=0.001, steps=4)
    assert obs["tactile_shear_left"][..., 1].max() > 0.8
    obs = env.move(dy=-0.006, steps=3)  # lift off
    assert not obs["tactile_depth_left"].any() and not obs["tactile_shear_left"].any()
    np.testing.assert_array_equal(obs["tactile_left"], env._shader.render(np.zeros((48, 36), np.float32)))
    obs = env.move(dy=0.006, steps=5)  # press again, where it was released
    assert obs["tactile_depth_left"].max() > 0.3
    assert np.abs(obs["tactile_shear_left"]).max() < 0.02
    env.start = np.array([0.0, 0.0035, 0.002])  # a reset with the probe pressed in, 2 mm off the centre: anchored there
    obs, _ = env.reset(seed=0)
    assert obs["tactile_depth_left"].max() > 0.3 and not obs["tactile_shear_left"].any()
    obs = env.move(steps=2)
    assert np.abs(obs["tactile_shear_left"]).max() < 0.02


def test_a_twist_about_the_pad_normal_rotates_the_field(tmp_path):
    env, obs = pressed(tmp_path, BOX)
    angle = np.radians(8.0)
    obs = env.move(rotvec=(0.0, angle, 0.0), steps=4)  # about +y, the left pad's outward normal
    depth, shear = obs["tactile_depth_left"], obs["tactile_shear_left"]
    pad = env.pads["left"]
    inside = depth > 0
    assert inside.sum() > 200  # the 8 x 8 mm face
    x, z = pad.pixel_x[inside], pad.pixel_z[inside]  # mm from the pad centre (the twist's axis)
    # A rotation by +angle about +y moves (x, z) by angle * (z, -x).
    np.testing.assert_allclose(shear[inside][:, 0], angle * z, atol=0.06)
    np.testing.assert_allclose(shear[inside][:, 1], -angle * x, atol=0.06)


def test_a_slide_beyond_the_stick_limit_slips(tmp_path):
    env, obs = pressed(tmp_path)
    peaks = []
    for _ in range(4):
        obs = env.move(dz=0.001, steps=2)
        inside = obs["tactile_depth_left"] > 0
        peaks.append(np.abs(obs["tactile_shear_left"][inside]).max())
    assert peaks[0] == pytest.approx(1.0, abs=0.1)
    assert all(p <= STICK_MM + 1e-6 for p in peaks) and peaks[-1] == pytest.approx(STICK_MM, abs=0.05)
    obs = env.move(dz=-0.0005, steps=2)  # back a little: the gel relaxes from the limit
    inside = obs["tactile_depth_left"] > 0
    assert obs["tactile_shear_left"][inside][:, 1].mean() == pytest.approx(STICK_MM - 0.5, abs=0.1)


def _rotation(pad, obs) -> tuple[float, float]:
    """The left field's rotation about the pad centre (rad, least squares of u = theta (z, -x) over the contact) and
    its largest displacement (mm)."""
    inside = obs["tactile_depth_left"] > 0
    x, z, u = pad.pixel_x[inside], pad.pixel_z[inside], obs["tactile_shear_left"][inside]
    return float((u[:, 0] @ z - u[:, 1] @ x) / (z @ z + x @ x)), float(np.hypot(u[:, 0], u[:, 1]).max())


def test_a_twist_beyond_the_stick_limit_slips_and_the_anchor_turns_with_it(tmp_path):
    """Twisted 25 degrees, the 8 x 8 mm face's corners would move 2.5 mm: the field peaks at the limit, a rotation
    of about the limit over the contact's radius; twisted back 5 degrees, the rotation is 5 degrees less (the
    anchor turned with the slip, about the pad normal)."""
    env, obs = pressed(tmp_path, BOX)
    pad = env.pads["left"]
    obs = env.move(rotvec=(0.0, np.radians(25.0), 0.0), steps=5)
    held, peak = _rotation(pad, obs)
    inside = obs["tactile_depth_left"] > 0
    assert peak == pytest.approx(STICK_MM, abs=1e-3)
    assert held == pytest.approx(STICK_MM / np.hypot(pad.pixel_x[inside], pad.pixel_z[inside]).max(), abs=0.01)
    obs = env.move(rotvec=(0.0, np.radians(20.0), 0.0), steps=1)  # back by 5 degrees
    back, peak = _rotation(pad, obs)
    assert back == pytest.approx(held - np.radians(5.0), abs=0.01) and peak < STICK_MM - 0.3


def test_pads_sliding_on_a_static_geom_show_the_slide(tmp_path):
    """The pads squeezed on a post that is part of the world (body 0, their partner), then the hand raised by half a
    millimetre: on both pads the markers inside the contact move by the pads' slide along the post, towards the
    fingertips (the post's motion relative to the pads)."""
    env = StaticPostEnv(tmp_path)
    env.reset(seed=0)
    hold(env, 0.5, steps=15)
    pads = [env.pads[side].geom_id for side in ("left", "right")]
    start = env.data.geom_xpos[pads, 2].copy()
    for _ in range(4):
        obs, *_ = env.step(np.array([0, 0, 0.02, 0, 0, 0, 0.5], np.float32))
    moved = 1000.0 * (env.data.geom_xpos[pads, 2] - start)  # mm, each pad's slide up the post
    for side, slide in zip(("left", "right"), moved):
        inside = obs[f"tactile_depth_{side}"] > 0
        assert env.pads[side].partner_body == 0 and inside.sum() > 100 and slide == pytest.approx(0.45, abs=0.05)
        np.testing.assert_allclose(obs[f"tactile_shear_{side}"][inside], np.broadcast_to([0.0, -slide], (inside.sum(), 2)),
                                   atol=0.01, err_msg=side)


@pytest.mark.parametrize("axis", [0, 2])
def test_a_tilt_moves_the_markers_by_the_rigid_motion_of_the_gel_surface(tmp_path, axis):
    """The sphere pressed in, then turned 0.15 rad about its centre, about the pad's x or z axis (a tilt: its imprint
    stays, its surface rolls on the gel): inside the contact the field is ``u = p - p0``, ``p0 = c0 + R0 R^T (p - c)``
    for the pixels' points ``p`` on the gel surface (y: the pad's half thickness towards the object), computed here
    from the sphere's poses in the pad frame at the onset (``R0``, ``c0``: the first step with an imprint) and now."""
    env = ProbeEnv(tmp_path)
    env.reset(seed=0)
    pad = env.pads["left"]

    def pose():  # the sphere's rotation and position (mm) in the pad frame
        rot = env.data.geom_xmat[pad.geom_id].reshape(3, 3)
        return rot.T @ env.data.xmat[env.probe].reshape(3, 3), 1000.0 * rot.T @ (env.data.xpos[env.probe] - env.data.geom_xpos[pad.geom_id])

    onset = None
    for _ in range(5):
        obs = env.move(dy=0.0007)
        onset = onset or (pose() if obs["tactile_depth_left"].any() else None)
    rotvec = np.zeros(3)
    rotvec[axis] = 0.15
    obs = env.move(rotvec=rotvec, steps=3)
    (r0, c0), (rot, c) = onset, pose()
    inside = obs["tactile_depth_left"] > 0
    p = np.stack([pad.pixel_x[inside], np.full(inside.sum(), 1000.0 * pad.inward * pad.half_size[1]), pad.pixel_z[inside]], -1)
    u = p - (c0 + (p - c) @ (r0 @ rot.T).T)
    shear = obs["tactile_shear_left"][inside]
    assert inside.sum() > 100 and 0.7 < np.abs(shear).max() < STICK_MM  # rolled about 4.5 mm above the gel, held
    np.testing.assert_allclose(shear, u[:, [0, 2]], atol=1e-5)


def test_pads_touched_on_the_same_step_both_anchor_there(tmp_path):
    """The gripper closes on a 30 mm block that slides 0.1 mm a step towards the palm: both pads touch it on the
    same step, and each field is the block's slide relative to that pad since that step."""
    env = BlockEnv(tmp_path, (0.005, 0.015, 0.005), (0.0, 0.0, 0.0))
    env.reset(seed=0)
    probe = env.model.body_mocapid[mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "probe")]
    sides, onset = ("left", "right"), {}
    for step in range(6):
        env.data.mocap_pos[probe, 2] += 0.0001
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, 0.5], np.float32))
        for side in sides:
            if side not in onset and obs[f"tactile_depth_{side}"].any():
                onset[side] = step, env.data.mocap_pos[probe, 2] - env.data.geom_xpos[env.pads[side].geom_id, 2]
    assert onset["left"][0] == onset["right"][0]
    for side in sides:
        moved = 1000.0 * (env.data.mocap_pos[probe, 2] - env.data.geom_xpos[env.pads[side].geom_id, 2] - onset[side][1])
        inside = obs[f"tactile_depth_{side}"] > 0
        assert inside.sum() > 100 and moved > 0.4
        np.testing.assert_allclose(obs[f"tactile_shear_{side}"][inside], np.broadcast_to([0.0, moved], (inside.sum(), 2)),
                                   atol=0.01, err_msg=side)


def test_a_contact_gone_at_the_step_s_end_releases_the_field(tmp_path):
    """The flat probe slid 1 mm on the left pad, its force captured after a physics step, then moved off the gel
    before the read (``mj_collision`` finds no contact; the pad's partner is still the probe): the field is zero,
    and once the probe is back, its contact starts afresh from zero."""
    env, obs = pressed(tmp_path, FLAT)
    obs = env.move(dz=0.001, steps=4)
    assert obs["tactile_shear_left"][..., 1].max() > 0.8
    gel, fields = env._gel, env._shear
    mujoco.mj_step(env.model, env.data)
    gel.capture(env.model, env.data)
    for off in (-0.004, 0.004):  # off the gel, then back
        env.data.mocap_pos[env.mocap, 1] += off
        mujoco.mj_kinematics(env.model, env.data)
        mujoco.mj_collision(env.model, env.data)
        depth = gel.read(env.model, env.data)
        assert env.pads["left"].partner_body == env.probe and (depth[0].max() > 0.1) == (off > 0)
        assert not fields.update(env.data, depth, gel.contact_pixels).any()
