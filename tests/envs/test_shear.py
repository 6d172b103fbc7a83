"""The shear field and its markers: a slide shows, a press does not, a release resets (envs.shear)."""

import numpy as np
import pytest

from envs.base import ASSETS
from envs.rotations import rotvec_to_quat
from envs.shear import STICK_MM

from tests.envs.scene_env import SceneEnv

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
    """The open gripper and a kinematic (mocap) probe pressed into the left pad."""

    settle_steps = 0

    def __init__(self, tmp_path, geom=SPHERE, **cfg):
        path = tmp_path / "shear_probe.xml"
        path.write_text(PROBE_XML.replace("GEOM", geom))
        self.xml_file = str(path)
        self.half_y = float(geom.split('size="')[1].split('"')[0].split()[-1 if "box" in geom else 0])
        super().__init__(**{"tactile_noise_std": 0.0, "rgb": False, **cfg})

    def _reset_task(self):
        self.set_hand_pose(HAND, [1, 0, 0, 0], 0.09)
        self.data.mocap_pos[1] = HAND + [0.0, SURFACE_Y - self.half_y - 0.002, 0.0]  # 2 mm off the gel

    def move(self, dx=0.0, dy=0.0, dz=0.0, steps=1, rotvec=None):
        """Move the probe by (dx, dy, dz) m in the hand frame (= world) over ``steps`` control steps."""
        obs = None
        for i in range(steps):
            self.data.mocap_pos[1] += np.array([dx, dy, dz]) / steps
            if rotvec is not None:
                self.data.mocap_quat[1] = rotvec_to_quat(np.asarray(rotvec) * (i + 1) / steps)
            obs, *_ = self.step(np.array([0, 0, 0, 0, 0, 0, -1], np.float32))
        return obs

    def relative(self):
        """The probe's position relative to the left pad (m, pad frame = world here)."""
        return self.data.mocap_pos[1] - self.data.geom_xpos[self.pads["left"].geom_id]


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
    env.data.mocap_pos[1] = HAND - [0.0, SURFACE_Y - env.half_y - 0.002, 0.0]  # 2 mm off the right gel
    env.move(dy=-0.0035, steps=5)
    env.move(steps=5)
    start = env.data.mocap_pos[1] - env.data.geom_xpos[env.pads["right"].geom_id]
    obs = env.move(dz=0.001, steps=4)
    moved = 1000.0 * (env.data.mocap_pos[1] - env.data.geom_xpos[env.pads["right"].geom_id] - start)[2]  # mm
    inside = obs["tactile_depth_right"] > 0.05
    assert inside.sum() > 10 and not obs["tactile_depth_left"].any() and not obs["tactile_shear_left"].any()
    assert moved == pytest.approx(1.0, rel=0.15)
    np.testing.assert_allclose(obs["tactile_shear_right"][inside][:, 1], moved, atol=0.05)


def test_the_field_decays_outside_the_contact(tmp_path):
    env, obs = pressed(tmp_path)
    obs = env.move(dz=0.001, steps=4)
    depth, shear = obs["tactile_depth_left"], obs["tactile_shear_left"]
    rows = np.nonzero(depth.any(axis=1))[0]
    inside = shear[depth > 0][:, 1].mean()
    near = shear[rows.max() + 3, 18, 1]  # ~1.2 mm beyond the contact's edge, towards the palm
    far = shear[47, 18, 1]
    assert inside > near > far > 0
    assert near / inside == pytest.approx(np.exp(-1.2 / 2.0), abs=0.15)
    # Down the contact's middle column to the pad's edge (5.5 mm): exp(-dist / 2 mm), the pixel distance in mm at
    # the pads' mean pitch, all the way out (the table reaches 12 decay lengths).
    edge, pitch = rows.max(), float(np.mean(env.pads["left"].mm_per_pixel))
    beyond = np.arange(edge + 1, 48)
    np.testing.assert_allclose(shear[beyond, 18, 1], shear[edge, 18, 1] * np.exp(-(beyond - edge) * pitch / 2.0),
                               rtol=1e-3)


def test_a_release_resets_the_field_and_a_new_contact_starts_from_zero(tmp_path):
    env, obs = pressed(tmp_path)
    obs = env.move(dz=0.001, steps=4)
    assert obs["tactile_shear_left"][..., 1].max() > 0.8
    obs = env.move(dy=-0.006, steps=3)  # lift off
    assert not obs["tactile_depth_left"].any() and not obs["tactile_shear_left"].any()
    np.testing.assert_array_equal(obs["tactile_left"], env._shader.render(np.zeros((48, 36), np.float32)))
    obs = env.move(dy=0.006, steps=5)  # press again, where it was released
    assert obs["tactile_depth_left"].max() > 0.3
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
