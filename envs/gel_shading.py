"""GelSight-style tactile RGB from an indentation map and a shear field.

Three ways to shade a GelSight image, side by side:

| | TACTO (Wang et al., RA-L 2022) | Taxim (Si & Yuan, RA-L 2022) | ours |
|---|---|---|---|
| input | depth map from a pyrender camera in the gel | height map of the pressed gel | Winkler indentation ``d`` (``envs.tactile``) |
| geometry -> light | depth -> surface normals -> Phong with three coloured point lights | gradients (gx, gy) binned -> per-pixel polynomial look-up table (RGB from gx, gy and the pixel's position), calibrated from presses of a ~4 mm ball on the real sensor | normals from ``d`` blurred -> Phong, three coloured lights at a low angle (ManiSkill-ViTac's constants) |
| flat regions | background image; a uniform press shows nothing | the table's constant term; also nothing | a depth-dependent tint (below) |
| blur, noise | difference from the flat render blurred, added to a real background; noise sigma 7 | the look-up is itself smooth; real background | the indentation blurred by a Gaussian of ``BLUR_MM`` before its normals; synthetic background; noise sigma ``noise_std`` |
| markers | none | FEM-superposed marker motion | 9 x 7 dots displaced by the shear field (``envs.shear``; FOTS's model) |

Ours, per pixel. With ``d`` the indentation (mm) and pixel pitches ``(p_r, p_c)`` (mm), the gel's
surface is ``s = G * d``, the indentation blurred by a Gaussian ``G`` of ``BLUR_MM`` (0.5 mm, the
elastomer's smoothing: its surface cannot follow a sharp edge), and its normal is
``n = normalise(ds/dx, ds/dy, 1)`` (derivatives by central differences, in mm per mm). Each light
``L`` in ``(1, 0, 0.344)`` green, ``(0, -1, 0.344)`` blue, ``(0, 1, 0.344)`` red (normalised)
contributes ``Phong(n) = 155 * (0.6 max(n.L, 0) + 0.1 max(R.V, 0)^5)`` with ``R = 2 (n.L) n - L``
and ``V = (0, 0, 1)``. Its difference from a flat gel's shading is added to the background. Then

    I = (background + Phong(n) - Phong(flat) - tint(d)) * (1 - MARKER_ALPHA * markers) + noise,
    tint(d) = TINT_CONTACT * (1 - exp(-d / TINT_DEPTH_MM)) + TINT_PER_MM * d,

``TINT_CONTACT`` = (22, 27, 32) grey levels (R, G, B) reached within ``TINT_DEPTH_MM`` = 0.25 mm, and
``TINT_PER_MM`` = (10, 12, 14) per mm beyond: the pressed gel darkens, more in blue. This is a
legibility term, not a calibrated one: a real gel under a uniform press does change (the coating
meets the object, the markers spread), and TACTO's and Taxim's flat-region terms do not model it.
The first term makes any contact visible, the second keeps the depth (the force of a flat press)
readable. It keeps contacts legible where Phong alone shows nothing: a flat face covering the whole
pad at uniform depth, or the inside of a large imprint. ``markers`` is
the marker mask (``GelMarkers``), displaced by the shear field. Without contact and shear the image is
the background with the markers at rest (plus noise): ``no_contact_image``.

Calibration targets (tests/envs/test_gel.py): a 4 mm-radius sphere pressed 1 mm changes a 32 x 32
image by >= 20 grey levels on average inside the contact (measured: 29, noise sigma 3; 29 at 48 x
36); an edge across the pad and a flat face over the whole pad are visible (a box edge: a step of
about 35 levels within 2 rows; a flat face over the pad at 2, 10, 30 N: 6, 21, 34 levels). Departure from TACTO/Taxim: synthetic background, no calibration against a
real sensor (the gradients' look-up would need one), a few-pixel-wide gel (48 x 36 by default).
"""

from __future__ import annotations

import cv2
import numpy as np

from envs import _sensor
from envs.tactile import MAX_SHEAR_MM

#: The GelSight Mini's active area (mm): along the finger (rows) x across (cols).
PAD_MM = (18.6, 14.3)
#: Gaussian blur of the indentation before its normals are taken (mm, sigma): the gel surface's smoothing.
BLUR_MM = 0.5
#: Darkening of the pressed gel (grey levels, R, G, B): saturating with the contact, and per mm.
TINT_CONTACT = np.array([22.0, 27.0, 32.0], np.float32)
TINT_DEPTH_MM = 0.25
TINT_PER_MM = np.array([10.0, 12.0, 14.0], np.float32)
#: Marker grid: rows along the finger x cols across; dot radius (mm); how dark a dot's centre is.
MARKER_GRID = (9, 7)
MARKER_RADIUS_MM = 0.45
MARKER_ALPHA = np.float32(0.7)

def gel_background(shape: tuple[int, int]) -> np.ndarray:
    """The lit elastomer without contact or markers, (h, w, 3) float32: a soft vignette and tint."""
    h, w = shape
    yy, xx = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    vignette = 1.0 - 0.12 * (xx**2 + yy**2)
    base = np.array([118.0, 128.0, 140.0])
    tint = np.stack([6.0 * xx, -6.0 * yy, 4.0 * yy], axis=-1)
    return (base * vignette[..., None] + tint).astype(np.float32)


def _pitch(shape: tuple[int, int], mm_per_pixel=None) -> tuple[float, float]:
    if mm_per_pixel is None:
        return (PAD_MM[0] / shape[0], PAD_MM[1] / shape[1])
    p = np.broadcast_to(np.asarray(mm_per_pixel, dtype=np.float64), (2,))
    return (float(p[0]), float(p[1]))


class GelMarkers:
    """The printed marker grid: ``MARKER_GRID`` dots on a regular grid, drawn as Gaussian dots
    (sigma = 0.6 x radius) and carried by the shear field: the mask at pixel x is the rest mask at
    ``x - u(x)`` (backward warping, as the gel's material at x came from x - u; bilinear, outside the
    image the mask is 0), in C (``envs._sensor``; ``GelShader`` carries the markers the same way).

    Args:
        shape: (h, w) of the image.
        mm_per_pixel: (along rows, along cols) pitch, mm.
    """

    def __init__(self, shape: tuple[int, int], mm_per_pixel):
        self.shape = tuple(shape)
        self.mm_per_pixel = _pitch(self.shape, mm_per_pixel)
        h, w = self.shape
        nr, nc = MARKER_GRID
        rows = (np.arange(nr) + 0.5) / nr * h - 0.5  # rest centres, pixels
        cols = (np.arange(nc) + 0.5) / nc * w - 0.5
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        self.rest = np.stack([rr.ravel(), cc.ravel()], axis=1)  # (M, 2) row, col
        sigma_mm = 0.6 * MARKER_RADIUS_MM
        er = (np.arange(h)[None, :] - self.rest[:, :1]) * (self.mm_per_pixel[0] / sigma_mm)  # (M, h)
        ec = (np.arange(w)[None, :] - self.rest[:, 1:]) * (self.mm_per_pixel[1] / sigma_mm)  # (M, w)
        # Separable dots summed elementwise (not a BLAS product, whose rounding can depend on alignment).
        mask = np.minimum((np.exp(-0.5 * er * er)[:, :, None] * np.exp(-0.5 * ec * ec)[:, None, :]).sum(axis=0), 1.0)
        mask[mask < 1e-12] = 0.0  # no subnormal float32 (they would slow every product down)
        self.rest_mask = mask.astype(np.float32)
        #: What the markers leave of the light, (h, w): 1 - MARKER_ALPHA * mask (1 outside the image).
        self.rest_factor = (1.0 - MARKER_ALPHA * self.rest_mask).astype(np.float32)
        #: Pixels per mm along the columns (a field's x) and the rows (its z).
        self.per_mm = (1.0 / self.mm_per_pixel[1], 1.0 / self.mm_per_pixel[0])
        # The warps sample copies of the mask and the factor with a margin of their border value (0
        # and 1) as wide as the largest field (``MAX_SHEAR_MM``) moves a sample, so that a sample
        # needs no test per tap (a larger field still reads the border value).
        self.margin = int(np.ceil(MAX_SHEAR_MM / min(self.mm_per_pixel))) + 2
        self.padded_mask = np.pad(self.rest_mask, self.margin, constant_values=0.0)
        self.padded_factor = np.pad(self.rest_factor, self.margin, constant_values=1.0)

    def mask(self, shear_mm: np.ndarray | None) -> np.ndarray:
        """(h, w) float32 in [0, 1], 1 at a dot's centre, under the field (h, w, 2) (at rest if None)."""
        if shear_mm is None:
            return self.rest_mask
        out = np.empty(self.shape, np.float32)
        _sensor.warp(self.padded_mask, self.margin, np.ascontiguousarray(shear_mm, np.float32), 1, *self.per_mm, 0.0, *self.shape, out)
        return out


def no_contact_image(shape: tuple[int, int], mm_per_pixel=None) -> np.ndarray:
    """The tactile image a pad shows without contact and without noise, (h, w, 3) uint8: the
    background with the markers at rest (GelSight Mini pitch unless ``mm_per_pixel`` is given)."""
    shape = tuple(shape)
    return GelShader(shape, _pitch(shape, mm_per_pixel)).render(np.zeros(shape, np.float32))


#: The pixel noise's bank holds this many images' worth of normal samples (``GelShader``).
NOISE_BANK_IMAGES = 16


def _blur_kernels(sigma_px: float, per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Correlation kernels along one image axis, (k,) float32 each: the Gaussian blur of
    ``sigma_px`` (``2 ceil(2 sigma) + 1`` taps, summing to 1), and the central difference of the
    blurred map, ``(B[i + 1] - B[i - 1]) / 2``, times ``per_px`` (pixels per mm: a slope in mm per
    mm; two taps longer)."""
    taps = 2 * int(np.ceil(2.0 * sigma_px)) + 1
    smooth = cv2.getGaussianKernel(taps, sigma_px)[:, 0]  # (taps,) float64
    slope = np.convolve(smooth, [-0.5 * per_px, 0.0, 0.5 * per_px])  # (taps + 2,)
    return smooth.astype(np.float32), slope.astype(np.float32)


class GelShader:
    """Renders indentation maps (and shear fields) of one size into tactile RGB images.

    Each image is one pass in C (``envs._sensor.shade``) that evaluates the module docstring's
    formulas per pixel in float32: the blurred indentation's two slopes (each a separable
    correlation, the Gaussian and the central difference of the blurred map, borders replicated),
    the normal, Phong minus flat, the tint, the background, the markers carried by the shear
    (``GelMarkers``' warp), the noise, and the rounding to uint8 (nearest, half to even, saturated).

    The pixel noise is read from a bank of ``NOISE_BANK_IMAGES`` images' worth of normal samples
    (``noise_std`` times a standard normal, rounded to whole grey levels: the image is rounded
    anyway), drawn once (fixed seed): the pads' images take the window that starts at an offset
    drawn from ``rng``, so the images are deterministic given the env's seed, and a step draws one
    number instead of the images' worth of normal samples.

    Args:
        shape: (h, w) of the maps.
        mm_per_pixel: pixel pitch on the gel, mm: a number or (along rows, along cols).
        noise_std: standard deviation of the pixel noise (0 = none).
    """

    def __init__(self, shape: tuple[int, int], mm_per_pixel, noise_std: float = 0.0):
        self.shape = tuple(shape)
        self.mm_per_pixel = _pitch(self.shape, mm_per_pixel)
        self.noise_std = float(noise_std)
        self.markers = GelMarkers(self.shape, self.mm_per_pixel)
        self.background = gel_background(self.shape)  # without markers
        self.rest_image = self.background * self.markers.rest_factor[..., None]  # float32
        # The blur's sigma in pixels, and the slopes in mm per mm.
        sigma_r, sigma_c = (BLUR_MM / p for p in self.mm_per_pixel)
        smooth_c, slope_c = _blur_kernels(sigma_c, 1.0 / self.mm_per_pixel[1])
        smooth_r, slope_r = _blur_kernels(sigma_r, 1.0 / self.mm_per_pixel[0])
        h, w = self.shape
        # ``envs._sensor.shade``'s arguments after the maps, fields and noise, and before the output
        self._shade_args = (self.background, self.markers.padded_factor, self.markers.margin, *self.markers.per_mm,
                            smooth_c, slope_c, smooth_r, slope_r, TINT_CONTACT, TINT_PER_MM, TINT_DEPTH_MM, h, w)
        if self.noise_std > 0:  # whole grey levels (int16: a quarter of float32's memory traffic)
            normal = np.random.default_rng(0).standard_normal(NOISE_BANK_IMAGES * h * w * 3)
            self._noise = np.rint(self.noise_std * normal).astype(np.int16)
        self._rest_u8 = self._shade(np.zeros((1, h, w), np.float32), None, None)[0]

    def _shade(self, depth: np.ndarray, shear: np.ndarray | None, noise: np.ndarray | None) -> np.ndarray:
        """``envs._sensor.shade``: (P, h, w) indentation, (P, h, w, 2) fields or None, P h w 3
        whole grey levels or None -> (P, h, w, 3) uint8."""
        h, w = self.shape
        out = np.empty((depth.shape[0], h, w, 3), np.uint8)
        _sensor.shade(np.ascontiguousarray(depth, np.float32), None if shear is None else np.ascontiguousarray(shear, np.float32),
                      noise, *self._shade_args, out)
        return out

    def render(self, depth_mm: np.ndarray, rng: np.random.Generator | None = None, shear_mm: np.ndarray | None = None) -> np.ndarray:
        """Indentation in mm, (h, w) or (P, h, w) for P pads (and optionally the shear fields in mm,
        (h, w, 2) or (P, h, w, 2)) -> tactile images, (h, w, 3) or (P, h, w, 3) uint8."""
        single = depth_mm.ndim == 2
        depth = depth_mm[None] if single else depth_mm
        if depth.shape[1:] != self.shape:
            raise ValueError(f"indentation map of shape {self.shape} expected, got {depth_mm.shape}")
        shear = None
        if shear_mm is not None:
            shear = shear_mm[None] if single else shear_mm
            if shear.shape != (*depth.shape, 2):
                raise ValueError(f"shear field of shape {(*depth.shape, 2)} expected, got {shear_mm.shape}")
        if self.noise_std > 0 and rng is None:
            raise ValueError("noise_std > 0 needs a random generator: pass the env's np_random")
        if self.noise_std > 0 and depth.shape[0] >= NOISE_BANK_IMAGES:
            raise ValueError(
                f"at most {NOISE_BANK_IMAGES - 1} noisy maps render at once (the noise bank's size), got "
                f"{depth.shape[0]}: render them in groups"
            )
        n, (h, w) = depth.shape[0], self.shape
        noise = None
        if self.noise_std > 0:
            size = n * h * w * 3
            start = int(rng.random() * (self._noise.size - size + 1))  # the window's offset
            noise = self._noise[start : start + size]
        elif not depth.any():  # no contact, so no shear either (the field is zero without contact)
            return (self._rest_u8 if single else np.broadcast_to(self._rest_u8, (n, h, w, 3))).copy()
        out = self._shade(depth, shear, noise)
        return out[0] if single else out
