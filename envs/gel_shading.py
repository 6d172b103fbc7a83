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

# The three lights normalised: red (0, a, c), green (a, 0, c), blue (0, -a, c).
_A = np.float32(1.0 / np.sqrt(1.0 + 0.344**2))  # float32 scalars keep the arithmetic in float32
_C = np.float32(0.344) * _A
_COLOUR, _KD, _KS = np.float32(155.0), np.float32(0.6), np.float32(0.1)  # shininess 5


def _shade(nx: np.ndarray, ny: np.ndarray, nz: np.ndarray) -> np.ndarray:
    """Phong intensity of unit normals (each component (h, w)) -> (h, w, 3) RGB, float32."""
    n_dot_l = np.empty((3, *nx.shape), np.float32)  # (3 lights, h, w)
    np.multiply(ny, _A, out=n_dot_l[0])
    np.multiply(nx, _A, out=n_dot_l[1])
    np.negative(n_dot_l[0], out=n_dot_l[2])
    n_dot_l += _C * nz
    r_dot_v = n_dot_l * (nz + nz) - _C  # R.V with R = 2 (n.L) n - L and V = (0, 0, 1)
    np.maximum(r_dot_v, 1e-6, out=r_dot_v)  # (not 0: its 5th power would be subnormal, and slow)
    np.maximum(n_dot_l, 0, out=n_dot_l)
    specular = r_dot_v * r_dot_v
    specular *= specular
    specular *= r_dot_v  # (R.V) ** 5
    rgb = _KD * n_dot_l + _KS * specular
    rgb *= _COLOUR
    return rgb.transpose(1, 2, 0)  # (h, w, 3), a view


_FLAT = _shade(*(np.full((1, 1), v, np.float32) for v in (0.0, 0.0, 1.0)))[0, 0]  # (3,)


def gel_background(shape: tuple[int, int]) -> np.ndarray:
    """The lit elastomer without contact or markers, (h, w, 3) float32: a soft vignette and tint."""
    h, w = shape
    yy, xx = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    vignette = 1.0 - 0.12 * (xx**2 + yy**2)
    base = np.array([118.0, 128.0, 140.0])
    tint = np.stack([6.0 * xx, -6.0 * yy, 4.0 * yy], axis=-1)
    return (base * vignette[..., None] + tint).astype(np.float32)


def tint(depth_mm: np.ndarray) -> np.ndarray:
    """The darkening (h, w, 3) float32 of the pressed gel, grey levels (see the module docstring)."""
    d = depth_mm[..., None]
    return TINT_CONTACT * (1.0 - np.exp(d * np.float32(-1.0 / TINT_DEPTH_MM))) + TINT_PER_MM * d


def _pitch(shape: tuple[int, int], mm_per_pixel=None) -> tuple[float, float]:
    if mm_per_pixel is None:
        return (PAD_MM[0] / shape[0], PAD_MM[1] / shape[1])
    p = np.broadcast_to(np.asarray(mm_per_pixel, dtype=np.float64), (2,))
    return (float(p[0]), float(p[1]))


class GelMarkers:
    """The printed marker grid: ``MARKER_GRID`` dots on a regular grid, drawn as Gaussian dots
    (sigma = 0.6 x radius) and carried by the shear field: the mask at pixel x is the rest mask at
    ``x - u(x)`` (backward warping, as the gel's material at x came from x - u).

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
        #: What the markers leave of the light, (h, w): 1 - MARKER_ALPHA * mask; and the same in each
        #: of the four channels ``GelShader`` renders in (RGB and padding), (h, w, 4).
        self.rest_factor = (1.0 - MARKER_ALPHA * self.rest_mask).astype(np.float32)
        self.rest_factor4 = np.ascontiguousarray(np.repeat(self.rest_factor[..., None], 4, axis=-1))
        # The warps sample copies of the mask and the factor with a margin of their border value (0
        # and 1) as wide as the largest field (``MAX_SHEAR_MM``) moves a sample, so that every
        # sample's neighbourhood lies inside the copy (OpenCV's fast path; a larger field still
        # reads the constant border).
        m = int(np.ceil(MAX_SHEAR_MM / min(self.mm_per_pixel))) + 2
        self._padded_mask = np.pad(self.rest_mask, m, constant_values=0.0)
        self._padded_factor4 = np.pad(self.rest_factor4, ((m, m), (m, m), (0, 0)), constant_values=1.0)
        # Flat (h w 2,) per pixel (col, row): its own position in the copies, and the pixels per mm
        # of a field's (x, z) (flat, so that the arithmetic runs one long loop).
        gr, gc = np.meshgrid(np.arange(h, dtype=np.float32), np.arange(w, dtype=np.float32), indexing="ij")
        self._grid = np.stack([gc, gr], axis=-1).reshape(-1) + np.float32(m)
        self._neg_inv_pitch = np.tile(np.array([-1.0 / self.mm_per_pixel[1], -1.0 / self.mm_per_pixel[0]], np.float32), h * w)

    def _warp(self, padded: np.ndarray, shear_mm: np.ndarray, border: float) -> np.ndarray:
        """An image (its padded copy, (H, W) or (H, W, 4)) sampled at ``x - u(x)`` for each of the
        fields (P, h, w, 2): (P, h, w) or (P, h, w, 4)."""
        n, h, w = shear_mm.shape[0], *self.shape
        maps = shear_mm.reshape(n, -1) * self._neg_inv_pitch  # (P, h w 2): (col, row) offsets in pixels
        maps += self._grid  # each pixel's own (col, row)
        out = cv2.remap(padded, maps.reshape(n * h, w, 2), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(border,) * 4)
        return out.reshape(n, h, w, *padded.shape[2:])

    def mask(self, shear_mm: np.ndarray | None) -> np.ndarray:
        """(h, w) float32 in [0, 1], 1 at a dot's centre, under the field (h, w, 2) (at rest if None)."""
        return self.rest_mask if shear_mm is None else self._warp(self._padded_mask, shear_mm[None], 0.0)[0]

    def factor(self, shear_mm: np.ndarray) -> np.ndarray:
        """(P, h, w, 4) float32: ``1 - MARKER_ALPHA * mask`` under each of the fields (P, h, w, 2),
        in each of the four channels ``GelShader`` renders in."""
        return self._warp(self._padded_factor4, shear_mm, 1.0)


def no_contact_image(shape: tuple[int, int], mm_per_pixel=None) -> np.ndarray:
    """The tactile image a pad shows without contact and without noise, (h, w, 3) uint8: the
    background with the markers at rest (GelSight Mini pitch unless ``mm_per_pixel`` is given)."""
    shape = tuple(shape)
    markers = GelMarkers(shape, _pitch(shape, mm_per_pixel))
    return _to_uint8(gel_background(shape) * markers.rest_factor[..., None])


#: The look-up tables' ranges: surface slopes (mm/mm) in [-SLOPE_MAX, SLOPE_MAX], depths in [0, 4] mm.
SLOPE_MAX, SLOPE_BINS = 3.0, 121
DEPTH_MAX_MM, DEPTH_BINS = 4.0, 401
#: The pixel noise's bank holds this many images' worth of normal samples (``GelShader``).
NOISE_BANK_IMAGES = 16


def _rgba(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 4) float32 with a zero fourth channel: OpenCV's remap has a SIMD path (with
    exact bilinear weights) for four float channels, not for three, so the shader's look-ups work
    in RGB plus padding (BENCHMARKS.md, suite v1)."""
    return np.ascontiguousarray(np.concatenate([rgb, np.zeros((*rgb.shape[:-1], 1), rgb.dtype)], axis=-1), dtype=np.float32)


def _phong_table() -> np.ndarray:
    """(SLOPE_BINS, SLOPE_BINS, 4) float32: the Phong difference from flat (RGB, padding), indexed
    [dy bin, dx bin]."""
    slopes = np.linspace(-SLOPE_MAX, SLOPE_MAX, SLOPE_BINS, dtype=np.float32)
    dy, dx = np.meshgrid(slopes, slopes, indexing="ij")
    nz = 1.0 / np.sqrt(dx * dx + dy * dy + 1.0)
    return _rgba(_shade(dx * nz, dy * nz, nz) - _FLAT)


def _tint_table() -> np.ndarray:
    """(3, DEPTH_BINS, 4) float32: ``tint(d)`` (RGB, padding) for d on a regular grid over [0,
    DEPTH_MAX_MM], three times (read at row 0: the rows below keep the bilinear look-up clear of
    the table's border, which keeps OpenCV on its fast path)."""
    d = np.linspace(0.0, DEPTH_MAX_MM, DEPTH_BINS, dtype=np.float32)[None, :]
    return np.repeat(_rgba(tint(d)), 3, axis=0)


_PHONG_TABLE = _phong_table()
_TINT_TABLE = _tint_table()


def _blur_kernels(sigma_px: float, bins_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Correlation kernels along one image axis, (k, 1) float32 each: the Gaussian blur of
    ``sigma_px`` (``2 ceil(2 sigma) + 1`` taps, summing to 1), and the central difference of the
    blurred map, ``(B[i + 1] - B[i - 1]) / 2``, times ``bins_per_px`` (two taps longer)."""
    taps = 2 * int(np.ceil(2.0 * sigma_px)) + 1
    smooth = cv2.getGaussianKernel(taps, sigma_px)[:, 0]  # (taps,) float64
    slope = np.convolve(smooth, [-0.5 * bins_per_px, 0.0, 0.5 * bins_per_px])  # (taps + 2,)
    return smooth.astype(np.float32)[:, None], slope.astype(np.float32)[:, None]


class GelShader:
    """Renders indentation maps (and shear fields) of one size into tactile RGB images.

    The Phong term and the tint are evaluated through look-up tables, by ``cv2.remap``: the
    documented formulas, tabulated, as Taxim tabulates its calibrated polynomial (and cheaper than
    evaluating them per pixel), interpolated bilinearly: ``_PHONG_TABLE`` over the two slopes, 0.05
    per bin, slopes beyond +-3 clamped; ``_TINT_TABLE`` over the depth, 0.01 mm per bin. The image
    is built in four channels (RGB and padding, ``_rgba``) and the padding dropped at the end. Each
    pad's blur and slopes are one separable filter per slope (the Gaussian, and the central
    difference of the blurred map); the look-ups and the rest run on all pads at once.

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
        self._background4 = _rgba(self.background)  # (h, w, 4)
        self._rest_u8 = _to_uint8(self.rest_image)
        # The blur's sigma in pixels, and the slope per mm -> a bin of the Phong table.
        sigma_r, sigma_c = (BLUR_MM / p for p in self.mm_per_pixel)
        per_slope = (SLOPE_BINS - 1) / (2.0 * SLOPE_MAX)
        smooth_c, slope_c = _blur_kernels(sigma_c, per_slope / self.mm_per_pixel[1])
        smooth_r, slope_r = _blur_kernels(sigma_r, per_slope / self.mm_per_pixel[0])
        self._kernels_x = (slope_c, smooth_r)  # (along the columns, along the rows): the slope along x
        self._kernels_y = (smooth_c, slope_r)  # the slope along y
        self._slope_delta = 0.5 * (SLOPE_BINS - 1)  # the table's bin of slope 0
        self._tint_scale = np.float32((DEPTH_BINS - 1) / DEPTH_MAX_MM)
        h, w = self.shape
        if self.noise_std > 0:  # whole grey levels (int16: a quarter of float32's memory traffic)
            normal = np.random.default_rng(0).standard_normal(NOISE_BANK_IMAGES * h * w * 3)
            self._noise = np.rint(self.noise_std * normal).astype(np.int16)
        self._work = {}  # n -> _Work buffers for n pads

    def render(self, depth_mm: np.ndarray, rng: np.random.Generator | None = None, shear_mm: np.ndarray | None = None) -> np.ndarray:
        """Indentation in mm, (h, w) or (P, h, w) for P pads (and optionally the shear fields in mm,
        (h, w, 2) or (P, h, w, 2)) -> tactile images, (h, w, 3) or (P, h, w, 3) uint8."""
        single = depth_mm.ndim == 2
        depth = depth_mm[None] if single else depth_mm
        if depth.shape[1:] != self.shape:
            raise ValueError(f"indentation map of shape {self.shape} expected, got {depth_mm.shape}")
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
        if not depth.any():
            # No contact, so no shear either (the field is zero without contact).
            if self.noise_std == 0:
                return (self._rest_u8 if single else np.broadcast_to(self._rest_u8, (n, h, w, 3))).copy()
            rgb = np.broadcast_to(self.rest_image, (n, h, w, 3))
        else:
            work = self._work.get(n)
            if work is None:
                work = self._work[n] = _Work(n, h, w)
            # (Every intermediate goes into the same preallocated buffers at every step.)
            for p in range(n):  # the blurred indentation's slopes, as bins of the Phong table
                cv2.sepFilter2D(depth[p], cv2.CV_32F, *self._kernels_x, dst=work.bx[p], delta=self._slope_delta, borderType=cv2.BORDER_REPLICATE)
                cv2.sepFilter2D(depth[p], cv2.CV_32F, *self._kernels_y, dst=work.by[p], delta=self._slope_delta, borderType=cv2.BORDER_REPLICATE)
            image = cv2.remap(_PHONG_TABLE, work.bx.reshape(n * h, w), work.by.reshape(n * h, w), cv2.INTER_LINEAR, dst=work.image, borderMode=cv2.BORDER_REPLICATE)
            index = np.multiply(depth.reshape(n * h, w), self._tint_scale, out=work.index)
            image -= cv2.remap(_TINT_TABLE, index, work.zeros, cv2.INTER_LINEAR, dst=work.tint, borderMode=cv2.BORDER_REPLICATE)
            image = image.reshape(n, h, w, 4)
            image += self._background4
            # The markers (a zero field warps them to exactly their rest).
            image *= self.markers.rest_factor4 if shear_mm is None else self.markers.factor(shear)
            rgb = cv2.cvtColor(image.reshape(n * h, w, 4), cv2.COLOR_RGBA2RGB).reshape(n, h, w, 3)  # the padding dropped
        if self.noise_std == 0:
            out = _to_uint8(rgb)
        else:
            size = n * h * w * 3
            start = int(rng.random() * (self._noise.size - size + 1))  # the window's offset
            out = _to_uint8(rgb, self._noise[start : start + size])
        return out[0] if single else out


class _Work:
    """``GelShader.render``'s intermediate buffers for ``n`` pads of ``h`` x ``w`` pixels."""

    def __init__(self, n: int, h: int, w: int):
        self.bx = np.empty((n, h, w), np.float32)  # Phong table coordinates: the slope along x
        self.by = np.empty((n, h, w), np.float32)  # and along y
        self.index = np.empty((n * h, w), np.float32)  # the tint table's column
        self.zeros = np.zeros((n * h, w), np.float32)  # and its row
        self.image = np.empty((n * h, w, 4), np.float32)  # the Phong difference, then the image
        self.tint = np.empty((n * h, w, 4), np.float32)


def _to_uint8(image: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
    """``image`` (float32, any shape) plus ``noise`` (integers, as many values) rounded to the
    nearest integer (half to even) and saturated to [0, 255], uint8 of ``image``'s shape, in one pass."""
    flat = image.reshape(1, -1)  # one channel: OpenCV adds a scalar to the first channel only
    return cv2.add(flat, 0.0 if noise is None else noise.reshape(1, -1), dtype=cv2.CV_8U).reshape(image.shape)
