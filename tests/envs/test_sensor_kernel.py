"""The C sensor kernel (``envs._sensor``) against small independent NumPy/OpenCV computations."""

import cv2
import mujoco
import numpy as np
import pytest

from envs import _sensor
from envs.gel_shading import BLUR_MM, MARKER_ALPHA, TINT_CONTACT, TINT_DEPTH_MM, TINT_PER_MM, GelShader
from envs.tactile import winkler_depth


def water_level(gap: np.ndarray, volume: float, thickness: float) -> float:
    """The Winkler offset by bisection on sum(clip(s - g, 0, inf)) = volume, capped at min(g) + h."""
    lo, hi = float(gap.min()), float(gap.min()) + volume + 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.maximum(mid - gap.astype(np.float64), 0.0).sum() < volume else (lo, mid)
    return min(lo, float(gap.min()) + thickness)


@pytest.mark.parametrize("volume", [0.5, 40.0, 5000.0])
def test_winkler_matches_a_bisection(volume):
    rng = np.random.default_rng(1)
    gap = rng.normal(1.0, 0.8, (24, 18)).astype(np.float32)
    gap[:, :6] = 1000.0  # misses
    depth = winkler_depth(gap, volume, 1.0, 1.0, 4.0)  # stiffness 1, pixel area 1: volume in mm
    expected = np.clip(water_level(gap, volume, 4.0) - gap, 0.0, 4.0)
    np.testing.assert_allclose(depth, expected, atol=2e-5)
    if expected.max() < 4.0:  # not bottomed out: the force balance holds
        assert depth.sum() == pytest.approx(volume, rel=1e-5)


def test_chamfer_distance_is_opencvs():
    """The shear's decay reads the distance to the contact: the same bins as cv2.distanceTransform."""
    rows, cols = 48, 36
    yy, xx = np.mgrid[:rows, :cols]
    depth = np.zeros((2, rows, cols), np.float32)
    depth[0][(yy - 10) ** 2 + (xx - 30) ** 2 < 30] = 1.0
    depth[1][(yy > 30) & (xx < 12)] = 0.5
    coeffs = np.zeros((3, 4), np.float32)
    coeffs[2] = 1.0  # a field of 1 everywhere, times its weight
    weights = np.arange(4096, dtype=np.float32)  # the weight is its bin
    zero = np.zeros(rows * cols, np.float32)
    out = np.empty((2, rows, cols, 2), np.float32)
    _sensor.shear_field(depth, coeffs, np.ones(2, np.float32), zero, zero, weights, 2, 16, 1e9, rows, cols, out)
    for p in range(2):
        dist = cv2.distanceTransform((depth[p] == 0).astype(np.uint8), cv2.DIST_L2, 5)
        np.testing.assert_array_equal(out[p, ..., 0], (dist * np.float32(16)).astype(np.intp))


def test_decay_weights_follow_the_contact_and_the_table_from_call_to_call():
    """The kernel reuses a pad's decay weights while its contact mask and weight table stay the same:
    other depths on the same mask, a new mask, the old one back, the pads swapped and another table
    each read their own weights."""
    rows, cols = 48, 36
    yy, xx = np.mgrid[:rows, :cols]
    disc = ((yy - 10) ** 2 + (xx - 30) ** 2 < 30).astype(np.float32)
    band = ((yy > 30) & (xx < 12)).astype(np.float32)
    coeffs = np.zeros((3, 4), np.float32)
    coeffs[2] = 1.0
    bins = np.arange(4096, dtype=np.float32)  # the weight is its bin (times the scale)
    zero = np.zeros(rows * cols, np.float32)
    calls = [(disc, band, 1), (2.0 * disc, band, 1), (band, disc, 1), (disc, 0.5 * band, 1), (band, disc, 1), (band, disc, 3)]
    for first, second, scale in calls:
        depth = np.stack([first, second])
        out = np.empty((2, rows, cols, 2), np.float32)
        _sensor.shear_field(depth, coeffs, np.ones(2, np.float32), zero, zero, scale * bins, 2, 16, 1e9, rows, cols, out)
        for p in range(2):
            dist = cv2.distanceTransform((depth[p] == 0).astype(np.uint8), cv2.DIST_L2, 5)
            np.testing.assert_array_equal(out[p, ..., 0], scale * (dist * np.float32(16)).astype(np.intp))


def test_ray_frame_is_mujocos_products():
    """The rays' world frame is bit for bit what mju_mulMatVec and mju_mulMatMatT compute (signed
    zeros included: a sum of zeros is +0 there)."""
    rng = np.random.default_rng(2)
    dirs = rng.standard_normal((414, 3))
    dirs[:4] = [[0.0, 0.0, -1.0], [-0.0, 0.0, -0.0], [1.0, -0.0, 0.0], [0.0, 1.0, -0.0]]
    signs = np.array([[1.0, -1.0, 1.0], [1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]])  # three -0 terms for dirs[1]
    for rot in [rng.standard_normal((3, 3)), np.eye(3), signs]:
        pos, local = rng.standard_normal(3), np.array([0.0, -0.0, -0.013])
        origin, vec = np.empty(3), np.empty((414, 3))
        _sensor.ray_frame(rot.reshape(-1), pos, local, dirs, origin, vec)
        expected_origin, expected_vec = np.empty(3), np.empty((414, 3))
        mujoco.mju_mulMatVec(expected_origin, rot, local)
        mujoco.mju_mulMatMatT(expected_vec, dirs, rot)
        assert (origin.tobytes(), vec.tobytes()) == ((expected_origin + pos).tobytes(), expected_vec.tobytes())


SHAPE, PITCH = (48, 36), (18.6 / 48, 14.3 / 36)
_YY, _XX = np.mgrid[: SHAPE[0], : SHAPE[1]].astype(np.float32)


def expected_image(shader: GelShader, depth: np.ndarray, shear: np.ndarray) -> np.ndarray:
    """The module docstring's formula in float64 NumPy/OpenCV, (h, w, 3) before rounding."""
    # the slopes (mm per mm): central differences of the blurred indentation, the map's borders
    # replicated (so the blur and the differences near a border read the replicated map)
    sigma = [BLUR_MM / p for p in PITCH]
    size = [2 * int(np.ceil(2 * s)) + 1 for s in sigma]  # the shader's taps
    m = max(size) // 2 + 1
    blur = cv2.sepFilter2D(np.pad(depth.astype(np.float64), m, mode="edge"), -1, cv2.getGaussianKernel(size[1], sigma[1]),
                           cv2.getGaussianKernel(size[0], sigma[0]), borderType=cv2.BORDER_REPLICATE)
    h, w = depth.shape
    dx = (blur[m : m + h, m + 1 : m + w + 1] - blur[m : m + h, m - 1 : m + w - 1]) / (2 * PITCH[1])
    dy = (blur[m + 1 : m + h + 1, m : m + w] - blur[m - 1 : m + h - 1, m : m + w]) / (2 * PITCH[0])
    normal = np.stack([dx, dy, np.ones_like(dx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    lights = np.array([[0.0, 1.0, 0.344], [1.0, 0.0, 0.344], [0.0, -1.0, 0.344]])
    lights /= np.linalg.norm(lights, axis=1, keepdims=True)

    def phong(n):
        ndl = n @ lights.T
        r_v = 2 * ndl * n[..., 2:] - lights[:, 2]
        return 155 * (0.6 * np.maximum(ndl, 0) + 0.1 * np.maximum(r_v, 0) ** 5)

    d = depth[..., None].astype(np.float64)
    tint = TINT_CONTACT * (1 - np.exp(-d / TINT_DEPTH_MM)) + TINT_PER_MM * d
    # markers at x - u(x), bilinear, 0 outside the image
    mx = (_XX - shear[..., 0] / PITCH[1]).astype(np.float32)
    my = (_YY - shear[..., 1] / PITCH[0]).astype(np.float32)
    mask = cv2.remap(shader.markers.rest_mask, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    np.testing.assert_allclose(shader.markers.mask(shear), mask, atol=1e-4)
    return (shader.background + phong(normal) - phong(np.array([0.0, 0.0, 1.0])) - tint) * (1 - float(MARKER_ALPHA) * mask[..., None])


def _disc(y, x, radius_px, peak_mm):
    return np.maximum(0.0, peak_mm - peak_mm / radius_px**2 * ((_YY - y) ** 2 + (_XX - x) ** 2)).astype(np.float32)


# The kernel shades only around the contact (its box grown by the blur): imprints in the middle, on a
# corner and along an edge (the box at the borders), a single pixel, a deep block, and none at all.
IMPRINTS = {
    "centre": _disc(20, 15, 11, 1.2),
    "corner": _disc(46, 1, 6, 0.8),
    "edge strip": np.where(_XX > 33, 0.4, 0.0).astype(np.float32),
    "one pixel": np.where((_YY == 0) & (_XX == 17), 0.6, 0.0).astype(np.float32),
    # a deep block with two straight edges: the blur's outermost taps still move the shading there by
    # a few grey levels (a box grown by one pixel too few would miss them)
    "deep block": np.where((_YY >= 30) & (_XX >= 20), 1.5, 0.0).astype(np.float32),
    "none": np.zeros(SHAPE, np.float32),
}
# Fields: uniform, and one that is exactly zero on half the pad (the markers' own pixels there).
FIELDS = {
    "uniform": np.stack([0.3 * np.ones(SHAPE), -0.2 * np.ones(SHAPE)], axis=-1).astype(np.float32),
    "half zero": np.stack([np.where(_YY < 24, 0.0, 0.5), np.where(_YY < 24, 0.0, 0.25)], axis=-1).astype(np.float32),
}


@pytest.mark.parametrize("field", list(FIELDS))
@pytest.mark.parametrize("imprint", list(IMPRINTS))
def test_shading_matches_the_formula_in_numpy(imprint, field):
    """A whole image of an imprint under a shear field, from the module docstring's formula."""
    shader = GelShader(SHAPE, PITCH)
    depth, shear = IMPRINTS[imprint], FIELDS[field]
    if not depth.any():
        shear = np.zeros_like(shear)  # no contact, no field (render returns the rest image without reading one)
    image = shader.render(depth, None, shear).astype(int)
    diff = np.abs(image - np.clip(np.rint(expected_image(shader, depth, shear)), 0, 255))
    assert diff.max() <= 1 and diff.mean() < 0.05, (diff.max(), diff.mean())


def test_noise_is_added_per_value_before_the_rounding():
    """With pixel noise, each of the image's values is the noise-free value plus its own draw (up to
    the rounding, and saturated): the noise lands on the channel and pixel it was drawn for."""
    shader, noisy = GelShader(SHAPE, PITCH), GelShader(SHAPE, PITCH, noise_std=2.0)
    depth, shear = np.stack([IMPRINTS["centre"], IMPRINTS["corner"]]), np.stack([FIELDS["uniform"], FIELDS["half zero"]])
    clean = np.stack([expected_image(shader, d, u) for d, u in zip(depth, shear)])
    rng = np.random.default_rng(3)
    image = noisy.render(depth, rng, shear).astype(int)
    start = int(np.random.default_rng(3).random() * (noisy._noise.size - image.size + 1))  # the window render draws
    draws = noisy._noise[start : start + image.size].reshape(image.shape)
    diff = np.abs(image - np.clip(np.rint(clean + draws), 0, 255))
    assert diff.max() <= 1 and diff.mean() < 0.05, (diff.max(), diff.mean())
    assert np.abs(draws).max() > 2  # the noise is there to be placed


def test_kernel_errors_say_what_was_expected():
    gap = np.zeros(10, np.float64)  # float64 where float32 is expected
    with pytest.raises(TypeError, match="expected items of type 'f'.*found 'd'.*fix"):
        _sensor.winkler(gap, 1, 10, np.ones(1), 4.0, np.empty(10, np.float32))
    with pytest.raises(ValueError, match="expected 12 items, found 10.*fix"):
        _sensor.winkler(np.zeros(10, np.float32), 1, 12, np.ones(1), 4.0, np.empty(12, np.float32))
    with pytest.raises(ValueError, match="C-contiguous"):
        _sensor.winkler(np.zeros((10, 2), np.float32)[:, 0], 1, 10, np.ones(1), 4.0, np.empty(10, np.float32))
