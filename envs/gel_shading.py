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

_LIGHTS = np.array([[0.0, 1.0, 0.344], [1.0, 0.0, 0.344], [0.0, -1.0, 0.344]], np.float32)  # red, green, blue
_LIGHTS = _LIGHTS / np.linalg.norm(_LIGHTS, axis=1, keepdims=True)
_COLOUR, _KD, _KS, _SHININESS = 155.0, 0.6, 0.1, 5


def _shade(normals: np.ndarray) -> np.ndarray:
    """Phong intensity per light: (..., 3) unit normals -> (..., 3) RGB."""
    n_dot_l = normals @ _LIGHTS.T  # (..., 3 lights)
    diffuse = _KD * np.maximum(n_dot_l, 0.0)
    # R.V with V = (0, 0, 1): the z component of R = 2 (n.L) n - L.
    r_dot_v = 2.0 * n_dot_l * normals[..., 2:3] - _LIGHTS[:, 2]
    specular = _KS * np.maximum(r_dot_v, 0.0) ** _SHININESS
    return _COLOUR * (diffuse + specular)


_FLAT = _shade(np.array([0.0, 0.0, 1.0], np.float32))  # (3,)


def gel_background(shape: tuple[int, int]) -> np.ndarray:
    """The no-contact image of a gel, (h, w, 3) float32: a lit elastomer with a soft vignette."""
    h, w = shape
    yy, xx = np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    vignette = 1.0 - 0.12 * (xx**2 + yy**2)
    base = np.array([118.0, 128.0, 140.0])
    tint = np.stack([6.0 * xx, -6.0 * yy, 4.0 * yy], axis=-1)
    return (base * vignette[..., None] + tint).astype(np.float32)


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

    def render(self, depth_mm: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(h, w) float indentation in mm -> (h, w, 3) uint8 tactile image."""
        if depth_mm.shape != self.shape:
            raise ValueError(f"indentation map of shape {self.shape} expected, got {depth_mm.shape}")
        if not depth_mm.any():
            if self.noise_std == 0:
                return self._background_u8.copy()
            image = self.background
        else:
            dy, dx = np.gradient(depth_mm * np.float32(1.0 / self.mm_per_pixel))  # of d, in pixels
            normals = np.empty((*self.shape, 3), np.float32)  # (h, w, 3) = normalise(dd/dx, dd/dy, 1)
            normals[..., 0], normals[..., 1], normals[..., 2] = dx, dy, 1.0
            normals /= np.sqrt(dx * dx + dy * dy + 1.0)[..., None]
            diff = _shade(normals) - _FLAT  # (h, w, 3)
            image = self.background + cv2.GaussianBlur(diff, (5, 5), 2.0, borderType=cv2.BORDER_REPLICATE)
        if self.noise_std > 0:
            if rng is None:
                raise ValueError("noise_std > 0 needs a random generator: pass the env's np_random")
            noise = rng.standard_normal((*self.shape, 3), dtype=np.float32)
            noise *= self.noise_std
            image = image + noise
        return _to_uint8(image)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    """Round to the nearest integer and saturate to [0, 255] (in place on ``image``)."""
    image += 0.5
    np.clip(image, 0.0, 255.0, out=image)
    return image.astype(np.uint8)
