"""GelSight-style tactile RGB from an indentation map: the Phong model of ManiSkill-ViTac.

With D the gel surface's depth seen from the sensor camera, in pixels of the map (D = D0 - d for an
indentation d), the surface normal is ``n = normalise(-dD/dx, -dD/dy, 1) = normalise(dd/dx, dd/dy, 1)``. Three coloured lights shine at a low angle,
``L = (1, 0, 0.344)`` green, ``(0, -1, 0.344)`` blue, ``(0, 1, 0.344)`` red; each contributes
``colour * (kd * max(n.L, 0) + ks * max(R.V, 0) ** 5)`` with ``R = 2 (n.L) n - L``, ``V = (0, 0, 1)``,
``colour = 155``, ``kd = 0.6``, ``ks = 0.1``. The difference from a flat gel's render is blurred by a
5x5 Gaussian (sigma 2), as the gel's elastomer smooths it, and added to a no-contact background
image; optional Gaussian pixel noise follows. With no contact the image is the background (plus
noise).

Departure: ManiSkill-ViTac renders 0.06 mm pixels at 240x320; our default maps are 32x32 over a
22 mm pad (0.69 mm pixels), so slopes per pixel are larger and the same formula shades harder.
"""

from __future__ import annotations

import cv2
import numpy as np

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
    np.maximum(r_dot_v, 0, out=r_dot_v)
    np.maximum(n_dot_l, 0, out=n_dot_l)
    specular = r_dot_v * r_dot_v
    specular *= specular
    specular *= r_dot_v  # (R.V) ** 5
    rgb = _KD * n_dot_l + _KS * specular
    rgb *= _COLOUR
    return rgb.transpose(1, 2, 0)  # (h, w, 3), a view


_FLAT = _shade(*(np.full((1, 1), v, np.float32) for v in (0.0, 0.0, 1.0)))[0, 0]  # (3,)


def gel_background(shape: tuple[int, int]) -> np.ndarray:
    """The no-contact image of a gel, (h, w, 3) float32: a lit elastomer with a soft vignette."""
    h, w = shape
    yy, xx = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    vignette = 1.0 - 0.12 * (xx**2 + yy**2)
    base = np.array([118.0, 128.0, 140.0])
    tint = np.stack([6.0 * xx, -6.0 * yy, 4.0 * yy], axis=-1)
    return (base * vignette[..., None] + tint).astype(np.float32)


def no_contact_image(shape: tuple[int, int]) -> np.ndarray:
    """The tactile image a pad of ``shape`` shows without contact and without noise, (h, w, 3) uint8."""
    return _to_uint8(gel_background(tuple(shape)))


class GelShader:
    """Renders indentation maps of one size into tactile RGB images.

    Args:
        shape: (h, w) of the maps.
        mm_per_pixel: pixel pitch of the maps on the gel.
        noise_std: standard deviation of the pixel noise (0 = none).
    """

    def __init__(self, shape: tuple[int, int], mm_per_pixel: float, noise_std: float = 0.0):
        self.shape = tuple(shape)
        self.mm_per_pixel = float(mm_per_pixel)
        self.noise_std = float(noise_std)
        self.background = gel_background(self.shape)
        self._background_u8 = _to_uint8(self.background.copy())
        self._noise = np.empty((*self.shape, 3), np.float32)

    def render(self, depth_mm: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(h, w) float indentation in mm -> (h, w, 3) uint8 tactile image."""
        if depth_mm.shape != self.shape:
            raise ValueError(f"indentation map of shape {self.shape} expected, got {depth_mm.shape}")
        if not depth_mm.any():
            if self.noise_std == 0:
                return self._background_u8.copy()
            image = self.background
        else:
            # Central differences of d in pixels (one-sided halves at the border).
            scale = 0.5 / self.mm_per_pixel  # half of the [-1, 0, 1] kernel, mm -> pixels
            dx = cv2.Sobel(depth_mm, cv2.CV_32F, 1, 0, ksize=1, scale=scale, borderType=cv2.BORDER_REPLICATE)
            dy = cv2.Sobel(depth_mm, cv2.CV_32F, 0, 1, ksize=1, scale=scale, borderType=cv2.BORDER_REPLICATE)
            nz = dx * dx + dy * dy + 1
            np.sqrt(nz, out=nz)
            np.reciprocal(nz, out=nz)  # n = (dx, dy, 1) * nz, unit
            diff = np.ascontiguousarray(_shade(dx * nz, dy * nz, nz) - _FLAT)  # (h, w, 3)
            image = self.background + cv2.GaussianBlur(diff, (5, 5), 2.0, borderType=cv2.BORDER_REPLICATE)
        if self.noise_std > 0:
            if rng is None:
                raise ValueError("noise_std > 0 needs a random generator: pass the env's np_random")
            # OpenCV's generator, seeded from ``rng`` for each image: deterministic given the env's
            # seed, and 2.5x cheaper than NumPy's normal draws at this size.
            cv2.setRNGSeed(int(rng.integers(2**31)))
            cv2.randn(self._noise.reshape(self.shape[0], -1), 0.0, self.noise_std)
            image = image + self._noise
        return _to_uint8(image)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    """Round to the nearest integer and saturate to [0, 255] (in place on ``image``)."""
    image += 0.5
    np.clip(image, 0.0, 255.0, out=image)
    return image.astype(np.uint8)
