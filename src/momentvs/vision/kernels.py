"""Compiled (numba) moment kernels of the image pipeline's step 6 (:mod:`.pipeline`).

This module imports numba: the pipeline imports it on its first frame only
(:func:`momentvs.compiled.lazy_kernel`), so that importing :mod:`momentvs.vision` stays cheap.
The kernels are compiled on their first call and cached on disk (``cache=True``).

* :func:`block_moments`: the moments of a binary block, equal to those of
  :func:`momentvs.moments.mask_moments` (its numpy reference);
* :func:`coverage_block_moments`: the moments of the coverage image of a block
  (``PipelineConfig(moments="coverage")``), equal to the pipeline's numpy path.

Both sum, row by row, the x-moments of the row (from a per-column prefix table) times the
row's y-moments, about a local origin near the object (small numbers, little cancellation),
and move the sums to the principal point and the centroid at the end (binomial theorem).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["block_moments", "colour_fit", "coverage_block_moments"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_jit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def _powers(x, n, out):
    """out[i] = x^i, i = 0..n-1."""
    p = 1.0
    for i in range(n):
        out[i] = p
        p *= x


@_jit
def _shift(m, t, n, along_x, out):
    """Moments moved by t along one axis (binomial theorem): out = T(t) m or m T(t)^T."""
    tp = np.empty(n)
    _powers(t, n, tp)
    for p in range(n):
        for q in range(n):
            acc = 0.0
            for k in range(p + 1):
                c = 1.0  # C(p, k)
                for i in range(k):
                    c = c * (p - i) / (i + 1)
                acc += c * tp[p - k] * (m[k, q] if along_x else m[q, k])
            if along_x:
                out[p, q] = acc
            else:
                out[q, p] = acc


@_jit_inline
def _column_table(width, u0, ox, fx, cx, point, n, inv):
    """F[c, i]: the x-moments of order i of columns 0 .. c - 1 (c = 0 .. width), so a run of
    columns a .. b - 1 adds F[b] - F[a]. Area pixels: the antiderivative x^(i+1) / (i+1) at
    the left edge of column c (exact); point pixels: prefix sums of hx x_c^i at the centres.
    Column 0 is frame column ``u0``; x is normalized and taken about ``ox``."""
    hx = 1.0 / fx
    xs = (u0 - 0.5 - cx) / fx - ox  # left edge of column 0, local normalized coordinates
    F = np.empty((width + 1, n))
    if point:
        for i in range(n):
            F[0, i] = 0.0
        for c in range(width):
            x = xs + (c + 0.5) * hx
            p = hx
            for i in range(n):
                F[c + 1, i] = F[c, i] + p
                p *= x
    else:
        for c in range(width + 1):
            x = xs + c * hx
            p = x
            for i in range(n):
                F[c, i] = p * inv[i]
                p *= x
    return F


@_jit_inline
def _sum_rows(R, found, v0, fy, cy, oy, point, inv):
    """The sums about the local origin: local[i, j] = sum over the rows v with ``found[v]`` of
    R[v, i] (the row's x-moments) times the row's y-moment of order j, for i + j < n.

    Row v is frame row ``v0 + v``; y is normalized and taken about ``oy``. Area pixels: the
    exact integral over the row's height; point pixels: the height times the centre's power.
    One call per block, after the row scans: called per row, the same helper cost
    :func:`block_moments` 35 % (measured, 25.1 against 18.5 us on a 304x220 block; 60 %
    without ``inline="always"``).
    """
    n = R.shape[1]
    hy = 1.0 / fy
    local = np.zeros((n, n))
    pa = np.empty(n + 1)
    pb = np.empty(n + 1)
    for v in range(R.shape[0]):
        if not found[v]:
            continue
        ya = (v0 + v - 0.5 - cy) / fy - oy
        if point:
            _powers(ya + 0.5 * hy, n, pa)
            for j in range(n):
                pa[j] *= hy
        else:
            _powers(ya, n + 1, pa)
            _powers(ya + hy, n + 1, pb)
            for j in range(n):
                pa[j] = (pb[j + 1] - pa[j + 1]) * inv[j]
        for i in range(n):
            for j in range(n - i):
                local[i, j] += R[v, i] * pa[j]
    return local


@_jit_inline
def _finish(local, ox, oy, n, out):
    """out[0], out[1]: raw moments about the principal point and central moments of the sums
    ``local`` taken about (ox, oy), zero where i + j > n - 1 (``local[0, 0]`` > 0)."""
    m = out[0]
    mu = out[1]
    dx = local[1, 0] / local[0, 0]
    dy = local[0, 1] / local[0, 0]
    tmp = np.empty((n, n))
    _shift(local, ox, n, True, tmp)
    _shift(tmp, oy, n, False, m)
    _shift(local, -dx, n, True, tmp)
    _shift(tmp, -dy, n, False, mu)
    for i in range(n):
        for j in range(n):
            if i + j > n - 1:
                m[i, j] = 0.0
                mu[i, j] = 0.0
    mu[1, 0] = 0.0
    mu[0, 1] = 0.0


@_jit_inline
def _reciprocals(n):
    """1 / (i + 1), i = 0..n."""
    inv = np.empty(n + 1)
    for i in range(n + 1):
        inv[i] = 1.0 / (i + 1)
    return inv


@_jit
def block_moments(rows, words, width, u0, v0, oxp, oyp, fx, fy, cx, cy, point, out):
    """Moments of the nonzero pixels of a 0/255 block, in normalized image coordinates.

    Parameters
    ----------
    rows : (h, W8) uint8, words : (h, W8 / 8) uint64
        The block (C-contiguous, W8 a multiple of 8) and the same memory as words; only columns
        ``0 .. width - 1`` are read. (Without such a layout pass ``words`` of shape (h, 0).)
    u0, v0 : int
        Frame pixel of the block's first column and row.
    oxp, oyp : float
        The local origin (pixels) about which the sums are formed (near the object's centre).
    fx, fy, cx, cy : float
        Intrinsics: x = (u - cx) / fx, y = (v - cy) / fy.
    point : bool
        Pixel model: False for ``"area"`` (each pixel is its square, integrated exactly: a run
        of pixels from edge a to edge b adds (b^(i+1) - a^(i+1)) / (i + 1)), True for
        ``"point"`` (each pixel its centre, weighted by the pixel size).
    out : (2, order + 1, order + 1) float64
        Output: the raw moments about the principal point and the central moments, zero where
        i + j > order (eqs. 2.15-2.16 as :func:`momentvs.moments.mask_moments` computes them);
        all zero for an empty block.

    Each row is read as runs of nonzero pixels, eight pixels at a time where ``words`` is given.
    """
    n = out.shape[1]
    h = rows.shape[0]
    nw = words.shape[1] if words.shape[0] == h else 0
    full = min(nw, width // 8)
    ones = np.uint64(0xFFFFFFFFFFFFFFFF)
    R = np.empty((h, n))  # per row its x-moments (rows with ``found``)
    found = np.zeros(h, np.bool_)
    r = np.empty(n)  # the row's, copied to R[v]: summing into R[v, i] in the scan cost 6 %
    ox = (oxp - cx) / fx
    oy = (oyp - cy) / fy
    inv = _reciprocals(n)
    F = _column_table(width, u0, ox, fx, cx, point, n, inv)
    edges = np.empty(width + 1, np.int64)  # where runs start and end, alternately
    for v in range(h):
        brow = rows[v]
        ne = 0
        inside = False
        for k in range(full):  # eight pixels at a time: only words with an edge are read bytewise
            x = words[v, k]
            if (x == 0 and not inside) or (x == ones and inside):
                continue
            for c in range(8 * k, 8 * k + 8):
                if (brow[c] != 0) != inside:
                    edges[ne] = c
                    ne += 1
                    inside = not inside
        for c in range(8 * full, width):
            if (brow[c] != 0) != inside:
                edges[ne] = c
                ne += 1
                inside = not inside
        if inside:
            edges[ne] = width
            ne += 1
        if ne == 0:
            continue
        found[v] = True
        for i in range(n):
            r[i] = 0.0
        for e in range(0, ne, 2):
            a = edges[e]
            b = edges[e + 1]
            for i in range(n):
                r[i] += F[b, i] - F[a, i]
        for i in range(n):
            R[v, i] = r[i]
    local = _sum_rows(R, found, v0, fy, cy, oy, point, inv)
    out[:] = 0.0
    if local[0, 0] > 0.0:
        _finish(local, ox, oy, n, out)


@_jit
def colour_fit(colour, mask, min_spread, out):
    """The affine colour model ``c(u, v) = c0 + G (u - u0, v - v0)`` of the pixels where
    ``mask`` is set, by least squares: ``out`` (3, 4) gets per channel ``c0, G_u, G_v`` and, in
    row 0 column 3 / row 1 column 3, ``u0, v0`` (block pixel coordinates; row 2 column 3 the
    pixel count). A gradient is left 0 where the determinant of the pixels' position covariance is
    at most ``min_spread`` (px^4: too few pixels, or all in a line)."""
    h, w = mask.shape
    n = 0
    su = sv = suu = suv = svv = 0.0
    sc = np.zeros(3)
    suc = np.zeros(3)
    svc = np.zeros(3)
    for v in range(h):
        for c in range(w):
            if mask[v, c] != 0:
                n += 1
                su += c
                sv += v
                suu += c * c
                suv += c * v
                svv += v * v
                for k in range(3):
                    x = colour[v, c, k]
                    sc[k] += x
                    suc[k] += c * x
                    svc[k] += v * x
    out[:] = 0.0
    out[2, 3] = n
    if n == 0:
        return
    mu, mv = su / n, sv / n
    cuu, cuv, cvv = suu / n - mu * mu, suv / n - mu * mv, svv / n - mv * mv
    det = cuu * cvv - cuv * cuv
    out[0, 3], out[1, 3] = mu, mv
    for k in range(3):
        mk = sc[k] / n
        out[k, 0] = mk
        if det > min_spread:
            a, b = suc[k] / n - mu * mk, svc[k] / n - mv * mk  # cov(c, u), cov(c, v)
            out[k, 1] = (a * cvv - b * cuv) / det
            out[k, 2] = (b * cuu - a * cuv) / det


@_jit
def coverage_block_moments(
    colour, inner, outer, ring, u0, v0, oxp, oyp, fx, fy, cx, cy, point, min_spread, out
):
    """Moments of the coverage image of a block (the pipeline's ``moments="coverage"``).

    ``colour`` (h, w, 3) uint8 and the masks ``inner`` (certainly target), ``outer`` (target or
    its edge band) and ``ring`` (certainly plate), (h, w) uint8, all of one block whose first
    pixel is frame pixel (u0, v0). The target colour t(u, v) and the plate colour p(u, v) are
    affine models (:func:`colour_fit`, ``min_spread``) of the colours over ``inner`` and
    ``ring``, so that a lighting gradient across the target does not move its edge; a band
    pixel of colour c counts its share ``clip((c - p).(t - p) / |t - p|^2, 0, 1)`` (with the
    mean colours where the two models come within 10 levels of each other), an inner pixel 1,
    any other 0. ``out`` and the other arguments as in :func:`block_moments`. Returns False
    (``out`` untouched) when either mask is empty or the mean colours are less than 10 levels
    apart.
    """
    h, w = inner.shape
    tm = np.empty((3, 4))
    pm = np.empty((3, 4))
    colour_fit(colour, inner, min_spread, tm)
    colour_fit(colour, ring, min_spread, pm)
    if tm[2, 3] == 0 or pm[2, 3] == 0:
        return False
    dg = np.empty(3)  # the mean colours' direction and offset: the fallback
    dd = 0.0
    pd = 0.0
    for k in range(3):
        dg[k] = tm[k, 0] - pm[k, 0]
        dd += dg[k] * dg[k]
        pd += pm[k, 0] * dg[k]
    if dd < 100.0:
        return False
    for k in range(3):
        dg[k] /= dd
    off = pd / dd
    d = np.empty(3)
    pl = np.empty(3)
    n = out.shape[1]
    ox = (oxp - cx) / fx
    oy = (oyp - cy) / fy
    inv = _reciprocals(n)
    F = _column_table(w, u0, ox, fx, cx, point, n, inv)
    R = np.empty((h, n))  # per row its x-moments (rows with ``found``), as in block_moments
    found = np.zeros(h, np.bool_)
    r = np.empty(n)
    for v in range(h):
        for i in range(n):
            r[i] = 0.0
        some = False
        c = 0
        while c < w:
            if inner[v, c] != 0:
                a = c
                while c < w and inner[v, c] != 0:
                    c += 1
                for i in range(n):
                    r[i] += F[c, i] - F[a, i]
                some = True
                continue
            if outer[v, c] != 0:
                ld = 0.0
                for k in range(3):
                    pl[k] = pm[k, 0] + pm[k, 1] * (c - pm[0, 3]) + pm[k, 2] * (v - pm[1, 3])
                    tl = tm[k, 0] + tm[k, 1] * (c - tm[0, 3]) + tm[k, 2] * (v - tm[1, 3])
                    d[k] = tl - pl[k]
                    ld += d[k] * d[k]
                if ld >= 100.0:
                    s = 0.0
                    for k in range(3):
                        s += (colour[v, c, k] - pl[k]) * d[k]
                    s /= ld
                else:
                    s = (colour[v, c, 0] * dg[0] + colour[v, c, 1] * dg[1]
                         + colour[v, c, 2] * dg[2] - off)  # fmt: skip
                if s > 0.0:
                    if s > 1.0:
                        s = 1.0
                    some = True
                    for i in range(n):
                        r[i] += s * (F[c + 1, i] - F[c, i])
            c += 1
        found[v] = some
        for i in range(n):
            R[v, i] = r[i]
    local = _sum_rows(R, found, v0, fy, cy, oy, point, inv)
    if local[0, 0] <= 0.0:  # every band pixel read as plate and no interior: nothing
        return False
    out[:] = 0.0
    _finish(local, ox, oy, n, out)
    return True
