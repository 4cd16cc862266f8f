"""Interaction matrices of raw and central image moments for a planar object (Chaumette 2004).

The object lies on the plane 1/Z = A x + B y + C (eq. 2.29) in the camera frame. For a region
(dense object), L_mij follows eqs. 2.32-2.33 and L_muij eqs. 2.34-2.35. For a discrete point set
(eqs. 2.17-2.18) the divergence term of eq. 2.22 vanishes, which gives the same expressions with
(i + j + 3) replaced by (i + j) and the lone -A m_ij, -B m_ij, -C m_ij terms dropped; its
central-moment matrices follow by the chain rule from the raw ones.

Both functions return arrays ``L[..., i, j, :]`` (the 1x6 row of m_ij or mu_ij) of shape
``(..., order, order, 6)``, valid for i + j <= order - 1: the matrix of a moment of order n needs
the moments of order n + 1.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from momentvs.errors import InputError
from momentvs.moments import Moments, _translate_t, batch_last, order_mask


def as_plane(plane, batch_shape: tuple[int, ...]) -> np.ndarray:
    """Broadcast (A, B, C) to ``batch_shape + (3,)``, checking it is finite."""
    arr = np.asarray(plane, dtype=float)
    if arr.shape[-1:] != (3,):
        raise InputError(f"plane must be (A, B, C) with shape (..., 3), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("plane (A, B, C) contains NaN or inf")
    try:
        return np.broadcast_to(arr, batch_shape + (3,))
    except ValueError:
        raise InputError(
            f"plane of shape {arr.shape} does not match the moments' batch shape {batch_shape}"
        ) from None


def _shifted(arr_t: np.ndarray, order: int):
    """For batch-last arr_t (n, n, ...): get(di, dj) -> arr[i + di, j + dj] on the (order, order)
    grid, zero outside."""
    padded = np.zeros((arr_t.shape[0] + 2, arr_t.shape[1] + 2) + arr_t.shape[2:])
    padded[1:-1, 1:-1] = arr_t

    def get(di: int, dj: int) -> np.ndarray:
        return padded[1 + di : 1 + di + order, 1 + dj : 1 + dj + order]

    return get


@lru_cache(maxsize=32)
def _grid(order: int, batch_ndim: int):
    """Index grids i, j and the mask i + j <= order - 1, shaped to broadcast over the batch."""
    shape = (order, order) + (1,) * batch_ndim
    i = np.arange(order, dtype=float).reshape((order, 1) + (1,) * batch_ndim)
    j = np.arange(order, dtype=float).reshape((1, order) + (1,) * batch_ndim)
    mask = order_mask(order - 1).reshape(shape)
    for a in (i, j):
        a.flags.writeable = False
    return i, j, mask


def _check(moments: Moments) -> None:
    if not isinstance(moments, Moments):
        raise InputError("interaction matrices need a Moments instance")


def _plane_t(moments: Moments, plane, checked: bool):
    if not checked:
        plane = as_plane(plane, moments.batch_shape)
    return plane[..., 0], plane[..., 1], plane[..., 2]


def _to_public(L_t: np.ndarray) -> np.ndarray:
    """(6, order, order, ...) -> (..., order, order, 6)."""
    return np.moveaxis(L_t, (0, 1, 2), (-1, -3, -2))


def raw_interaction_t(moments: Moments, plane, checked: bool = False) -> np.ndarray:
    """Batch-last L_mij, shape (6, order, order, ...): eqs. 2.32-2.33 (point-set variant).

    ``checked``: the plane is already a finite array of shape batch + (3,) (from as_plane).
    """
    order = moments.order
    A, B, C = _plane_t(moments, plane, checked)
    m = _shifted(batch_last(moments.m), order)
    i, j, mask = _grid(order, len(moments.batch_shape))
    delta = 0.0 if moments.discrete else 3.0  # the divergence term of eq. 2.22
    lone = delta / 3.0  # 1 for regions, 0 for point sets
    s = i + j + delta
    m_ij = m(0, 0)
    L = np.empty((6, order, order) + moments.batch_shape)
    L[0] = -i * (A * m_ij + B * m(-1, 1) + C * m(-1, 0)) - lone * A * m_ij
    L[1] = -j * (A * m(1, -1) + B * m_ij + C * m(0, -1)) - lone * B * m_ij
    L[2] = s * (A * m(1, 0) + B * m(0, 1) + C * m_ij) - lone * C * m_ij
    L[3] = s * m(0, 1) + j * m(0, -1)
    L[4] = -s * m(1, 0) - i * m(-1, 0)
    L[5] = i * m(-1, 1) - j * m(1, -1)
    return L * mask


def interaction_raw(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_mij for all i + j <= order - 1 (eqs. 2.32-2.33; discrete variant for point sets)."""
    _check(moments)
    return _to_public(raw_interaction_t(moments, plane))


def _centroid_t(moments: Moments, L_raw_t: np.ndarray):
    m00 = moments.m00
    L_xg = (L_raw_t[:, 1, 0] - moments.xg * L_raw_t[:, 0, 0]) / m00
    L_yg = (L_raw_t[:, 0, 1] - moments.yg * L_raw_t[:, 0, 0]) / m00
    return L_xg, L_yg


def interaction_centroid(moments: Moments, plane=(0.0, 0.0, 1.0)):
    """(L_xg, L_yg), each (..., 6), from L_m00, L_m10, L_m01: L_xg = (L_m10 - x_g L_m00) / m00."""
    _check(moments)
    L_xg, L_yg = _centroid_t(moments, raw_interaction_t(moments, plane))
    return np.moveaxis(L_xg, 0, -1), np.moveaxis(L_yg, 0, -1)


def interaction_central_chain(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_muij by the chain rule through mu_pq = sum C(p,k) C(q,l) (-xg)^(p-k) (-yg)^(q-l) m_kl.

    dmu_pq/dxg = -p mu_(p-1,q), so
    L_mu_pq = T(-xg, -yg) L_m - p mu_(p-1,q) L_xg - q mu_(p,q-1) L_yg.
    Exact for regions and point sets alike.
    """
    _check(moments)
    return _to_public(_central_chain_t(moments, plane))


def _central_chain_t(moments: Moments, plane) -> np.ndarray:
    order = moments.order
    L_raw = raw_interaction_t(moments, plane)
    L_xg, L_yg = _centroid_t(moments, L_raw)
    # translate each of the six velocity components like a moment array: axes (o, o, 6, ...)
    L = np.moveaxis(
        _translate_t(np.moveaxis(L_raw, 0, 2), -moments.xg, -moments.yg, order - 1), 2, 0
    )
    mu = _shifted(batch_last(moments.mu), order)
    i, j, mask = _grid(order, len(moments.batch_shape))
    L = L - (i * mu(-1, 0))[None] * L_xg[:, None, None]
    L = L - (j * mu(0, -1))[None] * L_yg[:, None, None]
    return L * mask


def central_interaction_t(moments: Moments, plane, checked: bool = False) -> np.ndarray:
    """Batch-last L_muij, shape (6, order, order, ...); see :func:`interaction_central`."""
    if moments.discrete:
        return _central_chain_t(moments, plane)
    order = moments.order
    A, B, C = _plane_t(moments, plane, checked)
    mu_t = batch_last(moments.mu)
    mu = _shifted(mu_t, order)
    i, j, mask = _grid(order, len(moments.batch_shape))
    m00 = moments.m00
    xg, yg = moments.xg, moments.yg
    n11, n20, n02 = mu_t[1, 1] / m00, mu_t[2, 0] / m00, mu_t[0, 2] / m00
    mu_ij = mu(0, 0)
    L = np.empty((6, order, order) + moments.batch_shape)
    L[0] = -(i + 1) * A * mu_ij - i * B * mu(-1, 1)
    L[1] = -j * A * mu(1, -1) - (j + 1) * B * mu_ij
    L[3] = (
        (i + j + 3) * mu(0, 1)
        + i * xg * mu(-1, 1)
        + (i + 2 * j + 3) * yg * mu_ij
        - 4 * i * n11 * mu(-1, 0)
        - 4 * j * n02 * mu(0, -1)
    )
    L[4] = (
        -(i + j + 3) * mu(1, 0)
        - (2 * i + j + 3) * xg * mu_ij
        - j * yg * mu(1, -1)
        + 4 * i * n20 * mu(-1, 0)
        + 4 * j * n11 * mu(0, -1)
    )
    L[2] = -A * L[4] + B * L[3] + (i + j + 2) * C * mu_ij
    L[5] = i * mu(-1, 1) - j * mu(1, -1)
    return L * mask


def interaction_central(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_muij for all i + j <= order - 1: eqs. 2.34-2.35 for regions, the chain rule for points.

    Eq. 2.35 as printed in the thesis drops an index in mu_wx; the first term is
    (i + j + 3) mu_(i,j+1) as in Chaumette (2004), eq. 15.
    """
    _check(moments)
    return _to_public(central_interaction_t(moments, plane))
