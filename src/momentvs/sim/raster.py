"""Compiled (numba) kernels of the renderer: exact-coverage polygon rasterization and shading.

This module imports numba: :mod:`momentvs.sim.render` imports it on the first frame only, so
that importing :mod:`momentvs` (or the renderer) stays cheap. The kernels are compiled on their
first call and cached on disk (``cache=True``).

The coverage scheme is the one of :func:`momentvs.sim.render.coverage` (the numpy reference):
every polygon edge is cut at the pixel grid lines of the box; a piece inside cell (c, r) with
signed height ``dy`` and mean offset ``fx`` in the cell adds ``dy (1 - fx)`` to the cell and
``dy fx`` to the next one of its row; the running sum along the row is the signed area of the
cell inside the polygon. Here the pieces are found by merging each edge's crossings of the
vertical and horizontal grid lines (both already ordered along the edge), and the running sum,
the colour blend and the clearing of the accumulator happen in one pass over the box.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["coverage", "draw"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_jit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit
def _accumulate(uv, u0, v0, w, h, acc, flags):
    """Add the pieces of the polygon ``uv`` (V, 2; pixel coordinates) to ``acc`` (>= h, w + 1).

    The cells it adds to are flagged (set to 1) in ``flags`` (same layout as ``acc``).

    Cell (c, r) of ``acc`` is pixel (u0 + c, v0 + r). Pieces left of the box count in column 0
    (they cover whole rows of it), pieces right of it or outside its rows are dropped.
    """
    n = uv.shape[0]
    ox = 0.5 - u0
    oy = 0.5 - v0
    for e in range(n):
        f = e + 1 if e + 1 < n else 0
        x0 = uv[e, 0] + ox
        y0 = uv[e, 1] + oy
        x1 = uv[f, 0] + ox
        y1 = uv[f, 1] + oy
        dx = x1 - x0
        dy = y1 - y0
        if dy == 0.0:
            continue  # a horizontal edge adds nothing
        if (y0 < 0.0 and y1 < 0.0) or (y0 >= h and y1 >= h) or (x0 >= w and x1 >= w):
            continue
        # crossings of x = k (k = 0..w) and y = k (k = 0..h) strictly inside the edge, in the
        # order of increasing t: ascending k for a positive step, descending otherwise
        if dx != 0.0:
            lo = min(x0, x1)
            hi = max(x0, x1)
            kx_lo = max(math.floor(lo) + 1.0, 0.0)
            kx_hi = min(math.ceil(hi) - 1.0, float(w))
            nx = int(kx_hi - kx_lo + 1.0) if kx_hi >= kx_lo else 0
            if dx > 0.0:
                kx, sx = kx_lo, 1.0
            else:
                kx, sx = kx_hi, -1.0
        else:
            nx = 0
            kx, sx = 0.0, 0.0
        lo = min(y0, y1)
        hi = max(y0, y1)
        ky_lo = max(math.floor(lo) + 1.0, 0.0)
        ky_hi = min(math.ceil(hi) - 1.0, float(h))
        ny = int(ky_hi - ky_lo + 1.0) if ky_hi >= ky_lo else 0
        if dy > 0.0:
            ky, sy = ky_lo, 1.0
        else:
            ky, sy = ky_hi, -1.0
        ta = 0.0
        ix = 0
        iy = 0
        while True:
            tx = (kx - x0) / dx if ix < nx else 2.0
            ty = (ky - y0) / dy if iy < ny else 2.0
            if tx <= ty:
                tb = tx
                if ix < nx:
                    ix += 1
                    kx += sx
            else:
                tb = ty
                iy += 1
                ky += sy
            if tb > 1.0:
                tb = 1.0
            if tb > ta:
                tm = 0.5 * (ta + tb)
                my = y0 + tm * dy
                row = math.floor(my)
                if 0 <= row < h:
                    mx = x0 + tm * dx
                    col = math.floor(mx)
                    pdy = (tb - ta) * dy
                    if col < 0:
                        acc[row, 0] += pdy
                        flags[row, 0] = 1
                    elif col < w:
                        fx = mx - col
                        acc[row, col] += pdy * (1.0 - fx)
                        acc[row, col + 1] += pdy * fx
                        flags[row, col] = 1
                        flags[row, col + 1] = 1
                ta = tb
            if tb >= 1.0:
                break


@_jit
def coverage(uv, u0, v0, u1, v1):
    """Exact coverage (v1 - v0, u1 - u0) in [0, 1]: the kernel of the numpy reference."""
    w = u1 - u0
    h = v1 - v0
    acc = np.zeros((h, w + 1))
    _accumulate(uv, u0, v0, w, h, acc, np.zeros((h, w + 1), np.uint8))
    out = np.empty((h, w))
    for r in range(h):
        s = 0.0
        for c in range(w):
            s += acc[r, c]
            out[r, c] = min(abs(s), 1.0)
    return out


@_jit
def _pattern(c0, c1, c2):
    """The colour (c0, c1, c2) repeated over 24 bytes, as three little-endian uint64 words."""
    a, b, c = np.uint64(c0), np.uint64(c1), np.uint64(c2)
    s = (np.uint64(0), np.uint64(8), np.uint64(16), np.uint64(24))
    t = (np.uint64(32), np.uint64(40), np.uint64(48), np.uint64(56))
    p0 = a | b << s[1] | c << s[2] | a << s[3] | b << t[0] | c << t[1] | a << t[2] | b << t[3]
    p1 = c | a << s[1] | b << s[2] | c << s[3] | a << t[0] | b << t[1] | c << t[2] | a << t[3]
    p2 = b | c << s[1] | a << s[2] | b << s[3] | c << t[0] | a << t[1] | b << t[2] | c << t[3]
    return p0, p1, p2


@_jit
def _fill(flat, words, b0, b1, c0, c1, c2, p0, p1, p2):
    """Pixels of bytes ``b0 .. b1 - 1`` of the flat frame (both multiples of 3) to the colour
    (c0, c1, c2); ``p0, p1, p2`` = :func:`_pattern` of it. Between the 24-byte boundaries (where
    pixels and 8-byte words align) three words are stored at once."""
    b = b0
    while b < b1 and b % 24:
        flat[b] = c0
        flat[b + 1] = c1
        flat[b + 2] = c2
        b += 3
    q = b >> 3
    n = (b1 - b) // 24
    for j in range(n):
        i = q + 3 * j
        words[i] = p0
        words[i + 1] = p1
        words[i + 2] = p2
    b += 24 * n
    while b < b1:
        flat[b] = c0
        flat[b + 1] = c1
        flat[b + 2] = c2
        b += 3


@_jit
def draw(uv, u0, v0, u1, v1, acc, flags, words8, lut, flat, words):
    """Blend the polygon into the frame over the box: ``lut[k]`` where k = rint(255 coverage).

    Parameters
    ----------
    uv : (V, 2) float64
        The polygon, pixel coordinates.
    u0, v0, u1, v1 : int
        The box (pixel columns u0..u1-1, rows v0..v1-1), inside the frame.
    acc : (H, >= W + 1) float64, flags : (H, Wf) uint8 with Wf >= W + 1 a multiple of 8
        Accumulator and its touched-cell flags; both must be zero and are left zero.
        ``words8`` is ``flags`` viewed as uint64 (H, Wf / 8).
    lut : (256, 3) uint8
        Colour at coverage k / 255. Pixels with k = 0 keep their colour.
    flat : (H W 3,) uint8, words : (H W 3 // 8,) uint64
        The C-contiguous RGB frame (H, W, 3), flat and as 8-byte words (the same memory).

    Only the touched cells are visited one by one (found eight at a time from the flags);
    between two of them the coverage is constant and the run is filled with word stores.
    """
    w = u1 - u0
    h = v1 - v0
    width = flat.size // (3 * acc.shape[0])
    _accumulate(uv, u0, v0, w, h, acc, flags)
    kp = -1  # the coverage level whose pattern p0, p1, p2 holds
    p0 = p1 = p2 = np.uint64(0)
    for r in range(h):
        s = 0.0
        k = 0
        start = 0  # first cell of the current run of constant coverage
        row0 = ((v0 + r) * width + u0) * 3
        for q in range(w // 8 + 1):
            if words8[r, q] == 0:
                continue
            for c in range(8 * q, 8 * q + 8):
                if flags[r, c] == 0:
                    continue
                flags[r, c] = 0
                if k and c > start:
                    if k != kp:
                        p0, p1, p2 = _pattern(lut[k, 0], lut[k, 1], lut[k, 2])
                        kp = k
                    c0, c1, c2 = lut[k, 0], lut[k, 1], lut[k, 2]
                    _fill(flat, words, row0 + 3 * start, row0 + 3 * c, c0, c1, c2, p0, p1, p2)
                s += acc[r, c]
                acc[r, c] = 0.0
                a = abs(s)
                k = 255 if a >= 1.0 else int(np.rint(a * 255.0))
                if k and c < w:
                    i = row0 + 3 * c
                    flat[i] = lut[k, 0]
                    flat[i + 1] = lut[k, 1]
                    flat[i + 2] = lut[k, 2]
                start = c + 1
        if k and start < w:
            if k != kp:
                p0, p1, p2 = _pattern(lut[k, 0], lut[k, 1], lut[k, 2])
                kp = k
            c0, c1, c2 = lut[k, 0], lut[k, 1], lut[k, 2]
            _fill(flat, words, row0 + 3 * start, row0 + 3 * w, c0, c1, c2, p0, p1, p2)


@_jit
def _copy(flat, words, src, swords, b0, b1):
    """Bytes ``b0 .. b1 - 1`` of ``src`` into ``flat`` (same layout), whole words at once."""
    b = b0
    while b < b1 and b & 7:
        flat[b] = src[b]
        b += 1
    q = b >> 3
    qe = b1 >> 3
    for j in range(q, qe):
        words[j] = swords[j]
    if qe > q:
        b = qe << 3
    while b < b1:
        flat[b] = src[b]
        b += 1


@_jit
def _blend(flat, src, i, k):
    """Pixel at byte i: its colour blended towards ``src``'s by k / 255 (rounded)."""
    for j in range(i, i + 3):
        flat[j] = (flat[j] * (255 - k) + src[j] * k + 127) // 255


@_jit
def paste(uv, u0, v0, u1, v1, acc, flags, words8, src, swords, flat, words):
    """Blend the image ``src`` into the frame inside the polygon, by coverage k / 255.

    As :func:`draw` (same arguments but ``src``, ``swords``: an image of the frame's layout,
    flat and as words): where k = rint(255 coverage) is 255 the pixel is copied from ``src``,
    where 0 < k < 255 it becomes (out (255 - k) + src k) / 255, rounded.
    """
    w = u1 - u0
    h = v1 - v0
    width = flat.size // (3 * acc.shape[0])
    _accumulate(uv, u0, v0, w, h, acc, flags)
    for r in range(h):
        s = 0.0
        k = 0
        start = 0
        row0 = ((v0 + r) * width + u0) * 3
        for q in range(w // 8 + 1):
            if words8[r, q] == 0:
                continue
            for c in range(8 * q, 8 * q + 8):
                if flags[r, c] == 0:
                    continue
                flags[r, c] = 0
                if k == 255:
                    _copy(flat, words, src, swords, row0 + 3 * start, row0 + 3 * c)
                elif k:
                    for t in range(start, c):
                        _blend(flat, src, row0 + 3 * t, k)
                s += acc[r, c]
                acc[r, c] = 0.0
                a = abs(s)
                k = 255 if a >= 1.0 else int(np.rint(a * 255.0))
                if k and c < w:
                    _blend(flat, src, row0 + 3 * c, k)
                start = c + 1
        if k == 255:
            _copy(flat, words, src, swords, row0 + 3 * start, row0 + 3 * w)
        elif k:
            for t in range(start, w):
                _blend(flat, src, row0 + 3 * t, k)


# ---------------------------------------------------------------------------------------------
# Projection of the target and its plate


@_jit
def _box(x0, y0, x1, y1, width, height, pad, box, at):
    """box[at : at + 4] = the pixels (u0, v0, u1, v1) whose squares meet [x0, x1] x [y0, y1],
    grown by ``pad``, clipped to the frame (``momentvs.sim.render._box``)."""
    box[at] = max(math.floor(x0 + 0.5) - pad, 0)
    box[at + 1] = max(math.floor(y0 + 0.5) - pad, 0)
    box[at + 2] = min(math.floor(x1 + 0.5) + 1 + pad, width)
    box[at + 3] = min(math.floor(y1 + 0.5) + 1 + pad, height)


@_jit
def project(points, n, K, C, B, J, near, width, height, pad, uv, puv, box):
    """Project the silhouette and its plate into the frame (eq. 2.8, pixels): one call per frame.

    Parameters
    ----------
    points : (n + m, 4) float64
        Homogeneous target-frame vertices: the silhouette's n, then the plate's m.
    K : (3, 3); C, B, J : (4, 4) float64
        Camera matrix, camera pose and target pose in a common frame, and a perturbation of the
        target frame: the target is seen at T = C^-1 B J (C rigid).
    near : float
        Smallest depth; the plate is clipped there (Sutherland-Hodgman in homogeneous pixel
        coordinates: clipping commutes with K), the silhouette must lie beyond it.
    width, height, pad : int
        Frame size and the extra margin of the plate's box (blur).
    uv : (n, 2), puv : (2 m, 2) float64; box : (8,) int64
        Outputs: silhouette and plate pixels, and the boxes (u0, v0, u1, v1) of the silhouette
        (grown by 1) and of the plate (clipped to the frame first, grown by 1 + pad) as
        :meth:`momentvs.sim.render.Renderer.render` draws them.

    Returns
    -------
    (ok, k, far)
        ``ok`` False if the silhouette is not beyond ``near`` (nothing else is then set);
        ``k`` the plate's vertex count after clipping; ``far`` True if the plate reaches beyond
        four frame sizes (OpenCV's fixed point would overflow: the caller clips it first).
    """
    # P = K [R | t] of T = C^-1 B J
    BJ = np.empty((3, 4))
    for r in range(3):
        for c in range(4):
            BJ[r, c] = B[r, 0] * J[0, c] + B[r, 1] * J[1, c] + B[r, 2] * J[2, c] + B[r, 3] * J[3, c]
    T = np.empty((3, 4))
    for r in range(3):
        for c in range(4):
            acc = C[0, r] * BJ[0, c] + C[1, r] * BJ[1, c] + C[2, r] * BJ[2, c]
            if c == 3:
                acc -= C[0, r] * C[0, 3] + C[1, r] * C[1, 3] + C[2, r] * C[2, 3]
            T[r, c] = acc
    P = np.empty((3, 4))
    for r in range(3):
        for c in range(4):
            P[r, c] = K[r, 0] * T[0, c] + K[r, 1] * T[1, c] + K[r, 2] * T[2, c]
    m = points.shape[0] - n
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for i in range(n):
        X, Y, Z, W = points[i, 0], points[i, 1], points[i, 2], points[i, 3]
        a = P[0, 0] * X + P[0, 1] * Y + P[0, 2] * Z + P[0, 3] * W
        b = P[1, 0] * X + P[1, 1] * Y + P[1, 2] * Z + P[1, 3] * W
        c = P[2, 0] * X + P[2, 1] * Y + P[2, 2] * Z + P[2, 3] * W
        if not c > near:
            return False, 0, False
        u = a / c
        v = b / c
        uv[i, 0] = u
        uv[i, 1] = v
        x0 = min(x0, u)
        x1 = max(x1, u)
        y0 = min(y0, v)
        y1 = max(y1, v)
    _box(x0, y0, x1, y1, width, height, 1, box, 0)
    h = np.empty((m, 3))
    for i in range(m):
        X, Y, Z, W = points[n + i, 0], points[n + i, 1], points[n + i, 2], points[n + i, 3]
        for r in range(3):
            h[i, r] = P[r, 0] * X + P[r, 1] * Y + P[r, 2] * Z + P[r, 3] * W
    k = 0
    px0 = py0 = np.inf
    px1 = py1 = -np.inf
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        ina = h[i, 2] >= near
        inb = h[j, 2] >= near
        for step in range(2):
            if step == 0:
                if not ina:
                    continue
                a, b, c = h[i, 0], h[i, 1], h[i, 2]
            else:
                if ina == inb:
                    continue
                s = (near - h[i, 2]) / (h[j, 2] - h[i, 2])
                a = h[i, 0] + s * (h[j, 0] - h[i, 0])
                b = h[i, 1] + s * (h[j, 1] - h[i, 1])
                c = h[i, 2] + s * (h[j, 2] - h[i, 2])
            u = a / c
            v = b / c
            puv[k, 0] = u
            puv[k, 1] = v
            px0 = min(px0, u)
            px1 = max(px1, u)
            py0 = min(py0, v)
            py1 = max(py1, v)
            k += 1
    _box(
        min(max(px0, -1.0), width), min(max(py0, -1.0), height),
        min(max(px1, -1.0), width), min(max(py1, -1.0), height),
        width, height, 1 + pad, box, 4,
    )  # fmt: skip
    guard = 4.0 * max(width, height)
    far = min(px0, py0) < -guard or max(px1, py1) > guard
    return True, k, far


@_jit
def convex_spans(puv, k, u0, v0, u1, v1, spans):
    """The pixels of the box (u0, v0, u1, v1) whose centres lie in the convex polygon
    ``puv[:k]``, row by row: ``spans[r] = (a, b)``, columns a .. b - 1 of row v0 + r (a = b:
    none). Each centre is tested in frame coordinates, so any box gives the same pixels."""
    for r in range(v1 - v0):
        y = float(v0 + r)
        lo, hi = math.inf, -math.inf
        for i in range(k):
            j = i + 1 if i + 1 < k else 0
            ya, yb = puv[i, 1], puv[j, 1]
            if (ya <= y < yb) or (yb <= y < ya):  # half-open: a vertex counts once
                x = puv[i, 0] + (y - ya) * (puv[j, 0] - puv[i, 0]) / (yb - ya)
                lo = min(lo, x)
                hi = max(hi, x)
        a, b = u0, u0
        if hi >= lo:
            a = min(max(math.ceil(lo), u0), u1)
            b = max(min(math.floor(hi) + 1, u1), a)
        spans[r, 0] = a
        spans[r, 1] = b


@_jit
def fill_spans(spans, v0, c0, c1, c2, flat, words, width):
    """The pixels of ``spans`` (rows from v0; :func:`convex_spans`) to the colour (c0, c1, c2)."""
    p0, p1, p2 = _pattern(c0, c1, c2)
    for r in range(spans.shape[0]):
        row0 = (v0 + r) * width * 3
        _fill(flat, words, row0 + 3 * spans[r, 0], row0 + 3 * spans[r, 1], c0, c1, c2, p0, p1, p2)


@_jit
def copy_spans(spans, v0, src, swords, flat, words, width):
    """The pixels of ``spans`` (rows from v0) copied from ``src`` (the frame's layout)."""
    for r in range(spans.shape[0]):
        row0 = (v0 + r) * width * 3
        _copy(flat, words, src, swords, row0 + 3 * spans[r, 0], row0 + 3 * spans[r, 1])


@_jit
def fill_rect(u0, v0, u1, v1, c0, c1, c2, flat, words, width):
    """The box (u0, v0, u1, v1) of the flat frame (rows of ``width`` pixels) to one colour."""
    p0, p1, p2 = _pattern(c0, c1, c2)
    for v in range(v0, v1):
        row0 = v * width * 3
        _fill(flat, words, row0 + 3 * u0, row0 + 3 * u1, c0, c1, c2, p0, p1, p2)


@_jit
def box_inside(puv, k, box):
    """Whether the pixels of ``box`` (u0, v0, u1, v1) lie inside the convex polygon ``puv[:k]``
    (either orientation): all four corners of their union on the inner side of every edge."""
    if k < 3:
        return False
    area = 0.0
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        area += puv[i, 0] * puv[j, 1] - puv[j, 0] * puv[i, 1]
    sign = 1.0 if area > 0.0 else -1.0
    xs = (box[0] - 0.5, box[2] - 0.5)
    ys = (box[1] - 0.5, box[3] - 0.5)
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        ex = puv[j, 0] - puv[i, 0]
        ey = puv[j, 1] - puv[i, 1]
        for x in xs:
            for y in ys:
                if sign * (ex * (y - puv[i, 1]) - ey * (x - puv[i, 0])) <= 0.0:
                    return False
    return True


# ---------------------------------------------------------------------------------------------
# Moments of a binary block (the image pipeline's step 6)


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
def _column_table(width, xs, hx, point, n, inv, F):
    """F[c, i]: the x-moments of order i of columns 0 .. c - 1 (c = 0 .. width), so a run of
    columns a .. b - 1 adds F[b] - F[a]. Area pixels: the antiderivative x^(i+1) / (i+1) at
    the left edge of column c (exact); point pixels: prefix sums of hx x_c^i at the centres.
    ``xs``: left edge of column 0, ``hx``: the column width (normalized coordinates)."""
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
    local = np.zeros((n, n))
    r = np.empty(n)
    pa = np.empty(n + 1)
    pb = np.empty(n + 1)
    hx = 1.0 / fx
    hy = 1.0 / fy
    ox = (oxp - cx) / fx
    oy = (oyp - cy) / fy
    xs = (u0 - 0.5 - cx) / fx - ox  # left edge of column 0, local normalized coordinates
    inv = np.empty(n + 1)
    for i in range(n + 1):
        inv[i] = 1.0 / (i + 1)
    F = np.empty((width + 1, n))
    _column_table(width, xs, hx, point, n, inv, F)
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
        found = ne > 0
        for i in range(n):
            r[i] = 0.0
        for e in range(0, ne, 2):
            a = edges[e]
            b = edges[e + 1]
            for i in range(n):
                r[i] += F[b, i] - F[a, i]
        if found:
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
                    local[i, j] += r[i] * pa[j]
    out[:] = 0.0
    if local[0, 0] > 0.0:
        _finish(local, ox, oy, n, out)


@_jit
def coverage_block_moments(
    colour, inner, outer, ring, u0, v0, oxp, oyp, fx, fy, cx, cy, point, out
):
    """Moments of the coverage image of a block (the pipeline's ``moments="coverage"``).

    ``colour`` (h, w, 3) uint8 and the masks ``inner`` (certainly target), ``outer`` (target or
    its edge band) and ``ring`` (certainly plate), (h, w) uint8, all of one block whose first
    pixel is frame pixel (u0, v0). The target colour t and the plate colour p are the mean
    colours over ``inner`` and ``ring``; a band pixel of colour c counts its share
    ``clip((c - p).(t - p) / |t - p|^2, 0, 1)``, an inner pixel 1, any other 0. ``out`` and the
    other arguments as in :func:`block_moments`. Returns False (``out`` untouched) when either
    mask is empty or t and p are less than 10 levels apart.
    """
    h, w = inner.shape
    st = np.zeros(3)
    sp = np.zeros(3)
    nt = 0
    np_ = 0
    for v in range(h):
        for c in range(w):
            if inner[v, c] != 0:
                nt += 1
                for k in range(3):
                    st[k] += colour[v, c, k]
            elif ring[v, c] != 0:
                np_ += 1
                for k in range(3):
                    sp[k] += colour[v, c, k]
    if nt == 0 or np_ == 0:
        return False
    d = np.empty(3)
    dd = 0.0
    pd = 0.0
    for k in range(3):
        t = st[k] / nt
        p = sp[k] / np_
        d[k] = t - p
        dd += d[k] * d[k]
        pd += p * d[k]
    if dd < 100.0:
        return False
    for k in range(3):
        d[k] /= dd
    off = pd / dd
    n = out.shape[1]
    hx = 1.0 / fx
    hy = 1.0 / fy
    ox = (oxp - cx) / fx
    oy = (oyp - cy) / fy
    xs = (u0 - 0.5 - cx) / fx - ox  # left edge of column 0, local normalized coordinates
    inv = np.empty(n + 1)
    for i in range(n + 1):
        inv[i] = 1.0 / (i + 1)
    F = np.empty((w + 1, n))  # a run of columns a .. b - 1 adds F[b] - F[a]
    _column_table(w, xs, hx, point, n, inv, F)
    # the row sums below are written out as in block_moments: a helper call per row cost that
    # kernel 25 % (measured)
    local = np.zeros((n, n))
    r = np.empty(n)
    pa = np.empty(n + 1)
    pb = np.empty(n + 1)
    for v in range(h):
        for i in range(n):
            r[i] = 0.0
        found = False
        c = 0
        while c < w:
            if inner[v, c] != 0:
                a = c
                while c < w and inner[v, c] != 0:
                    c += 1
                for i in range(n):
                    r[i] += F[c, i] - F[a, i]
                found = True
                continue
            if outer[v, c] != 0:
                s = colour[v, c, 0] * d[0] + colour[v, c, 1] * d[1] + colour[v, c, 2] * d[2] - off
                if s > 0.0:
                    if s > 1.0:
                        s = 1.0
                    found = True
                    for i in range(n):
                        r[i] += s * (F[c + 1, i] - F[c, i])
            c += 1
        if found:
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
                    local[i, j] += r[i] * pa[j]
    if local[0, 0] <= 0.0:  # every band pixel read as plate and no interior: nothing
        return False
    out[:] = 0.0
    _finish(local, ox, oy, n, out)
    return True
