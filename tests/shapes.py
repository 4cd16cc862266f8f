"""Test scenes: random non-symmetric polygons, tilted planes, camera motion (eq. 2.10)."""

from __future__ import annotations

import numpy as np

from momentvs.camera import plane_coefficients, project


def random_star_polygons(n, v, seed=0, radius=(0.5, 1.0)):
    """n simple, star-shaped, generically non-symmetric polygons with v vertices: (n, v, 2)."""
    rng = np.random.default_rng(seed)
    gaps = rng.uniform(0.3, 1.0, (n, v))
    ang = np.cumsum(gaps, axis=1) / gaps.sum(axis=1, keepdims=True) * 2 * np.pi
    ang += rng.uniform(0, 2 * np.pi, (n, 1))
    r = rng.uniform(*radius, (n, v))
    return np.stack([r * np.cos(ang), r * np.sin(ang)], -1)


def rasterize(poly_px, width, height):
    """Pixels whose centres lie inside the polygon (even-odd rule, exact for the centres)."""
    poly = np.asarray(poly_px, dtype=float)
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    inside = np.zeros((height, width), bool)
    for (x0, y0), (x1, y1) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if y0 == y1:
            continue
        crosses = (y0 <= v) != (y1 <= v)
        x_at = x0 + (v - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (u < x_at)
    return inside


def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def random_scenes(n, v=10, seed=0, tilt=0.6):
    """n planar polygons (target frame z = 0, metres) seen by random tilted cameras.

    Returns the vertices in the camera frame (n, v, 3) and the plane normals (n, 3).
    """
    rng = np.random.default_rng(seed)
    outline = random_star_polygons(n, v, seed=seed + 1000, radius=(0.02, 0.05))
    pts = np.concatenate([outline, np.zeros((n, v, 1))], axis=-1)
    P = np.empty_like(pts)
    normals = np.empty((n, 3))
    for k in range(n):
        R = (
            _rot(0, rng.uniform(-tilt, tilt))
            @ _rot(1, rng.uniform(-tilt, tilt))
            @ _rot(2, rng.uniform(-np.pi, np.pi))
        )
        t = np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), rng.uniform(0.2, 0.6)])
        P[k] = pts[k] @ R.T + t
        normals[k] = R[:, 2]
    return P, normals


def image_of(P, normals):
    """Normalized image polygons and (A, B, C) planes of camera-frame planar polygons."""
    return project(P), plane_coefficients(normals, P[..., 0, :])


def point_velocity(P, screw):
    """Eq. 2.10: Xdot = -v - w x X for a camera moving with screw (v, w)."""
    v, w = screw[..., None, :3], screw[..., None, 3:]
    return -v - np.cross(w, P)


def random_screws(n, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, 6))
    s[:, :3] *= 0.1
    return s
