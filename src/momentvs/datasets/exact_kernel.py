"""Compiled (numba) kernels of the exact data-set path (``dataset generate --exact``, thesis 3.4).

This module imports numba: :mod:`.dataset` imports it only when the exact path runs, so that
importing momentvs stays cheap. It computes, per sample, what the numpy reference
(:meth:`PoseSampler.sample <momentvs.datasets.sampler.PoseSampler.sample>` then
:func:`momentvs.datasets.generate.exact_samples`) computes, with the same operations in the same
order, fused into one pass over the samples:

* :func:`sample_exact`: steps 1-5 of :mod:`.sampler`. The random numbers are drawn by the
  caller's numpy ``Generator`` with the reference's calls, block sizes and order, so both paths
  see the same numbers; the kernel then builds the look-at frame (eqs. 3.3-3.8), the tilt
  limits, ``Rz(theta) Rx(a_x) Ry(a_y)``, the target in the camera frame, and projects the
  outline; the projection gives the 10 px in-view test (step 5) and the fields below, which
  go straight to the accepted candidate's row of the result (the 2-3 % rejected candidates
  cost their projection and moments, no copy of the accepted ones follows).
* :func:`exact_fields`: for given poses, the outline projected to normalized image
  coordinates (eq. 2.8), its raw moments about the vertex mean by Green's theorem (each edge
  (a, b) closes the triangle (0, a, b); the order-k moments are the coefficients of
  ``det(a, b) h_k(A, B)``, ``h_k = A h_(k-1) + B^k``, as in
  :func:`momentvs.moments.polygon_moments`), moved to the image origin (``m``, eq. 2.15) and to
  the centroid (``mu``, eq. 2.16) by the binomial theorem; the plane ``(A, B, C)`` of eq. 2.29,
  the thesis pose (mm, deg), the area in pixels and the reason code.

The order is fixed at 5 (the data sets' ``ORDER``). Samples are lane-blocked (``_L`` side by
side, the innermost loops over the lanes vectorize) and independent, so the result does not
depend on the number of threads: the kernels run in the calling thread with the GIL released,
on contiguous ranges of a block side by side (the generator runs one thread per chunk).
Results agree with the numpy reference to rounding (its matrix products go through BLAS,
which may fuse multiply-adds).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numba
import numpy as np

from momentvs.datasets.sampler import _BLOCK as _SAMPLER_BLOCK
from momentvs.datasets.sampler import UP
from momentvs.errors import InputError

__all__ = ["ORDER", "default_threads", "empty_outputs", "exact_fields", "sample_exact"]

ORDER = 5
_N = ORDER + 1
_opts = {"cache": True, "nogil": True, "error_model": "numpy"}
_jit = numba.njit(**_opts)

# error flags of exact_fields (raised as InputError by the wrapper)
_ERR_PLANE = 1  # the target plane passes through the camera centre
_ERR_AREA = 2  # the projected outline has zero area


def _local_scale() -> np.ndarray:
    """``k! / (k + 2)! / C(k, p)`` at ``[p, k - p]``: Green's integrals -> moments."""
    s = np.zeros((_N, _N))
    s[0, 0] = 0.5
    for k in range(1, ORDER + 1):
        scale = math.factorial(k) / math.factorial(k + 2)
        for p in range(k + 1):
            s[p, k - p] = scale / math.comb(k, p)
    return s


def _binomials() -> np.ndarray:
    return np.array([[math.comb(p, k) if k <= p else 0 for k in range(_N)] for p in range(_N)],
                    dtype=float)  # fmt: skip


_SCALE = _local_scale()
_BINOM = _binomials()


# ---------------------------------------------------------------------------------------------
# Per-sample (scalar) pieces


@_jit
def _camera_from_target(T, Tt, Rc, tc):
    """``T_cam_target = T^-1 Tt`` of a rigid ``T`` (world <- camera): rotation and origin."""
    for i in range(3):
        pi_ = -(T[0, i] * T[0, 3] + T[1, i] * T[1, 3] + T[2, i] * T[2, 3])  # -R^T p
        for j in range(3):
            Rc[i, j] = T[0, i] * Tt[0, j] + T[1, i] * Tt[1, j] + T[2, i] * Tt[2, j]
        tc[i] = (T[0, i] * Tt[0, 3] + T[1, i] * Tt[1, 3] + T[2, i] * Tt[2, 3]) + pi_


@_jit
def _look_at_pose(c, th, ux, uy, centre, up, lim, T, M):
    """Steps 1-4 of the sampler for one candidate: ``look_at(c) Rz(th) Rx(a_x) Ry(a_y)`` into T."""
    # look-at (geometry.look_at_rotation, eqs. 3.3-3.7): F' = (x_o - x_c) / |x_o - x_c|
    d0, d1, d2 = centre[0] - c[0], centre[1] - c[1], centre[2] - c[2]
    dn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    f0, f1, f2 = d0 / dn, d1 / dn, d2 / dn
    s = up[0] * f0 + up[1] * f1 + up[2] * f2
    u0, u1, u2 = up[0] - s * f0, up[1] - s * f1, up[2] - s * f2  # U' (eq. 3.5)
    un = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if un < 1e-12:
        u0, u1, u2 = 0.0, 0.0, 1.0  # eq. 3.3's F = e_z fallback
    else:
        u0, u1, u2 = u0 / un, u1 / un, u2 / un
    v0, v1, v2 = u1 * f2 - u2 * f1, u2 * f0 - u0 * f2, u0 * f1 - u1 * f0  # V' = U' x F' (3.6)
    # tilt limits, linear in the distance between near and far, clamped (np.interp)
    near, far = lim[0], lim[1]
    if dn <= near:
        lx, ly = lim[2], lim[4]
    elif dn >= far:
        lx, ly = lim[3], lim[5]
    else:
        lx = (lim[3] - lim[2]) / (far - near) * (dn - near) + lim[2]
        ly = (lim[5] - lim[4]) / (far - near) * (dn - near) + lim[4]
    ax, ay = ux * lx, uy * ly
    ct, st = math.cos(th), math.sin(th)
    cx_, sx_ = math.cos(ax), math.sin(ax)
    cy_, sy_ = math.cos(ay), math.sin(ay)
    # Rz(th) Rx(ax)
    a00, a01, a02 = ct, -st * cx_, st * sx_
    a10, a11, a12 = st, ct * cx_, -ct * sx_
    a20, a21, a22 = 0.0, sx_, cx_
    # (Rz Rx) Ry, Ry = [[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]
    M[0, 0], M[0, 1], M[0, 2] = a00 * cy_ - a02 * sy_, a01, a00 * sy_ + a02 * cy_
    M[1, 0], M[1, 1], M[1, 2] = a10 * cy_ - a12 * sy_, a11, a10 * sy_ + a12 * cy_
    M[2, 0], M[2, 1], M[2, 2] = a20 * cy_ - a22 * sy_, a21, a20 * sy_ + a22 * cy_
    # R = R_la M, the columns of R_la being V', U', F' (eq. 3.8)
    for i in range(3):
        li0 = v0 if i == 0 else (v1 if i == 1 else v2)
        li1 = u0 if i == 0 else (u1 if i == 1 else u2)
        li2 = f0 if i == 0 else (f1 if i == 1 else f2)
        for j in range(3):
            T[i, j] = li0 * M[0, j] + li1 * M[1, j] + li2 * M[2, j]
        T[i, 3] = c[i]
        T[3, i] = 0.0
    T[3, 3] = 1.0


@_jit
def _pymod(a, b):
    """``a mod b`` with the sign of ``b`` (numpy's and Python's modulo), ``b > 0``."""
    r = np.fmod(a, b)
    if r < 0.0:
        r += b
    return r


@_jit
def _thesis_pose(T, out):
    """geometry.pose_to_thesis of one transform: mm and degrees, rx in [0, 360)."""
    r02 = min(max(T[0, 2], -1.0), 1.0)
    cb = math.hypot(T[0, 0], T[0, 1])
    ry = math.atan2(r02, cb)
    rx = math.atan2(-T[1, 2], T[2, 2])
    rz = math.atan2(-T[0, 1], T[0, 0])
    if cb < 1e-9:  # gimbal lock: all of the rotation goes to rx
        sgn = 1.0 if r02 >= 0 else -1.0
        rx = math.atan2(sgn * T[1, 0], T[1, 1])
        rz = 0.0
        ry = sgn * np.pi / 2
    deg = 180.0 / np.pi
    for i in range(3):
        out[i] = T[i, 3] * 1000.0
    r = _pymod((np.pi - _pymod(np.pi - rx, 2.0 * np.pi)) * deg, 360.0)  # wrap, then [0, 360)
    out[3] = 0.0 if r >= 360.0 - 1e-12 else r
    out[4] = ry * deg
    out[5] = (np.pi - _pymod(np.pi - rz, 2.0 * np.pi)) * deg


# ---------------------------------------------------------------------------------------------
# Lane-blocked pieces: _L samples side by side, the innermost loops run over the lanes (SIMD)

_L = 32  # lanes per block
_NC = (ORDER + 1) * (ORDER + 2) // 2  # moments of order <= 5


# Each lane array is 1-D with rows of _L: element (r, j) at r * _L + j. Constant strides and
# few distinct arrays per loop let LLVM vectorize the lane loops (4 doubles with AVX2).
_R_OX, _R_OY, _R_OK, _R_DX, _R_DY, _R_SG = range(6)  # rows of the per-lane scalars S


@_jit
def _lane_params(Rc, tc, P, j, nl):
    """The columns r1, r2 and t of ``T_cam_target`` into lane ``j`` of ``P`` (9 rows)."""
    P[0 * nl + j], P[1 * nl + j], P[2 * nl + j] = Rc[0, 0], Rc[0, 1], tc[0]
    P[3 * nl + j], P[4 * nl + j], P[5 * nl + j] = Rc[1, 0], Rc[1, 1], tc[1]
    P[6 * nl + j], P[7 * nl + j], P[8 * nl + j] = Rc[2, 0], Rc[2, 1], tc[2]


@_jit
def _project_lanes(P, outline, cam, XY, S, nl):
    """Outline (z = 0 plane) seen from the lanes' poses ``P``: normalized x, y (eq. 2.8) in rows
    ``2 v``, ``2 v + 1`` of ``XY``, their sums in rows ``_R_OX``, ``_R_OY`` of ``S`` and in
    row ``_R_OK`` the number of vertices behind the camera or less than ``margin`` px inside.
    """
    fx, fy, cx, cy, lo, hi_u, hi_v = cam[0], cam[1], cam[2], cam[3], cam[4], cam[5], cam[6]
    nv = outline.shape[0]
    for j in range(nl):
        S[_R_OX * nl + j] = 0.0
        S[_R_OY * nl + j] = 0.0
        S[_R_OK * nl + j] = 0.0
    for v in range(nv):  # three simple passes vectorize, one fused pass does not
        px, py = outline[v, 0], outline[v, 1]
        rx, ry = 2 * v * nl, (2 * v + 1) * nl
        for j in range(nl):
            Xc = P[0 * nl + j] * px + P[1 * nl + j] * py + P[2 * nl + j]
            Yc = P[3 * nl + j] * px + P[4 * nl + j] * py + P[5 * nl + j]
            Zc = P[6 * nl + j] * px + P[7 * nl + j] * py + P[8 * nl + j]
            XY[rx + j] = Xc / Zc
            XY[ry + j] = Yc / Zc
            S[_R_OK * nl + j] += Zc <= 0.0
    for v in range(nv):
        rx, ry = 2 * v * nl, (2 * v + 1) * nl
        for j in range(nl):
            u = XY[rx + j] * fx + cx
            w = XY[ry + j] * fy + cy
            # NaN (a vertex at Z = 0) compares false: counted by the Z test above
            S[_R_OK * nl + j] += (u < lo) | (w < lo) | (u > hi_u) | (w > hi_v)
    for v in range(nv):
        rx, ry = 2 * v * nl, (2 * v + 1) * nl
        for j in range(nl):
            S[_R_OX * nl + j] += XY[rx + j]
            S[_R_OY * nl + j] += XY[ry + j]


@_jit
def _green_lanes(XY, nv, acc, nl):
    """Green's theorem sums (21 rows) over the edges (a, b) of the lanes' polygons ``XY``.

    Row ``k (k + 1) / 2 + p`` sums the coefficient of ``s^p t^(k - p)`` in
    ``det(a, b) h_k(A, B)``, ``A = a_x s + a_y t``, ``B = b_x s + b_y t``.
    """
    for c in range(_NC * _L):
        acc[c] = 0.0
    for v in range(nv):
        nx = v + 1 if v + 1 < nv else 0
        ra, rb = 2 * v * nl, 2 * nx * nl
        for j in range(nl):
            ax, ay, bx, by = XY[ra + j], XY[ra + nl + j], XY[rb + j], XY[rb + nl + j]
            det = ax * by - bx * ay  # twice the signed area of (0, a, b)
            # det B^k (b..) and det h_k(A, B) = det (A h_(k-1) + B^k) (h..)
            b10 = by * det
            b11 = bx * det
            h10 = (ay * det) + b10
            h11 = (ax * det) + b11
            b20 = by * b10
            b21 = bx * b10 + by * b11
            b22 = bx * b11
            h20 = (ay * h10) + b20
            h21 = (ax * h10 + ay * h11) + b21
            h22 = (ax * h11) + b22
            b30 = by * b20
            b31 = bx * b20 + by * b21
            b32 = bx * b21 + by * b22
            b33 = bx * b22
            h30 = (ay * h20) + b30
            h31 = (ax * h20 + ay * h21) + b31
            h32 = (ax * h21 + ay * h22) + b32
            h33 = (ax * h22) + b33
            b40 = by * b30
            b41 = bx * b30 + by * b31
            b42 = bx * b31 + by * b32
            b43 = bx * b32 + by * b33
            b44 = bx * b33
            h40 = (ay * h30) + b40
            h41 = (ax * h30 + ay * h31) + b41
            h42 = (ax * h31 + ay * h32) + b42
            h43 = (ax * h32 + ay * h33) + b43
            h44 = (ax * h33) + b44
            b50 = by * b40
            b51 = bx * b40 + by * b41
            b52 = bx * b41 + by * b42
            b53 = bx * b42 + by * b43
            b54 = bx * b43 + by * b44
            b55 = bx * b44
            h50 = (ay * h40) + b50
            h51 = (ax * h40 + ay * h41) + b51
            h52 = (ax * h41 + ay * h42) + b52
            h53 = (ax * h42 + ay * h43) + b53
            h54 = (ax * h43 + ay * h44) + b54
            h55 = (ax * h44) + b55
            acc[0 * _L + j] += det
            acc[1 * _L + j] += h10
            acc[2 * _L + j] += h11
            acc[3 * _L + j] += h20
            acc[4 * _L + j] += h21
            acc[5 * _L + j] += h22
            acc[6 * _L + j] += h30
            acc[7 * _L + j] += h31
            acc[8 * _L + j] += h32
            acc[9 * _L + j] += h33
            acc[10 * _L + j] += h40
            acc[11 * _L + j] += h41
            acc[12 * _L + j] += h42
            acc[13 * _L + j] += h43
            acc[14 * _L + j] += h44
            acc[15 * _L + j] += h50
            acc[16 * _L + j] += h51
            acc[17 * _L + j] += h52
            acc[18 * _L + j] += h53
            acc[19 * _L + j] += h54
            acc[20 * _L + j] += h55


@_jit
def _translate_store(mt, S, r1, r2, binom, rows, cnt, dst, w, nl):
    """``dst[rows[j]]`` (6, 6) for the lanes with ``rows[j] >= 0``: their moments ``mt``
    (36 rows) moved by ``(t1, t2)`` = rows ``r1, r2`` of ``S``,
    ``m'_pq = sum_kl C(p, k) C(q, l) t1^(p - k) t2^(q - l) m_kl`` by the binomial theorem, in
    moments._translate_t's order; zero above order 5. ``w``: 48 scratch values."""
    for j in range(cnt):
        r = rows[j]
        if r < 0:
            continue
        w[0], w[1] = 1.0, S[r1 * nl + j]  # powers of t1 in w[0:6], of t2 in w[6:12]
        w[_N], w[_N + 1] = 1.0, S[r2 * nl + j]
        for k in range(2, _N):
            w[k] = w[k - 1] * w[1]
            w[_N + k] = w[_N + k - 1] * w[_N + 1]
        for p in range(_N):  # along x: w[12 + 6 p + q] = sum_k C(p, k) t1^(p - k) m_kq
            for q in range(_N - p):
                t = mt[(p * _N + q) * nl + j]
                for k in range(p):
                    t = t + binom[p, k] * (w[p - k] * mt[(k * _N + q) * nl + j])
                w[2 * _N + p * _N + q] = t
        for p in range(_N):  # along y: sum_l C(q, l) t2^(q - l) w[12 + 6 p + l]
            for q in range(_N):
                if p + q > ORDER:
                    dst[r, p, q] = 0.0
                    continue
                t = w[2 * _N + p * _N + q]
                for k in range(q):
                    t = t + binom[q, k] * (w[_N + q - k] * w[2 * _N + p * _N + k])
                dst[r, p, q] = t


@_jit
def _work(nv, nl):
    """Work arrays of one thread: P, XY, S, acc, loc, tw, Q, rows, Rc, tc."""
    return (np.empty(9 * nl), np.empty(2 * nv * nl), np.empty(8 * nl), np.empty(_NC * nl),
            np.empty(_N * _N * nl), np.empty(2 * _N + _N * _N), np.empty(4 * nl),
            np.empty(nl, np.int64), np.empty((3, 3)), np.empty(3))  # fmt: skip


@_jit
def _block_rows(S, rows, lo, cnt, base, cap, nl):
    """Output rows of the block's lanes: ``lo + j`` when ``cap < 0`` (every lane), else the
    next of ``base, base + 1, ..`` for the lanes in view, -1 for the others and once
    ``cap`` rows are taken. The number of lanes in view."""
    got = 0
    for j in range(cnt):
        if cap < 0:
            rows[j] = lo + j
        elif S[_R_OK * nl + j] == 0.0:
            rows[j] = base + got if got < cap else -1
            got += 1
        else:
            rows[j] = -1
    return got


@_jit
def _exact_block(lo, hi, T, Tt, outline, cam, scale, binom, out, base, cap, W, nl):
    """The exact fields of the poses ``T[lo:hi]`` (at most ``nl``, padded) into the rows
    :func:`_block_rows` gives; ``(error flags of the stored rows, lanes in view)``."""
    T_out, m, mu, plane, pose, area, reason = out
    P, XY, S, acc, loc, tw, Q, rows, Rc, tc = W
    nv = outline.shape[0]
    cnt = hi - lo
    for j in range(nl):
        i = lo + j if j < cnt else lo  # padding lanes repeat sample lo
        _camera_from_target(T[i], Tt, Rc, tc)
        _lane_params(Rc, tc, P, j, nl)
        # plane (A, B, C) = n / (n . t), n the target's z axis in the camera (eq. 2.29)
        d = Rc[0, 2] * tc[0] + Rc[1, 2] * tc[1] + Rc[2, 2] * tc[2]
        for k in range(3):
            Q[k * nl + j] = Rc[k, 2] / d
        Q[3 * nl + j] = d
    _project_lanes(P, outline, cam, XY, S, nl)
    seen = _block_rows(S, rows, lo, cnt, base, cap, nl)
    err = 0
    for j in range(cnt):
        r = rows[j]
        if r >= 0:
            if Q[3 * nl + j] == 0.0:
                err |= _ERR_PLANE
            for k in range(3):
                plane[r, k] = Q[k * nl + j]
            _thesis_pose(T[lo + j], pose[r])
            if T_out.shape[0] > 0:
                T_out[r] = T[lo + j]
    for j in range(nl):  # local origin: the vertex mean (as polygon_moments)
        S[_R_OX * nl + j] = S[_R_OX * nl + j] / nv
        S[_R_OY * nl + j] = S[_R_OY * nl + j] / nv
    for v in range(nv):
        rx, ry = 2 * v * nl, (2 * v + 1) * nl
        for j in range(nl):
            XY[rx + j] = XY[rx + j] - S[_R_OX * nl + j]
            XY[ry + j] = XY[ry + j] - S[_R_OY * nl + j]
    _green_lanes(XY, nv, acc, nl)
    for r in range(_N * _N * nl):
        loc[r] = 0.0
    c = 0
    for k in range(ORDER + 1):
        for p in range(k + 1):
            s = scale[p, k - p]
            r = (p * _N + k - p) * nl
            for j in range(nl):
                loc[r + j] = acc[c * nl + j] * s
            c += 1
    for j in range(nl):  # clockwise outlines give negative Green integrals
        a = loc[j]
        S[_R_SG * nl + j] = 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)
    for r in range(_N * _N):
        for j in range(nl):
            loc[r * nl + j] *= S[_R_SG * nl + j]
    for j in range(nl):
        S[_R_DX * nl + j] = -(loc[_N * nl + j] / loc[j])  # -m10 / m00
        S[_R_DY * nl + j] = -(loc[nl + j] / loc[j])  # -m01 / m00
    _translate_store(loc, S, _R_DX, _R_DY, binom, rows, cnt, mu, tw, nl)  # central (eq. 2.16)
    _translate_store(loc, S, _R_OX, _R_OY, binom, rows, cnt, m, tw, nl)  # raw (eq. 2.15)
    fxy = cam[0] * cam[1]
    for j in range(cnt):
        r = rows[j]
        if r >= 0:
            mu[r, 1, 0] = 0.0
            mu[r, 0, 1] = 0.0
            if S[_R_SG * nl + j] == 0.0:
                err |= _ERR_AREA
            apx = m[r, 0, 0] * fxy
            area[r] = apx
            inside = S[_R_OK * nl + j] == 0.0
            reason[r] = 0 if inside and apx > cam[7] else (1 if inside else 3)
    return err, seen


@_jit
def _kernel(lo, hi, Tt, outline, cam, scale, binom, T, out, base, cap, nl):
    """:func:`_exact_block` over ``lo .. hi``: ``(error flags, lanes in view)``; with
    ``cap >= 0``, at most ``cap`` rows from ``base`` on."""
    W = _work(outline.shape[0], nl)
    err = seen = 0
    for b in range(lo, hi, nl):
        left = max(cap - seen, 0) if cap >= 0 else cap
        e, k = _exact_block(b, min(b + nl, hi), T, Tt, outline, cam, scale, binom, out,
                            base + seen, left, W, nl)  # fmt: skip
        err |= e
        seen += k
    return err, seen


@_jit
def _propose(lo, hi, c, th, ux, uy, centre, up, lim, Tt, outline, cam, scale, binom, T, out,
             base, cap, nl):  # fmt: skip
    """Steps 1-4 of the sampler for candidates ``lo .. hi`` into ``T``, then :func:`_kernel`
    keeps those in view (step 5) from row ``base`` on."""
    M = np.empty((3, 3))
    for i in range(lo, hi):
        _look_at_pose(c[i], th[i], ux[i], uy[i], centre, up, lim, T[i], M)
    return _kernel(lo, hi, Tt, outline, cam, scale, binom, T, out, base, cap, nl)


# ---------------------------------------------------------------------------------------------
# Python entry points

_OUT = ("camera_pose", "m", "mu", "plane", "pose", "area_px", "reason")  # kernel order


def _camera_params(intrinsics, margin_px: float, min_area_px: float) -> np.ndarray:
    """fx, fy, cx, cy, the in-view bounds ``m - 1/2``, ``w - 1/2 - m``, ``h - 1/2 - m``, and
    the smallest valid area [px]."""
    K = intrinsics
    return np.array([K.fx, K.fy, K.cx, K.cy, margin_px - 0.5, K.width - 0.5 - margin_px,
                     K.height - 0.5 - margin_px, min_area_px], dtype=float)  # fmt: skip


def empty_outputs(n: int, camera_pose: bool = True) -> dict[str, np.ndarray]:
    """Uninitialized output arrays of ``n`` samples (``camera_pose`` with 0 rows if not
    ``camera_pose``), to fill with :func:`sample_exact`."""
    out = {"camera_pose": np.empty((n if camera_pose else 0, 4, 4))}
    out.update({
        "m": np.empty((n, _N, _N)),
        "mu": np.empty((n, _N, _N)),
        "plane": np.empty((n, 3)),
        "pose": np.empty((n, 6)),
        "area_px": np.empty(n),
        "reason": np.empty(n, np.uint8),
    })  # fmt: skip
    return out


def _static(sampler, min_area_px: float):
    return (np.ascontiguousarray(sampler.target_pose, dtype=float),
            np.ascontiguousarray(sampler.target.outline, dtype=float),
            _camera_params(sampler.intrinsics, sampler.margin_px, min_area_px), _SCALE,
            _BINOM)  # fmt: skip


def _split(n: int, threads: int) -> list[int]:
    """Bounds of ``0 .. n`` cut into at most ``threads`` ranges that start at a lane block."""
    threads = max(1, min(int(threads), -(-n // _L)))
    return [(k * n // threads) // _L * _L for k in range(threads)] + [n]


def _run(kernel, cuts: list[int], args: list[tuple]) -> list:
    """``kernel(cuts[k], cuts[k + 1], *args[k])`` for every range, side by side (the kernels
    release the GIL): their results in order."""
    if len(cuts) == 2:
        return [kernel(cuts[0], cuts[1], *args[0])]
    with _executor(len(cuts) - 1) as pool:
        futs = [pool.submit(kernel, cuts[k], cuts[k + 1], *a) for k, a in enumerate(args)]
        return [f.result() for f in futs]


@contextmanager
def _executor(threads: int):
    pool = _POOLS.get(threads)
    if pool is None:
        pool = _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="exact")
    yield pool


_POOLS: dict[int, ThreadPoolExecutor] = {}


def default_threads() -> int:
    """The CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def exact_fields(sampler, T_world_cam, min_area_px: float,
                 threads: int | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """Exact fields of given camera poses (n, 4, 4): ``m``, ``mu`` (n, 6, 6), ``plane`` (n, 3),
    ``pose`` (n, 6) mm/deg, ``area_px`` (n,), ``reason`` (n,) u1 (0 ok, 1 area at most
    ``min_area_px``, 3 a vertex out of view): :func:`~momentvs.datasets.generate.exact_samples`
    plus ``pose``. ``threads`` defaults to :func:`default_threads`; it does not change the
    result."""
    T = np.ascontiguousarray(T_world_cam, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"camera poses must have shape (n, 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError("camera poses contain NaN or inf")
    out = empty_outputs(T.shape[0], camera_pose=False)
    dst = tuple(out[k] for k in _OUT)
    cuts = _split(T.shape[0], threads or default_threads())
    args = (*_static(sampler, min_area_px), T, dst, 0, -1, _L)
    res = _run(_kernel, cuts, [args] * (len(cuts) - 1))
    err = 0
    for e, _ in res:
        err |= e
    if err & _ERR_PLANE:
        raise InputError("the plane passes through the camera centre: 1/Z is undefined")
    if err & _ERR_AREA:
        raise InputError("a projected outline has zero area")
    del out["camera_pose"]
    return out


def sample_exact(
    sampler,
    n: int,
    rng: np.random.Generator,
    min_area_px: float,
    threads: int | None = None,
    out: dict[str, np.ndarray] | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray], int]:
    """``n`` accepted poses and their exact fields, fused: ``(T (n, 4, 4), fields, rejected)``.

    Equals ``T, rejected = sampler.sample(n, rng)`` then :func:`exact_fields` ``(sampler, T)``:
    the random numbers are drawn with the reference's calls, block sizes and order; every
    candidate of a block is projected once, and those in view (step 5) get their fields
    written straight to their rows of the result, in order. ``threads`` share each block
    (default :func:`default_threads`; a range after the first writes from its first
    candidate's row on, then moves down by the earlier ranges' rejections); they do not
    change the result. ``out``: arrays of ``n`` rows to fill, with the keys of
    :func:`empty_outputs` (``fields`` holds them but ``camera_pose``).
    """
    if n < 0:
        raise InputError(f"n must be >= 0, got {n}")
    threads = threads or default_threads()
    lim = sampler.limits
    lims = np.array([lim.near_m, lim.far_m, lim.rx_near, lim.rx_far, lim.ry_near, lim.ry_far])
    pre = (np.ascontiguousarray(sampler.centre, dtype=float), np.asarray(UP, dtype=float), lims,
           *_static(sampler, min_area_px), np.empty((_SAMPLER_BLOCK, 4, 4)))  # fmt: skip
    out = empty_outputs(n) if out is None else out
    dst = tuple(out[k] for k in _OUT)
    stage = None
    got = rejected = 0
    while got < n:
        batch = min(_SAMPLER_BLOCK, max(64, int((n - got) * 1.05) + 16))
        c = np.stack([rng.uniform(lo, hi, batch) for lo, hi in sampler.box], axis=1)
        th = np.radians(rng.uniform(*sampler.rz_range_deg, batch))
        ux = rng.uniform(-1.0, 1.0, batch)
        uy = rng.uniform(-1.0, 1.0, batch)
        cuts = _split(batch, threads)
        # the first range writes its rows in place; the others write theirs from the row of
        # their first candidate on (where every candidate fits, else in ``stage``) and are
        # moved down into place afterwards
        room = got + batch <= n
        if len(cuts) > 2 and not room and stage is None:
            stage = tuple(empty_outputs(_SAMPLER_BLOCK)[k] for k in _OUT)
        src = [(dst, got + c0) if room else (stage, c0) for c0 in cuts[:-1]]
        where = [(dst, got, n - got)]
        where += [(*src[k], cuts[k + 1] - cuts[k]) for k in range(1, len(cuts) - 1)]
        res = _run(_propose, cuts, [(c, th, ux, uy, *pre, *w, _L) for w in where])
        if any(e for e, _ in res):  # pragma: no cover - in view: an area and a plane
            raise InputError("a sampled pose gave a degenerate outline")
        rejected += batch - sum(k for _, k in res)
        row = got + min(res[0][1], n - got)
        for k in range(1, len(res)):
            take = min(res[k][1], n - row)
            arrays, first = src[k]
            for a, b in zip(dst, arrays, strict=True):
                a[row : row + take] = b[first : first + take]  # overlaps: numpy buffers
            row += take
        got = row
    fields = dict(out)
    T = fields.pop("camera_pose")
    return T, fields, rejected
