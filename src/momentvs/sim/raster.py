"""Compiled (numba) kernels of the renderer: projection, exact-coverage rasterization, fills.

This module imports numba: :mod:`momentvs.sim.render` imports it on the first frame only, so
that importing :mod:`momentvs` (or the renderer) stays cheap. The kernels are compiled on their
first call and cached on disk (``cache=True``). Their numpy reference, tested equal to them, is
:mod:`momentvs.sim.coverage` (``coverage``, ``draw`` ~ ``coverage8``, ``convex_spans``,
``project``).

The coverage scheme is the one of :func:`momentvs.sim.coverage.coverage`:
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

__all__ = [
    "box_inside",
    "convex_spans",
    "copy_spans",
    "coverage",
    "draw",
    "fill_rect",
    "fill_spans",
    "project",
]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")
_jit_inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")


@_jit_inline
def _crossings(a0, a1, d, size):
    """The grid lines k = 0..size strictly between a0 and a1 = a0 + d: (first k, step, count),
    in the order from a0 to a1 (ascending k for d > 0, descending otherwise)."""
    k_lo = max(math.floor(min(a0, a1)) + 1.0, 0.0)
    k_hi = min(math.ceil(max(a0, a1)) - 1.0, float(size))
    count = int(k_hi - k_lo + 1.0) if k_hi >= k_lo else 0
    return (k_lo, 1.0, count) if d > 0.0 else (k_hi, -1.0, count)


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
        # crossings of x = k (k = 0..w) and y = k (k = 0..h) strictly inside the edge (none of
        # x = k for a vertical edge), each in the order of increasing t
        kx, sx, nx = _crossings(x0, x1, dx, w)
        ky, sy, ny = _crossings(y0, y1, dy, h)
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
    """Exact coverage (v1 - v0, u1 - u0) in [0, 1]: :func:`momentvs.sim.coverage.coverage`."""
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


# ---------------------------------------------------------------------------------------------
# Projection of the target and its plate


@_jit
def _box(x0, y0, x1, y1, width, height, pad, box, at):
    """box[at : at + 4] = the pixels (u0, v0, u1, v1) whose squares meet [x0, x1] x [y0, y1],
    grown by ``pad``, clipped to the frame (:func:`momentvs.sim.coverage.pixel_box`)."""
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
