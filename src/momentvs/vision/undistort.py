"""Moments of the ideal (pinhole) image from the pixels of a camera with lens distortion.

A distorted lens images the target's straight edges as curves; the moments, features and
interaction matrices of momentvs (Chaumette 2004) are those of the *ideal* image, in
normalized coordinates (x, y) = (X/Z, Y/Z). Two ways of removing the distortion from a
mask or a coverage image (``PipelineConfig(undistort=...)``):

``"map"`` (the default)
    Each pixel is weighted by the undistortion map: its centre goes to its ideal position
    (x, y) (:meth:`~momentvs.camera.Intrinsics.undistort_pixels`), its area to
    |det J| / (fx fy) with J = d(ideal)/d(distorted) = inv(d distort / d(x, y)), and with
    ``pixel="area"`` the second-order term of the integral of x^i y^j over the pixel's
    (locally affine) image, 1/2 tr(H Sigma) with Sigma = J diag(1/12 fx^2, 1/12 fy^2) J^T the
    covariance of a uniform pixel. m_ij = sum_p w_p A_p (x_p^i y_p^j + that term). The map is
    computed once per camera, in bands of rows, where targets are seen.
``"contour"``
    The region's boundary is found in the pixels and undistorted, and its moments are taken
    by Green's theorem (m_ij = 1/(i+1) closed-integral of x^(i+1) y^j dy, exact on each
    undistorted straight piece by Gauss-Legendre): for a binary mask the boundary of its pixel
    squares (crack edges), for a coverage image its 0.5 iso-contour (marching squares,
    Lorensen & Cline 1987; saddles resolved by the cell's mean). The pieces need no ordering:
    every piece is oriented with the region on its left, so the sum over them is the sum
    over the closed outlines (holes included).
``"none"``
    The distortion is ignored (the pinhole moments of the distorted image): the baseline.

Measured (``benchmarks/bench_distortion.py``, the ``pin`` at 640x480 through k1 = -0.25, k2 =
0.08, p1 = 1e-3, p2 = -5e-4, k3 = -0.01, six views from the centre to the corners, against the
exact moments of the ideal polygon, :func:`momentvs.sim.truth.exact_moments`; ignoring the
lens misses by 18 % and 16 px): on clean coverage frames ``map`` is within 7e-4 % (m00) and
4e-4 px (centroid), the accuracy of a pinhole camera's own coverage moments, ``contour``
within 0.016 % and 0.024 px; on binary masks both give the pixel squares' moments (0.09 %,
0.18 px). On realistic frames (noise, blur, shading) ``map`` is within 0.010 px and
``contour`` 0.017 px (``make bench``; 0.19 and 0.08 px while the coverage image read the
colours as their means, whose shift under the shading the iso-contour felt less). ``map`` is
the default: it removes the lens to the pinhole pipeline's accuracy, and
costs less (1.0 against 1.4 ms a frame).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from momentvs.camera import Intrinsics
from momentvs.errors import InputError
from momentvs.moments import Moments, _check_order, _from_local, order_mask

__all__ = [
    "UNDISTORT_METHODS",
    "contour_moments",
    "crack_segments",
    "iso_segments",
    "lens_map",
    "map_moments",
    "segment_moments",
    "undistorted_moments",
]

UNDISTORT_METHODS = ("map", "contour", "none")
_BAND = 16  # rows of the undistortion map computed at a time


# ---------------------------------------------------------------------------------------------
# The per-pixel undistortion map (method "map")


class LensMap:
    """The undistortion map of a ``height`` x ``width`` frame, computed band by band of rows
    on first use: per pixel the ideal centre (x, y), the area A and the covariance terms
    (Sxx, Sxy, Syy) of its image (module docstring)."""

    def __init__(self, K: Intrinsics, height: int, width: int):
        self.K, self.height, self.width = K, int(height), int(width)
        shape = (self.height, self.width)
        self.x, self.y, self.area = np.empty(shape), np.empty(shape), np.empty(shape)
        self.cov = np.empty(shape + (3,))
        self._done = np.zeros(-(-self.height // _BAND), bool)
        self._u = np.arange(self.width, dtype=float)

    def ensure(self, u0: int, v0: int, u1: int, v1: int) -> None:
        """Fill the map over the pixels u0..u1-1, v0..v1-1 (the bands of rows they touch)."""
        if not (0 <= u0 <= u1 <= self.width and 0 <= v0 <= v1 <= self.height):
            raise InputError(
                f"block ({u0}, {v0}, {u1}, {v1}) lies outside the {self.width}x{self.height} frame"
            )
        for b in range(v0 // _BAND, -(-v1 // _BAND)):
            if not self._done[b]:
                self._fill(b)

    def _fill(self, b: int) -> None:
        K = self.K
        r0, r1 = b * _BAND, min((b + 1) * _BAND, self.height)
        vv = np.arange(r0, r1, dtype=float)
        uv = np.stack(np.broadcast_arrays(self._u[None, :], vv[:, None]), -1)
        xy = K.undistort_pixels(uv)
        J = K.distort_jacobian(xy)
        a, b_, c, d = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
        det = a * d - b_ * c
        # inverse Jacobian (ideal <- distorted), its columns scaled by the pixel's sides
        i00, i01, i10, i11 = d / det, -b_ / det, -c / det, a / det
        sx, sy = 1.0 / (12.0 * K.fx**2), 1.0 / (12.0 * K.fy**2)
        self.x[r0:r1], self.y[r0:r1] = xy[..., 0], xy[..., 1]
        self.area[r0:r1] = 1.0 / (np.abs(det) * K.fx * K.fy)
        self.cov[r0:r1, :, 0] = i00 * i00 * sx + i01 * i01 * sy
        self.cov[r0:r1, :, 1] = i00 * i10 * sx + i01 * i11 * sy
        self.cov[r0:r1, :, 2] = i10 * i10 * sx + i11 * i11 * sy
        self._done[b] = True


@lru_cache(maxsize=4)
def lens_map(K: Intrinsics, height: int, width: int) -> LensMap:
    """The (shared, lazily filled) :class:`LensMap` of camera ``K`` for a frame size."""
    return LensMap(K, height, width)


def _frame_size(K: Intrinsics) -> tuple[int, int]:
    if K.width is None or K.height is None:
        raise InputError("a camera with lens distortion needs its image size (width, height)")
    return int(K.height), int(K.width)


def _check_weights(weights, what: str = "weights") -> np.ndarray:
    w = np.asarray(weights)
    if w.ndim != 2 or w.dtype.kind not in "biuf":
        raise InputError(f"{what} must be a numeric 2-D (H, W) array, got {w.dtype} {w.shape}")
    return w


def map_moments(weights, u0: int, v0: int, K: Intrinsics, order: int = 5,
                pixel: str = "area") -> Moments:  # fmt: skip
    """Ideal-image moments of the block ``weights`` (H, W) whose pixel (0, 0) is frame pixel
    (u0, v0), by the undistortion map (method "map" of the module docstring).

    ``weights``: each pixel's share of the object (a coverage image, or a 0/1 or 0/255 mask:
    integer masks count their nonzero pixels as 1). ``pixel``: "area" (with the second-order
    term) or "point" (the pixel's centre times its area).
    """
    order = _check_order(order)
    w = _check_weights(weights)
    if w.dtype.kind in "biu":
        w = w != 0
    w = w.astype(float, copy=False)
    if not np.all(np.isfinite(w)) or w.min(initial=0.0) < 0:
        raise InputError("weights must be finite and >= 0")
    height, width = _frame_size(K)
    hb, wb = w.shape
    lm = lens_map(K, height, width)
    lm.ensure(u0, v0, u0 + wb, v0 + hb)
    r, c = np.nonzero(w)
    if not len(r):
        raise InputError("empty coverage: every weight is zero")
    at = (r + v0) * width + (c + u0)  # flat indices into the frame's map
    wa = w[r, c] * lm.area.ravel()[at]
    centre = (v0 + hb // 2) * width + u0 + wb // 2
    ox, oy = float(lm.x.ravel()[centre]), float(lm.y.ravel()[centre])
    n = order + 1
    px, py = np.empty((n, len(at))), np.empty((n, len(at)))
    px[0], py[0] = 1.0, 1.0
    px[1] = lm.x.ravel()[at] - ox
    py[1] = lm.y.ravel()[at] - oy
    for i in range(2, n):
        np.multiply(px[i - 1], px[1], out=px[i])
        np.multiply(py[i - 1], py[1], out=py[i])
    m = (px * wa) @ py.T
    if pixel == "area":
        cov = lm.cov.reshape(-1, 3)[at] * wa[:, None]
        p = np.arange(n, dtype=float)
        cxx = (px[: n - 2] * cov[:, 0]) @ py.T
        cxy = (px[: n - 1] * cov[:, 1]) @ py[: n - 1].T
        cyy = (px * cov[:, 2]) @ py[: n - 2].T
        m[2:, :] += 0.5 * (p[2:] * (p[2:] - 1))[:, None] * cxx
        m[1:, 1:] += np.outer(p[1:], p[1:]) * cxy
        m[:, 2:] += 0.5 * (p[2:] * (p[2:] - 1))[None, :] * cyy
    elif pixel != "point":
        raise InputError(f"pixel must be 'area' or 'point', got {pixel!r}")
    return _from_local(m * order_mask(order), ox, oy, order, discrete=False)


# ---------------------------------------------------------------------------------------------
# Boundaries and Green's theorem (method "contour")


def crack_segments(mask) -> tuple[np.ndarray, np.ndarray]:
    """The boundary of the pixel squares of ``mask`` (H, W; nonzero = object) as oriented
    segments (P, Q), each (S, 2) in the mask's pixel coordinates (pixel centres on integers):
    the unit edges between an object pixel and another, the object on the left of P -> Q in
    (x right, y down) coordinates' own orientation (so Green's m00 = closed-integral x dy > 0)."""
    m = np.pad(_check_weights(mask, "mask") != 0, 1)
    # horizontal cracks: between rows r - 1 and r of the padded mask, at column c
    r, c = np.nonzero(m[1:] != m[:-1])
    below = m[1:][r, c]  # the object is below the crack (larger y): run left to right
    y = r + 0.5 - 1.0
    xa, xb = c - 0.5 - 1.0, c + 0.5 - 1.0
    ph = np.stack([np.where(below, xa, xb), y], 1)
    qh = np.stack([np.where(below, xb, xa), y], 1)
    r, c = np.nonzero(m[:, 1:] != m[:, :-1])
    right = m[:, 1:][r, c]  # the object is right of the crack: run bottom to top
    x = c + 0.5 - 1.0
    ya, yb = r - 0.5 - 1.0, r + 0.5 - 1.0
    pv = np.stack([x, np.where(right, yb, ya)], 1)
    qv = np.stack([x, np.where(right, ya, yb)], 1)
    return np.concatenate([ph, pv]), np.concatenate([qh, qv])


# marching squares: corners 0..3 = top-left, top-right, bottom-right, bottom-left of a cell of
# four pixel centres; edges 0..3 = top, right, bottom, left. Per case (bit k: corner k inside),
# the segments as (edge, edge, a corner on one side); saddles (5, 10) depend on the cell mean.
_CORNER_EDGES = {0: (3, 0), 1: (0, 1), 2: (1, 2), 3: (2, 3)}
_CASES: dict[int, list[tuple[int, int, int]]] = {}
for _case in range(1, 15):
    _inside = [(_case >> k) & 1 for k in range(4)]
    if _case in (5, 10):
        continue
    if sum(_inside) in (1, 3):  # one corner differs from the other three: cut it off
        _k = _inside.index(1) if sum(_inside) == 1 else _inside.index(0)
        _CASES[_case] = [(*_CORNER_EDGES[_k], _k)]
    else:  # two adjacent corners: a segment across the cell
        _k = _inside.index(1)
        _CASES[_case] = [((3, 1) if _case in (3, 12) else (0, 2)) + (_k,)]
_SADDLES = {  # (mean inside?) -> the corners cut off, each by its own segment
    (5, True): (1, 3), (5, False): (0, 2), (10, True): (0, 2), (10, False): (1, 3),
}  # fmt: skip


def iso_segments(image, level: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The ``level`` iso-contour of ``image`` (H, W) by marching squares on the pixel centres,
    as oriented segments (P, Q), each (S, 2) in pixel coordinates, the region ``image > level``
    on the left (as :func:`crack_segments`); the image is padded with zeros so that every
    contour closes. Crossings are interpolated linearly along the cell edges."""
    c = np.pad(_check_weights(image, "image").astype(float), 1)
    inside = c > level
    a, b = inside[:-1, :-1], inside[:-1, 1:]  # corners of every cell: TL, TR, BR, BL
    d, e = inside[1:, 1:], inside[1:, :-1]
    case = a.astype(np.int64) | (b << 1) | (d << 2) | (e << 3)
    rows, cols = np.nonzero((case != 0) & (case != 15))
    if not len(rows):
        return np.zeros((0, 2)), np.zeros((0, 2))
    k = case[rows, cols]
    va, vb = c[rows, cols], c[rows, cols + 1]
    vd, ve = c[rows + 1, cols + 1], c[rows + 1, cols]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = [(level - va) / (vb - va), (level - vb) / (vd - vb),
             (level - ve) / (vd - ve), (level - va) / (ve - va)]  # fmt: skip
    u, v = cols - 1.0, rows - 1.0  # the top-left corner's pixel, unpadded
    edge_pts = np.stack(
        [
            np.stack([u + t[0], v], 1),
            np.stack([u + 1.0, v + t[1]], 1),
            np.stack([u + t[2], v + 1.0], 1),
            np.stack([u, v + t[3]], 1),
        ]
    )  # fmt: skip  (edge, cell, 2)
    corner_pts = np.stack([np.stack([u, v], 1), np.stack([u + 1.0, v], 1),
                           np.stack([u + 1.0, v + 1.0], 1), np.stack([u, v + 1.0], 1)])  # fmt: skip
    corner_in = np.stack([a[rows, cols], b[rows, cols], d[rows, cols], e[rows, cols]])
    mean_in = (va + vb + vd + ve) / 4.0 > level
    sel_cell, sel_e0, sel_e1, sel_k = [], [], [], []
    for kk, segs in _CASES.items():
        where = np.flatnonzero(k == kk)
        for e0, e1, corner in segs:
            sel_cell.append(where)
            sel_e0.append(np.full(len(where), e0))
            sel_e1.append(np.full(len(where), e1))
            sel_k.append(np.full(len(where), corner))
    for (kk, mean), corners in _SADDLES.items():
        where = np.flatnonzero((k == kk) & (mean_in == mean))
        for corner in corners:
            e0, e1 = _CORNER_EDGES[corner]
            sel_cell.append(where)
            sel_e0.append(np.full(len(where), e0))
            sel_e1.append(np.full(len(where), e1))
            sel_k.append(np.full(len(where), corner))
    cell = np.concatenate(sel_cell)
    e0, e1, kc = np.concatenate(sel_e0), np.concatenate(sel_e1), np.concatenate(sel_k)
    P, Q, C = edge_pts[e0, cell], edge_pts[e1, cell], corner_pts[kc, cell]
    s = (Q[:, 0] - P[:, 0]) * (C[:, 1] - P[:, 1]) - (Q[:, 1] - P[:, 1]) * (C[:, 0] - P[:, 0])
    swap = (s > 0) != corner_in[kc, cell]  # an inside corner belongs on the left
    P2 = np.where(swap[:, None], Q, P)
    Q2 = np.where(swap[:, None], P, Q)
    return P2, Q2


@lru_cache(maxsize=8)
def _gauss(order: int) -> tuple[np.ndarray, np.ndarray]:
    nodes, weights = np.polynomial.legendre.leggauss((order + 3) // 2)
    return (nodes + 1.0) / 2.0, weights / 2.0


def segment_moments(P, Q, order: int = 5) -> Moments:
    """Moments of the region bounded by the oriented segments P -> Q (each (S, 2), in any
    order, region on the left), by Green's theorem: m_ij = 1/(i+1) sum over segments of the
    integral of x^(i+1) y^j dy, exact on each straight segment (Gauss-Legendre)."""
    order = _check_order(order)
    P, Q = np.asarray(P, dtype=float), np.asarray(Q, dtype=float)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 2 or not len(P):
        raise InputError(f"segments must be two (S, 2) arrays, got {P.shape} and {Q.shape}")
    origin = 0.5 * (P + Q).mean(axis=0)
    a, d = P - origin, Q - P
    nodes, gw = _gauss(order)
    x = (a[:, 0, None] + d[:, 0, None] * nodes).ravel()
    y = (a[:, 1, None] + d[:, 1, None] * nodes).ravel()
    wy = (d[:, 1, None] * gw).ravel()
    n = order + 1
    xp = np.cumprod(np.column_stack([x] * n), axis=1) / np.arange(1, n + 1)  # x^(i+1)/(i+1)
    yp = np.cumprod(np.column_stack([np.ones_like(y)] + [y] * order), axis=1)
    m = (xp * wy[:, None]).T @ yp * order_mask(order)
    if not m[0, 0] > 0:
        raise InputError("the boundary encloses no area (segments not oriented or not closed)")
    return _from_local(m, float(origin[0]), float(origin[1]), order, discrete=False)


def contour_moments(weights, u0: int, v0: int, K: Intrinsics, order: int = 5,
                    binary: bool = False) -> Moments:  # fmt: skip
    """Ideal-image moments of the block ``weights`` at frame pixel (u0, v0) by its undistorted
    boundary (method "contour"): the crack edges of a mask (``binary``, nonzero = object) or
    the 0.5 iso-contour of a coverage image, undistorted point by point (Newton), then
    :func:`segment_moments`."""
    w = _check_weights(weights)
    P, Q = crack_segments(w) if binary else iso_segments(w, 0.5)
    if not len(P):
        raise InputError("empty coverage: no boundary in the block")
    # every end is shared by two segments; undistorting them all beats finding the distinct ones
    ideal = K.undistort_pixels(np.concatenate([P, Q]) + (u0, v0))
    return segment_moments(ideal[: len(P)], ideal[len(P) :], order)


def undistorted_moments(weights, u0: int, v0: int, K: Intrinsics, method: str = "map",
                        order: int = 5, pixel: str = "area",
                        binary: bool = False) -> Moments:  # fmt: skip
    """The pipeline's hook: :func:`map_moments` or :func:`contour_moments` by ``method``."""
    if method == "map":
        return map_moments(weights, u0, v0, K, order, pixel)
    if method == "contour":
        return contour_moments(weights, u0, v0, K, order, binary)
    raise InputError(f"undistort must be one of {', '.join(UNDISTORT_METHODS[:2])}, got {method!r}")
