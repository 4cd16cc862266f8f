"""Compiled (numba) refinement of one view's DNN pose: :meth:`~.dnn_refine.Refiner.refine` for
a single pose in one call, for the servo loop and live pose estimation.

The same model as :mod:`.dnn_refine`, evaluated per pose with scalar code: the camera pose
(mm, deg, ``R = Rx Ry Rz``) gives the target in the camera frame, the outline is projected
(eq. 2.8), its moments to order 5 come from Green's theorem about the vertex mean (each edge
(a, b) adds ``det(a, b) h_k(A, B)``, ``h_k = A h_(k-1) + B^k``, as
:func:`momentvs.moments.polygon_moments`), and the features are m00, xg, yg and
``eta_pq = mu_pq / m00^(1 + (p + q) / 2)``. Equal to the batched numpy path to rounding
(tested). This module imports numba; :mod:`.dnn_refine` imports it on first use.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["refine_one"]

_ORDER = 5
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_N = _ORDER + 1
#: C(p, k), and k! / (k + 2)! / C(k, p) at [p, k - p]: Green's sums -> moments
_BINOM = np.array([[math.comb(p, k) for k in range(_N)] for p in range(_N)], dtype=float)
_SCALE = np.array([[math.factorial(p + q) / math.factorial(p + q + 2) / math.comb(p + q, p)
                    for q in range(_N)] for p in range(_N)])  # fmt: skip


@_jit
def _features(pose, outline, Tt, pq, out):
    """Features (m00, xg, yg, eta at ``pq``) of the outline seen from ``pose`` (mm, deg)."""
    d = math.pi / 180.0
    ca, sa = math.cos(pose[3] * d), math.sin(pose[3] * d)
    cb, sb = math.cos(pose[4] * d), math.sin(pose[4] * d)
    cc, sc = math.cos(pose[5] * d), math.sin(pose[5] * d)
    R = np.empty((3, 3))  # Rx(a) Ry(b) Rz(c), the camera in the base frame
    R[0, 0], R[0, 1], R[0, 2] = cb * cc, -cb * sc, sb
    R[1, 0], R[1, 1], R[1, 2] = ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb
    R[2, 0], R[2, 1], R[2, 2] = sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb
    M = np.empty((3, 3))  # columns 0, 1 of R^T Rt and R^T (tt - t): the target in the camera
    for i in range(3):
        for j in range(2):
            M[i, j] = R[0, i] * Tt[0, j] + R[1, i] * Tt[1, j] + R[2, i] * Tt[2, j]
        M[i, 2] = (R[0, i] * (Tt[0, 3] - pose[0] / 1000.0) + R[1, i] * (Tt[1, 3] - pose[1] / 1000.0)
                   + R[2, i] * (Tt[2, 3] - pose[2] / 1000.0))  # fmt: skip
    nv = outline.shape[0]
    xy = np.empty((nv, 2))
    mx = my = 0.0
    for v in range(nv):
        X, Y = outline[v, 0], outline[v, 1]
        z = M[2, 0] * X + M[2, 1] * Y + M[2, 2]
        xy[v, 0] = (M[0, 0] * X + M[0, 1] * Y + M[0, 2]) / z
        xy[v, 1] = (M[1, 0] * X + M[1, 1] * Y + M[1, 2]) / z
        mx += xy[v, 0]
        my += xy[v, 1]
    mx /= nv
    my /= nv
    n = _ORDER + 1
    acc = np.zeros(21)  # row k (k + 1) / 2 + p: coefficient of s^p t^(k - p), over the edges
    for v in range(nv):
        w = v + 1 if v + 1 < nv else 0
        ax, ay = xy[v, 0] - mx, xy[v, 1] - my
        bx, by = xy[w, 0] - mx, xy[w, 1] - my
        det = ax * by - bx * ay
        # det B^k (b..) and det h_k(A, B) = det (A h_(k-1) + B^k) (h..), k = 1 .. 5
        b10, b11 = by * det, bx * det
        h10, h11 = ay * det + b10, ax * det + b11
        b20, b21, b22 = by * b10, bx * b10 + by * b11, bx * b11
        h20, h21, h22 = ay * h10 + b20, ax * h10 + ay * h11 + b21, ax * h11 + b22
        b30, b31, b32, b33 = by * b20, bx * b20 + by * b21, bx * b21 + by * b22, bx * b22
        h30 = ay * h20 + b30
        h31 = ax * h20 + ay * h21 + b31
        h32 = ax * h21 + ay * h22 + b32
        h33 = ax * h22 + b33
        b40, b41 = by * b30, bx * b30 + by * b31
        b42, b43, b44 = bx * b31 + by * b32, bx * b32 + by * b33, bx * b33
        h40 = ay * h30 + b40
        h41 = ax * h30 + ay * h31 + b41
        h42 = ax * h31 + ay * h32 + b42
        h43 = ax * h32 + ay * h33 + b43
        h44 = ax * h33 + b44
        b50, b51, b52 = by * b40, bx * b40 + by * b41, bx * b41 + by * b42
        b53, b54, b55 = bx * b42 + by * b43, bx * b43 + by * b44, bx * b44
        h50 = ay * h40 + b50
        h51 = ax * h40 + ay * h41 + b51
        h52 = ax * h41 + ay * h42 + b52
        h53 = ax * h42 + ay * h43 + b53
        h54 = ax * h43 + ay * h44 + b54
        h55 = ax * h44 + b55
        acc[0] += det
        acc[1] += h10
        acc[2] += h11
        acc[3] += h20
        acc[4] += h21
        acc[5] += h22
        acc[6] += h30
        acc[7] += h31
        acc[8] += h32
        acc[9] += h33
        acc[10] += h40
        acc[11] += h41
        acc[12] += h42
        acc[13] += h43
        acc[14] += h44
        acc[15] += h50
        acc[16] += h51
        acc[17] += h52
        acc[18] += h53
        acc[19] += h54
        acc[20] += h55
    loc = np.zeros((n, n))  # moments about the vertex mean
    c = 0
    for k in range(n):
        for p in range(k + 1):
            loc[p, k - p] = acc[c] * _SCALE[p, k - p]
            c += 1
    if loc[0, 0] < 0.0:  # a clockwise outline
        loc = -loc
    m00 = loc[0, 0]
    cx, cy = loc[1, 0] / m00, loc[0, 1] / m00
    out[0], out[1], out[2] = m00, mx + cx, my + cy
    px, py, ps = np.empty(n), np.empty(n), np.empty(2 * n + 2)  # (-cx)^k, (-cy)^k, m00^(k/2)
    px[0] = py[0] = ps[0] = 1.0
    for k in range(1, n):
        px[k] = px[k - 1] * -cx
        py[k] = py[k - 1] * -cy
    r0 = math.sqrt(m00)
    for k in range(1, 2 * n + 2):
        ps[k] = ps[k - 1] * r0
    for r in range(pq.shape[0]):
        p, q = pq[r, 0], pq[r, 1]
        mu = 0.0
        for i in range(p + 1):
            for j in range(q + 1):
                mu += _BINOM[p, i] * _BINOM[q, j] * px[p - i] * py[q - j] * loc[i, j]
        out[3 + r] = mu / ps[2 + p + q]


@_jit
def refine_one(p0, f, bias, W, P, outline, Tt, pq, steps, iterations):
    """The refined pose (6,) of the network's ``p0`` (6,) and the measured features ``f``:
    Gauss-Newton steps of :mod:`.dnn_refine` (forward-difference Jacobian)."""
    nf = f.shape[0]
    p = p0.copy()
    F = np.empty((7, nf))
    probe = np.empty(6)
    for _ in range(iterations):
        for k in range(7):
            probe[:] = p
            if k > 0:
                probe[k - 1] += steps[k - 1]
            _features(probe, outline, Tt, pq, F[k])
        e = f - bias - F[0]
        r = W @ e
        J = W @ ((F[1:] - F[0]).T / steps)
        H = J.T @ J + P
        g = J.T @ r - P @ (p - p0)
        p = p + np.linalg.solve(H, g)
    p[3] = p[3] % 360.0
    return p
