"""Pinhole intrinsics, the RealSense D415 colour presets, pixel <-> normalized coordinates.

Normalized image coordinates are x = (u - cx) / fx, y = (v - cy) / fy (thesis eq. 2.8); the
image moments of momentvs live in that metric image plane, where one pixel has area 1/(fx fy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from momentvs.errors import InputError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; ``width`` and ``height`` are the image size (optional)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None

    def __post_init__(self):
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(v) for v in values):
            raise InputError(f"intrinsics must be finite numbers, got fx,fy,cx,cy = {values}")
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def pixel_area(self) -> float:
        """Area of one pixel in the normalized image plane, 1 / (fx fy)."""
        return 1.0 / (self.fx * self.fy)

    def to_normalized(self, uv) -> np.ndarray:
        """Pixel coordinates (..., 2) -> normalized image coordinates (..., 2)."""
        uv = np.asarray(uv, dtype=float)
        return np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], -1)

    def to_pixels(self, xy) -> np.ndarray:
        """Normalized image coordinates (..., 2) -> pixel coordinates (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        return np.stack([xy[..., 0] * self.fx + self.cx, xy[..., 1] * self.fy + self.cy], -1)


# Typical D415 colour intrinsics (shared/reference/facts.md); a real unit differs, read its own.
CAMERA_PRESETS: dict[str, Intrinsics] = {
    "d415-640x480": Intrinsics(612.4, 610.6, 314.3, 237.8, 640, 480),
    "d415-1280x720": Intrinsics(924.7, 926.5, 654.5, 355.2, 1280, 720),
    "d415-1920x1080": Intrinsics(1377.6, 1375.7, 936.5, 537.5, 1920, 1080),
}


def camera_preset(name: str) -> Intrinsics:
    """The intrinsics of a named preset, e.g. ``"d415-640x480"``."""
    try:
        return CAMERA_PRESETS[name]
    except KeyError:
        known = ", ".join(CAMERA_PRESETS)
        raise InputError(f"unknown camera preset {name!r}; known presets: {known}") from None


def resolve_intrinsics(intrinsics, need_size: bool = False) -> Intrinsics:
    """An :class:`Intrinsics` from itself or a preset name; ``need_size``: it must carry the
    image's width and height (a renderer's camera)."""
    if isinstance(intrinsics, str):
        return camera_preset(intrinsics)
    if not isinstance(intrinsics, Intrinsics):
        raise InputError("intrinsics must be an Intrinsics instance or a camera preset name")
    if need_size and (intrinsics.width is None or intrinsics.height is None):
        raise InputError("rendering needs intrinsics with width and height")
    return intrinsics


def parse_intrinsics(text: str) -> Intrinsics:
    """Parse ``"fx,fy,cx,cy"`` into :class:`Intrinsics`."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"intrinsics must be four numbers fx,fy,cx,cy, got {text!r}") from None
    if len(values) != 4:
        raise InputError(f"intrinsics must be four numbers fx,fy,cx,cy, got {len(values)}")
    return Intrinsics(*values)


def project(points_cam) -> np.ndarray:
    """Perspective projection of camera-frame points (..., 3) to normalized (x, y) = (X/Z, Y/Z)."""
    p = np.asarray(points_cam, dtype=float)
    if p.shape[-1:] != (3,):
        raise InputError(f"points must have shape (..., 3), got {p.shape}")
    z = p[..., 2]
    if np.any(z <= 0):
        raise InputError("points behind or on the camera plane (Z <= 0) cannot be projected")
    return p[..., :2] / z[..., None]


def plane_coefficients(normal, point) -> np.ndarray:
    """(A, B, C) of eq. 2.29, 1/Z = A x + B y + C, for the plane through ``point`` with ``normal``.

    Both in the camera frame, shape (..., 3). From n . P = d: 1/Z = (n_x x + n_y y + n_z) / d.
    """
    n = np.asarray(normal, dtype=float)
    d = np.sum(n * np.asarray(point, dtype=float), axis=-1)
    if np.any(d == 0):
        raise InputError("the plane passes through the camera centre: 1/Z is undefined")
    return n / d[..., None]


def project_to_pixels(points_cam, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (..., 3) to pixel coordinates (..., 2): u = fx X/Z + cx (eq. 2.8)."""
    return intrinsics.to_pixels(project(points_cam))


def visible(points_cam, intrinsics: Intrinsics, margin_px: float = 0.0) -> np.ndarray:
    """Which camera-frame points (..., 3) are in front of the camera and inside the image.

    A point is visible when Z > 0 and its pixel lies at least ``margin_px`` inside the image
    (``intrinsics.width`` x ``intrinsics.height``; pixel centres at integer coordinates).
    """
    if intrinsics.width is None or intrinsics.height is None:
        raise InputError("visibility needs the image size: Intrinsics(..., width, height)")
    p = np.asarray(points_cam, dtype=float)
    if p.shape[-1:] != (3,):
        raise InputError(f"points must have shape (..., 3), got {p.shape}")
    z = p[..., 2]
    front = z > 0
    safe_z = np.where(front, z, 1.0)
    u = intrinsics.fx * p[..., 0] / safe_z + intrinsics.cx
    v = intrinsics.fy * p[..., 1] / safe_z + intrinsics.cy
    lo = margin_px - 0.5
    inside = (u >= lo) & (v >= lo)
    inside &= (u <= intrinsics.width - 0.5 - margin_px) & (v <= intrinsics.height - 0.5 - margin_px)
    return front & inside
