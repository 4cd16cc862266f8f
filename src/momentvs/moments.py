"""Raw, central and normalized image moments (thesis eqs. 2.15-2.18, 2.36), batched and exact.

Three sources, one result type (:class:`Moments`):

* :func:`polygon_moments` -- a polygon in normalized image coordinates, exactly, by Green's
  theorem (a fan of triangles from a local origin), either orientation;
* :func:`mask_moments` -- a binary mask and camera intrinsics, in normalized coordinates
  x = (u - cx)/fx, y = (v - cy)/fy with the pixel area 1/(fx fy);
* :func:`point_moments` -- a discrete point set (eqs. 2.17-2.18).

Moments are stored as arrays ``m[..., i, j] = m_ij`` of shape ``(..., order+1, order+1)`` with
zeros where ``i + j > order``; a leading batch shape is carried through everywhere. Every path
computes the moments about a local origin near the object and shifts them exactly, so central
moments do not suffer the cancellation of ``mu = f(m)`` far from the origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial, isfinite

import numpy as np

from momentvs.camera import Intrinsics
from momentvs.errors import InputError

_CHUNK = 1024  # polygons per vectorized block: keeps the working set in cache


@dataclass(frozen=True)
class Moments:
    """Raw moments ``m`` and central moments ``mu`` of a region or a point set.

    ``m[..., i, j]`` is m_ij (eq. 2.15 or 2.17) and ``mu[..., i, j]`` is mu_ij (eq. 2.16 or 2.18),
    both of shape ``(..., order+1, order+1)``, zero where ``i + j > order``. ``discrete`` is True
    for point sets, whose interaction matrices differ from those of regions.
    """

    m: np.ndarray
    mu: np.ndarray
    order: int
    discrete: bool = False

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.m.shape[:-2]

    @property
    def m00(self) -> np.ndarray:
        """Area a = m00 (or the number of points for a point set)."""
        return self.m[..., 0, 0]

    @property
    def xg(self) -> np.ndarray:
        """Centroid x_g = m10 / m00."""
        return self.m[..., 1, 0] / self.m[..., 0, 0]

    @property
    def yg(self) -> np.ndarray:
        """Centroid y_g = m01 / m00."""
        return self.m[..., 0, 1] / self.m[..., 0, 0]

    @property
    def nu(self) -> np.ndarray:
        """Normalized central moments n_ij = mu_ij / m00 (eq. 2.36)."""
        return self.mu / self.m[..., 0, 0, None, None]

    def __getitem__(self, index) -> Moments:
        """Select part of the batch, e.g. ``moments[3]`` or ``moments[mask]``."""
        if not self.batch_shape:
            raise IndexError("these moments have no batch axis to index")
        return Moments(self.m[index], self.mu[index], self.order, self.discrete)

    def __len__(self) -> int:
        if not self.batch_shape:
            raise TypeError("these moments have no batch axis")
        return self.batch_shape[0]

    def as_dict(self) -> dict[str, float]:
        """Unbatched moments as ``{"m00": ..., "m10": ..., "mu20": ..., "n20": ...}``."""
        if self.batch_shape:
            raise InputError("as_dict() needs unbatched moments; index the batch first")
        out = {}
        for prefix, arr in (("m", self.m), ("mu", self.mu), ("n", self.nu)):
            for total in range(self.order + 1):
                for i in range(total, -1, -1):
                    out[f"{prefix}{i}{total - i}"] = float(arr[i, total - i])
        return out


@lru_cache(maxsize=32)
def order_mask(order: int) -> np.ndarray:
    """Boolean (order+1, order+1) array, True where i + j <= order (read-only, cached)."""
    idx = np.arange(order + 1)
    out = idx[:, None] + idx[None, :] <= order
    out.flags.writeable = False
    return out


@lru_cache(maxsize=32)
def _binomial_tables(n: int) -> tuple[np.ndarray, np.ndarray]:
    """C(p, k) for k <= p (zero above) and the exponents p - k (clipped at 0), both (n, n)."""
    binom = np.array([[comb(p, k) if k <= p else 0 for k in range(n)] for p in range(n)], float)
    expo = np.clip(np.arange(n)[:, None] - np.arange(n)[None, :], 0, None)
    binom.flags.writeable = False
    expo.flags.writeable = False
    return binom, expo


def _check_order(order) -> int:
    if not isinstance(order, int | np.integer) or isinstance(order, bool) or order < 1:
        raise InputError(f"order must be a positive integer, got {order!r}")
    return int(order)


def batch_last(a: np.ndarray) -> np.ndarray:
    """View (..., n, n) moment arrays as (n, n, ...): the layout every kernel here works in."""
    return a if a.ndim == 2 else np.moveaxis(a, (-2, -1), (0, 1))


def batch_first(a: np.ndarray) -> np.ndarray:
    """Inverse of :func:`batch_last`."""
    return a if a.ndim == 2 else np.moveaxis(a, (0, 1), (-2, -1))


def _translate_t(mt: np.ndarray, tx, ty, order: int) -> np.ndarray:
    """Batch-last kernel of :func:`translate_moments`: mt (n, n, ...), shifts broadcast."""
    n = order + 1
    tx = np.asarray(tx, dtype=float)
    ty = np.asarray(ty, dtype=float)
    if mt.ndim == 2 and tx.ndim == 0 and ty.ndim == 0:  # one object: two small matrix products
        return (
            _translation_matrix(float(tx), n)
            @ mt
            @ _translation_matrix(float(ty), n).T
            * (order_mask(order))
        )
    txp, typ = [1.0, tx], [1.0, ty]
    for _ in range(2, n):
        txp.append(txp[-1] * tx)
        typ.append(typ[-1] * ty)
    rest = np.broadcast_shapes(mt.shape[2:], tx.shape, ty.shape)
    along_x = np.empty((n, n) + rest)
    for p in range(n):
        acc = mt[p]
        for k in range(p):
            acc = acc + comb(p, k) * (txp[p - k] * mt[k])
        along_x[p] = acc
    out = np.empty((n, n) + rest)
    for q in range(n):
        acc = along_x[:, q]
        for l in range(q):
            acc = acc + comb(q, l) * (typ[q - l] * along_x[:, l])
        out[:, q] = acc
    out[~order_mask(order)] = 0.0
    return out


def _translation_matrix(t: float, n: int) -> np.ndarray:
    """T[p, k] = C(p, k) t^(p - k) for k <= p: moments along one axis move as T @ m."""
    binom, expo = _binomial_tables(n)
    return binom * np.power(t, expo)


def translate_moments(m: np.ndarray, tx, ty, order: int) -> np.ndarray:
    """Moments of the same region moved by (tx, ty).

    m'_pq = sum_kl C(p,k) C(q,l) tx^(p-k) ty^(q-l) m_kl.

    Exact (binomial theorem); ``m`` has shape (..., order+1, order+1) and ``tx``, ``ty``
    broadcast against its batch shape.
    """
    return batch_first(_translate_t(batch_last(np.asarray(m, dtype=float)), tx, ty, order))


def _from_local(m_local_t: np.ndarray, ox, oy, order: int, discrete: bool) -> Moments:
    """Batch-last moments about a local origin (ox, oy) -> raw moments about 0 and central ones."""
    m00 = m_local_t[0, 0]
    dx = m_local_t[1, 0] / m00
    dy = m_local_t[0, 1] / m00
    if m_local_t.ndim == 2:  # one object: four small matrix products
        n = order + 1
        keep = order_mask(order)
        mu = _translation_matrix(-dx, n) @ m_local_t @ _translation_matrix(-dy, n).T * keep
        m = _translation_matrix(ox, n) @ m_local_t @ _translation_matrix(oy, n).T * keep
    else:
        mu = _translate_t(m_local_t, -dx, -dy, order)
        m = _translate_t(m_local_t, ox, oy, order)
    mu[1, 0] = 0.0  # exactly zero by definition
    mu[0, 1] = 0.0
    return Moments(m=batch_first(m), mu=batch_first(mu), order=order, discrete=discrete)


def moments_from_raw(m, order: int | None = None, discrete: bool = False) -> Moments:
    """Wrap raw moments m[..., i, j] (e.g. read from a file) and derive their central moments."""
    m = np.asarray(m, dtype=float)
    if m.ndim < 2 or m.shape[-1] != m.shape[-2]:
        raise InputError(f"raw moments must have shape (..., n, n), got {m.shape}")
    order = _check_order(m.shape[-1] - 1 if order is None else order)
    if m.shape[-1] < order + 1:
        raise InputError(f"order {order} needs moments of shape (..., {order + 1}, {order + 1})")
    m = m[..., : order + 1, : order + 1] * order_mask(order)
    if not np.all(np.isfinite(m)):
        raise InputError("raw moments contain NaN or inf")
    if np.any(m[..., 0, 0] <= 0):
        raise InputError("m00 must be positive (an empty region or point set has no moments)")
    return _from_local(np.ascontiguousarray(batch_last(m)), 0.0, 0.0, order, discrete)


# ---------------------------------------------------------------------------------------------
# Polygons (Green's theorem)


def _as_padded_polygons(vertices) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Accept (..., V, 2) arrays or a sequence of (Vi, 2) arrays; pad by repeating the last vertex.

    Returns padded vertices (N, V, 2), vertex counts (N,), and the batch shape.
    """
    if isinstance(vertices, np.ndarray) or (
        isinstance(vertices, list | tuple)
        and len(vertices) > 0
        and not isinstance(vertices[0], np.ndarray | list | tuple)
    ):
        arr = np.asarray(vertices, dtype=float)
    else:
        try:
            arr = np.asarray(vertices, dtype=float)
        except ValueError:
            arr = None  # ragged
        if arr is not None and arr.dtype == object:
            arr = None
        if arr is None:
            polys = []
            for k, poly in enumerate(vertices):
                try:
                    p = np.asarray(poly, dtype=float)
                except (TypeError, ValueError):
                    raise InputError(f"polygon {k}: vertices must be numbers") from None
                if p.ndim != 2 or p.shape[1] != 2:
                    raise InputError(f"polygon {k}: vertices must have shape (V, 2), got {p.shape}")
                polys.append(p)
            if not polys:
                raise InputError("no polygons given")
            vmax = max(len(p) for p in polys)
            counts = np.array([len(p) for p in polys])
            padded = np.empty((len(polys), max(vmax, 1), 2))
            for k, p in enumerate(polys):
                if len(p) == 0:
                    padded[k] = 0.0
                    continue
                padded[k, : len(p)] = p
                padded[k, len(p) :] = p[-1]
            return padded, counts, (len(polys),)
    if arr.dtype == object or arr.ndim < 2 or arr.shape[-1] != 2:
        raise InputError(f"polygon vertices must have shape (..., V, 2), got {np.shape(arr)}")
    batch = arr.shape[:-2]
    flat = arr.reshape(-1, arr.shape[-2], 2)
    return flat, np.full(flat.shape[0], flat.shape[1]), batch


def _segments_cross(p1, p2, q1, q2) -> np.ndarray:
    """True where closed segments p1p2 and q1q2 share a point (proper crossing or touching)."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
            c[..., 0] - a[..., 0]
        )

    def on_segment(a, b, c):  # c collinear with ab: is it within the box of ab?
        return (
            (np.minimum(a[..., 0], b[..., 0]) <= c[..., 0])
            & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
            & (np.minimum(a[..., 1], b[..., 1]) <= c[..., 1])
            & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]))
        )

    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    o3, o4 = orient(q1, q2, p1), orient(q1, q2, p2)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & on_segment(p1, p2, q1))
        | ((o2 == 0) & on_segment(p1, p2, q2))
        | ((o3 == 0) & on_segment(q1, q2, p1))
        | ((o4 == 0) & on_segment(q1, q2, p2))
    )
    return proper | touch


def _edges(verts: np.ndarray, counts: np.ndarray):
    """Edge start/end points, which edges have non-zero length, and their compacted rank."""
    k = np.arange(verts.shape[1])
    nxt = (k[None, :] + 1) % counts[:, None]
    end = np.take_along_axis(verts, np.repeat(nxt[..., None], 2, axis=-1), axis=1)
    length_ok = np.any(verts != end, axis=-1) & (k[None, :] < counts[:, None])
    rank = np.cumsum(length_ok, axis=1) - 1  # index of each valid edge in the compacted polygon
    return verts, end, length_ok, rank, length_ok.sum(axis=1)


def _pair_defects_at(p1, p2, q1, q2, ri, rj, n_valid) -> np.ndarray:
    """Do edges p1p2 and q1q2 (ranks ri, rj among n_valid edges) make a polygon non-simple?

    Non-adjacent edges must not share a point; adjacent ones must not fold back on each other.
    """
    adjacent = (np.abs(rj - ri) == 1) | (np.minimum(ri, rj) == 0) & (
        np.maximum(ri, rj) == n_valid - 1
    )
    di, dj = p2 - p1, q2 - q1
    det = di[..., 0] * dj[..., 1] - di[..., 1] * dj[..., 0]
    fold = (det == 0) & (np.sum(di * dj, axis=-1) < 0)
    return np.where(adjacent, fold, _segments_cross(p1, p2, q1, q2))


def _pair_defects(start, end, ok, rank, n_valid, i, j) -> np.ndarray:
    """_pair_defects_at for edges i, j (index arrays) of one polygon given as (V, 2) arrays."""
    bad = _pair_defects_at(start[i], end[i], start[j], end[j], rank[i], rank[j], n_valid)
    return ok[i] & ok[j] & bad


_DENSE_PAIRS_MAX_V = 48  # above this, candidate pairs come from a sweep over x-extents


def _dense_candidates(start, end, ok, nxt):
    """Edge pairs (n, i, j), i < j, that may cross or touch: the endpoints of each edge are not
    strictly on one side of the other's line. Sign tests on (N, V, V) matrices; a simple polygon
    leaves only its adjacent pairs and collinear cases, which the exact test then settles."""
    d = end - start
    c = d[..., 0] * start[..., 1] - d[..., 1] * start[..., 0]
    side = np.sign(
        d[..., :, None, 0] * start[..., None, :, 1]
        - d[..., :, None, 1] * start[..., None, :, 0]
        - c[..., :, None]
    ).astype(np.int8)  # side[n, i, k]: vertex k against the line of edge i
    ends = np.take_along_axis(side, np.broadcast_to(nxt[:, None, :], side.shape), axis=2)
    straddle = side * ends <= 0  # edge j touches or crosses the line of edge i
    v = start.shape[1]
    upper = np.triu(np.ones((v, v), bool), 1)
    both = straddle & np.swapaxes(straddle, 1, 2) & upper & ok[:, :, None] & ok[:, None, :]
    return np.nonzero(both)


def _simple_polygon_defects(verts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """For each polygon (N, V, 2), -1 if simple, else the index of a defective edge pair (i*V+j)."""
    n, v, _ = verts.shape
    start, end, ok, rank, n_valid = _edges(verts, counts)
    out = np.full(n, -1)
    if v <= _DENSE_PAIRS_MAX_V:  # sign-test prefilter, vectorized over the batch
        nxt = (np.arange(v)[None, :] + 1) % counts[:, None]
        pn, pi, pj = _dense_candidates(start, end, ok, nxt)
        if pn.size == 0:
            return out
        bad = _pair_defects_at(
            start[pn, pi],
            end[pn, pi],
            start[pn, pj],
            end[pn, pj],
            rank[pn, pi],
            rank[pn, pj],
            n_valid[pn],
        )
        hits = np.flatnonzero(bad)[::-1]  # reversed: the first pair of each polygon wins
        out[pn[hits]] = pi[hits] * v + pj[hits]
        return out
    for p in range(n):  # large polygons: only pairs whose x-extents overlap
        lo = np.minimum(start[p, :, 0], end[p, :, 0])
        hi = np.maximum(start[p, :, 0], end[p, :, 0])
        order = np.argsort(lo, kind="stable")
        stop = np.searchsorted(lo[order], hi[order], side="right")
        span = stop - np.arange(v) - 1
        a = np.repeat(np.arange(v), span)
        b = a + 1 + (np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span))
        i, j = order[a], order[b]
        bad = _pair_defects(start[p], end[p], ok[p], rank[p], n_valid[p], i, j)
        if bad.any():
            k = int(np.argmax(bad))
            out[p] = min(i[k], j[k]) * v + max(i[k], j[k])
    return out


def _polygon_local_moments(ax: np.ndarray, ay: np.ndarray, order: int) -> np.ndarray:
    """Moments of polygons given as (V, N) vertex arrays about the local origin.

    Each edge (a, b) closes a triangle (0, a, b) with the origin; for the homogeneous part of
    order k, int_T (s x + t y)^k = 2|T| k!/(k+2)! sum_{r=0..k} (s.a)^r (s.b)^(k-r), so the
    moments of order k are the coefficients of the complete homogeneous polynomial h_k(A, B)
    of the linear forms A = a_x s + a_y t and B = b_x s + b_y t, built by h_k = A h_(k-1) + B^k.
    """
    bx = np.roll(ax, -1, axis=0)
    by = np.roll(ay, -1, axis=0)
    det = ax * by - bx * ay  # twice the signed triangle area
    out = np.zeros((order + 1, order + 1, ax.shape[1]))
    out[0, 0] = det.sum(axis=0) / 2.0
    b_pow = [det]  # coefficients of det * B^k, coefficient p multiplies s^p t^(k-p)
    h = [det]  # coefficients of det * h_k(A, B)
    for k in range(1, order + 1):
        nb, nh = [], []
        for p in range(k + 1):
            if p == 0:
                tb, th = by * b_pow[0], ay * h[0]
            elif p == k:
                tb, th = bx * b_pow[k - 1], ax * h[k - 1]
            else:
                tb = bx * b_pow[p - 1] + by * b_pow[p]
                th = ax * h[p - 1] + ay * h[p]
            nb.append(tb)
            nh.append(th + tb)
        b_pow, h = nb, nh
        scale = factorial(k) / factorial(k + 2)
        for p in range(k + 1):
            out[p, k - p] = h[p].sum(axis=0) * (scale / comb(k, p))
    return out


_FEW = 8  # up to this many polygons, the few-call quadrature path is faster


@lru_cache(maxsize=16)
def _edge_quadrature(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1], exact for polynomials of degree order + 1."""
    nodes, weights = np.polynomial.legendre.leggauss((order + 3) // 2)
    return (nodes + 1.0) / 2.0, weights / 2.0


def _polygon_local_moments_few(local: np.ndarray, order: int) -> np.ndarray:
    """Batch-last moments (order+1, order+1, N) of a few polygons (N, V, 2), in a few calls.

    Green's theorem, m_pq = 1/(p+1) closed-integral of x^(p+1) y^q dy: along each edge the
    integrand is a polynomial of degree p + q + 1 in the edge parameter, integrated exactly by
    Gauss-Legendre quadrature; all moments are then one matrix product of power tables.
    """
    nodes, weights = _edge_quadrature(order)
    nxt = np.roll(local, -1, axis=1)
    x = (local[..., 0, None] + (nxt[..., 0] - local[..., 0])[..., None] * nodes).reshape(
        len(local), -1
    )
    y = (local[..., 1, None] + (nxt[..., 1] - local[..., 1])[..., None] * nodes).reshape(
        len(local), -1
    )
    w = ((nxt[..., 1] - local[..., 1])[..., None] * weights).reshape(len(local), -1)
    n = order + 1
    x_pow = np.cumprod(np.broadcast_to(x[..., None], x.shape + (n,)), axis=-1)  # x^1..x^n
    y_pow = np.cumprod(np.broadcast_to(y[..., None], y.shape + (n,)), axis=-1)
    y_pow = np.concatenate([np.ones(y.shape + (1,)), y_pow[..., :-1]], axis=-1)  # y^0..y^(n-1)
    m = np.swapaxes(x_pow * (w[..., None] / np.arange(1, n + 1)), -1, -2) @ y_pow
    return np.moveaxis(m * order_mask(order), 0, -1)


def polygon_moments(vertices, order: int = 5, check: bool = True) -> Moments:
    """Exact moments of polygons in normalized image coordinates (Green's theorem).

    Parameters
    ----------
    vertices : array (..., V, 2) or sequence of (Vi, 2) arrays
        Vertices (x, y) in order, clockwise or counter-clockwise; the last vertex connects to the
        first. A ragged sequence is padded internally (its batch axis is the sequence).
    order : int
        Highest total order i + j computed (>= 1).
    check : bool
        Reject degenerate polygons: fewer than 3 vertices, NaN/inf, zero area, self-intersection
        (the latter costs O(V^2) per polygon).
    """
    order = _check_order(order)
    verts, counts, batch = _as_padded_polygons(vertices)
    if np.any(counts < 3):
        k = int(np.argmax(counts < 3))
        raise InputError(f"polygon {k}: needs at least 3 vertices, got {int(counts[k])}")
    if not np.all(np.isfinite(verts)):
        k = int(np.argmax(~np.isfinite(verts).all(axis=(1, 2))))
        raise InputError(f"polygon {k}: vertices contain NaN or inf")
    n = verts.shape[0]
    vmask = np.arange(verts.shape[1])[None, :] < counts[:, None]
    origin = (verts * vmask[..., None]).sum(axis=1) / counts[:, None]
    if n <= _FEW:
        m_local = _polygon_local_moments_few(verts - origin[:, None, :], order)
    else:
        m_local = np.empty((order + 1, order + 1, n))  # batch-last
        for s in range(0, n, _CHUNK):
            local = verts[s : s + _CHUNK] - origin[s : s + _CHUNK, None, :]
            ax = np.ascontiguousarray(local[..., 0].T)
            ay = np.ascontiguousarray(local[..., 1].T)
            m_local[..., s : s + _CHUNK] = _polygon_local_moments(ax, ay, order)
    area = m_local[0, 0]
    if check:
        centred = (verts - origin[:, None, :]) * vmask[..., None]
        cov = np.einsum("nvi,nvj->nij", centred, centred)
        det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] ** 2
        flat = det <= 1e-24 * (cov[:, 0, 0] + cov[:, 1, 1]) ** 2
        if np.any(flat):
            k = int(np.argmax(flat))
            raise InputError(f"polygon {k}: zero area (all vertices are collinear)")
        for s in range(0, n, _CHUNK):
            defects = _simple_polygon_defects(verts[s : s + _CHUNK], counts[s : s + _CHUNK])
            if np.any(defects >= 0):
                k = int(np.argmax(defects >= 0))
                ei, ej = divmod(int(defects[k]), verts.shape[1])
                raise InputError(
                    f"polygon {s + k}: self-intersecting (edges {ei} and {ej} cross or touch)"
                )
        extent = np.ptp(verts, axis=1).max(axis=1)
        tiny = np.abs(area) <= 1e-12 * extent**2
        if np.any(tiny):
            k = int(np.argmax(tiny))
            raise InputError(f"polygon {k}: zero area (collinear or repeated vertices)")
    elif np.any(area == 0):
        raise InputError(f"polygon {int(np.argmax(area == 0))}: zero area")
    m_local *= np.sign(area)  # clockwise polygons give negative Green integrals
    shape = (order + 1, order + 1) + batch
    return _from_local(
        m_local.reshape(shape),
        origin[:, 0].reshape(batch),
        origin[:, 1].reshape(batch),
        order,
        discrete=False,
    )


# ---------------------------------------------------------------------------------------------
# Masks


@lru_cache(maxsize=64)
def _axis_weights(count: int, focal: float, order: int, pixel: str) -> np.ndarray:
    """Weights w[k, i] of ``count`` pixels centred on 0 along one axis: sum_k w[k, i] is the
    moment of order i of a full row, in normalized units (cached: the ROI size is what varies)."""
    coord = (np.arange(count) - (count - 1) / 2.0) / focal
    h = 1.0 / focal
    if pixel == "point":  # eq. 2.17 at pixel centres, times the pixel size
        out = np.vander(coord, order + 1, increasing=True) * h
    else:  # exact integral over each pixel's extent
        hi = np.vander(coord + h / 2, order + 2, increasing=True)[:, 1:]
        lo = np.vander(coord - h / 2, order + 2, increasing=True)[:, 1:]
        out = (hi - lo) / np.arange(1, order + 2)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=64)
def _axis_prefix(count: int, focal: float, order: int, pixel: str) -> np.ndarray:
    """Prefix sums of :func:`_axis_weights`, (count + 1, order + 1): a run of pixels k0..k1-1
    has the moments ``P[k1] - P[k0]``."""
    w = _axis_weights(count, focal, order, pixel)
    out = np.concatenate([np.zeros((1, order + 1)), np.cumsum(w, axis=0)])
    out.flags.writeable = False
    return out


def _row_runs(binary: np.ndarray) -> np.ndarray | None:
    """Ends of the horizontal runs of nonzero pixels of a uint8 image, as (x, y) pairs (2R, 2).

    Pair 2r is where run r starts (its first column), pair 2r + 1 where it ends (one past its
    last column), in row-major order; None if the image is empty.
    """
    import cv2  # lazily: importing the core stays light

    h, w = binary.shape
    padded = np.zeros((h, w + 2), np.uint8)  # a zero column either side closes every run
    cv2.compare(binary, 0, cv2.CMP_NE, dst=padded[:, 1:-1])
    edges = cv2.bitwise_xor(padded[:, 1:], padded[:, :-1])  # edge k: between columns k-1, k
    found = cv2.findNonZero(edges)  # row-major: starts and ends alternate
    return None if found is None else found.reshape(-1, 2)


def _box_of(points: np.ndarray) -> tuple[int, int, int, int]:
    import cv2

    return cv2.boundingRect(points)


def mask_moments(mask, intrinsics: Intrinsics, order: int = 5, pixel: str = "area") -> Moments:
    """Moments of a binary mask in normalized image coordinates.

    Parameters
    ----------
    mask : array (H, W) or (B, H, W)
        Nonzero pixels belong to the object (bool, integer or float).
    intrinsics : Intrinsics
        Maps pixel (u, v) to x = (u - cx)/fx, y = (v - cy)/fy.
    pixel : "area" or "point"
        ``"area"``: each pixel is the square it covers, integrated exactly (the moments of the
        union of pixel squares). ``"point"``: each pixel is a point at its centre weighted by the
        pixel area 1/(fx fy) (eq. 2.17 scaled; what ``cv2.moments`` computes in pixels).

    Notes
    -----
    The mask is read as horizontal runs of object pixels: a run's moments along x are the
    difference of two prefix sums of the per-pixel weights, so the cost grows with the number
    of runs, not of pixels. Sums are float64 about the centre of the bounding box.
    """
    order = _check_order(order)
    if not isinstance(intrinsics, Intrinsics):
        raise InputError("mask_moments needs camera intrinsics (an Intrinsics instance)")
    if pixel not in ("area", "point"):
        raise InputError(f"pixel must be 'area' or 'point', got {pixel!r}")
    mask = np.asarray(mask)
    if mask.ndim not in (2, 3) or mask.dtype == object:
        raise InputError(
            f"mask must be a 2-D (H, W) or 3-D (B, H, W) array, got shape {mask.shape}"
        )
    if mask.dtype.kind not in "biuf":
        raise InputError(f"mask must be boolean or numeric, got dtype {mask.dtype}")
    if mask.ndim == 3:
        parts = [mask_moments(mk, intrinsics, order, pixel) for mk in mask]
        return Moments(
            np.stack([p.m for p in parts]), np.stack([p.mu for p in parts]), order, False
        )
    if mask.dtype.kind == "f" and not np.all(np.isfinite(mask)):
        raise InputError("mask contains NaN or inf")
    if mask.dtype == np.uint8:
        binary = mask
    else:
        binary = mask.view(np.uint8) if mask.dtype == bool else (mask != 0).view(np.uint8)
    ends = _row_runs(np.ascontiguousarray(binary))
    if ends is None:
        raise InputError("empty mask: no pixel belongs to the object")
    u0, v0, w, h = _box_of(ends)  # bounding box of the object (x of an end: one past it)
    w -= 1
    x, y = ends[:, 0], ends[0::2, 1]
    px = _axis_prefix(w, float(intrinsics.fx), order, pixel)
    wy = _axis_weights(h, float(intrinsics.fy), order, pixel)
    at_ends = px.take(x - u0, axis=0).reshape(-1, 2, order + 1)
    runs = at_ends[:, 1] - at_ends[:, 0]  # (R, order+1): x-moments of each run
    m_local = (runs.T @ wy.take(y - v0, axis=0)) * order_mask(order)
    # coordinates relative to the box centre, in the normalized image plane
    ox = (u0 + (w - 1) / 2.0 - intrinsics.cx) / intrinsics.fx
    oy = (v0 + (h - 1) / 2.0 - intrinsics.cy) / intrinsics.fy
    return _from_local(m_local, ox, oy, order, discrete=False)


def coverage_moments(weights, intrinsics: Intrinsics, order: int = 5, pixel: str = "area"):
    """Moments of a coverage image: pixel (u, v) belongs to the object by ``weights[v, u]``.

    ``m_ij = sum_uv w_uv integral_pixel x^i y^j`` (``pixel="area"``; ``"point"``: at the
    centre), in normalized coordinates. With ``w`` the fraction of each pixel the object
    covers (an anti-aliased silhouette) these are the region's moments up to the variation of
    ``x^i y^j`` inside the partly covered pixels, one to two orders of magnitude closer to the
    exact ones than a binary mask's (measured on the rendered pin: centroid 5.8e-5 -> 6.5e-7,
    c2 0.11 -> 6e-4). ``weights``: (H, W), finite, >= 0, not all zero.
    """
    order = _check_order(order)
    if not isinstance(intrinsics, Intrinsics):
        raise InputError("coverage_moments needs camera intrinsics (an Intrinsics instance)")
    if pixel not in ("area", "point"):
        raise InputError(f"pixel must be 'area' or 'point', got {pixel!r}")
    w = np.asarray(weights)
    if w.ndim != 2 or w.dtype.kind not in "biuf":
        raise InputError(f"weights must be a numeric 2-D (H, W) array, got {w.dtype} {w.shape}")
    w = w.astype(float, copy=False)
    total = float(w.sum())
    if not isfinite(total):
        raise InputError("weights contain NaN or inf")
    if w.min() < 0:
        raise InputError("weights must be >= 0 (a pixel's share of the object)")
    if total <= 0:
        raise InputError("empty coverage: every weight is zero")
    h, width = w.shape
    wx = _axis_weights(width, float(intrinsics.fx), order, pixel)
    wy = _axis_weights(h, float(intrinsics.fy), order, pixel)
    m_local = ((w @ wx).T @ wy) * order_mask(order)
    ox = ((width - 1) / 2.0 - intrinsics.cx) / intrinsics.fx
    oy = ((h - 1) / 2.0 - intrinsics.cy) / intrinsics.fy
    return _from_local(m_local, ox, oy, order, discrete=False)


# ---------------------------------------------------------------------------------------------
# Point sets


def point_moments(points, order: int = 5) -> Moments:
    """Discrete moments of point sets (eqs. 2.17-2.18): m_ij = sum_k x_k^i y_k^j.

    ``points`` has shape (..., K, 2) in normalized image coordinates.
    """
    order = _check_order(order)
    pts = np.asarray(points, dtype=float) if not isinstance(points, np.ndarray) else points
    if pts.dtype == object or pts.ndim < 2 or pts.shape[-1] != 2:
        raise InputError(f"points must have shape (..., K, 2), got {np.shape(pts)}")
    if pts.shape[-2] == 0:
        raise InputError("empty point set: no points given")
    pts = pts.astype(float, copy=False)
    if not np.all(np.isfinite(pts)):
        raise InputError("points contain NaN or inf")
    origin = pts.mean(axis=-2)
    local = pts - origin[..., None, :]
    powers = np.arange(order + 1)
    xp = local[..., 0, None] ** powers  # (..., K, n+1)
    yp = local[..., 1, None] ** powers
    m_local = np.swapaxes(xp, -1, -2) @ yp * order_mask(order)
    m_local_t = np.ascontiguousarray(batch_last(m_local))
    return _from_local(m_local_t, origin[..., 0], origin[..., 1], order, discrete=True)
