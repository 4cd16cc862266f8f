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

import numpy as np

from .errors import InputError
from .moments import Moments, order_mask, translate_moments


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


def _shifted(arr: np.ndarray, order: int):
    """Return get(di, dj) -> arr[..., i + di, j + dj] on the (order, order) grid, zero outside."""
    pad = [(0, 0)] * (arr.ndim - 2) + [(1, 1), (1, 1)]
    padded = np.pad(arr, pad)

    def get(di: int, dj: int) -> np.ndarray:
        return padded[..., 1 + di : 1 + di + order, 1 + dj : 1 + dj + order]

    return get


def _check(moments: Moments) -> None:
    if not isinstance(moments, Moments):
        raise InputError("interaction matrices need a Moments instance")
    if moments.order < 1:
        raise InputError("interaction matrices need moments of order >= 1")


def interaction_raw(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_mij for all i + j <= order - 1 (eqs. 2.32-2.33; discrete variant for point sets)."""
    _check(moments)
    order = moments.order
    plane = as_plane(plane, moments.batch_shape)
    A, B, C = (plane[..., k, None, None] for k in range(3))
    m = _shifted(moments.m, order)
    i = np.arange(order)[:, None].astype(float)
    j = np.arange(order)[None, :].astype(float)
    delta = 0.0 if moments.discrete else 3.0  # the divergence term of eq. 2.22
    lone = delta / 3.0  # 1 for regions, 0 for point sets
    s = i + j + delta
    m_ij = m(0, 0)
    vx = -i * (A * m_ij + B * m(-1, 1) + C * m(-1, 0)) - lone * A * m_ij
    vy = -j * (A * m(1, -1) + B * m_ij + C * m(0, -1)) - lone * B * m_ij
    vz = s * (A * m(1, 0) + B * m(0, 1) + C * m_ij) - lone * C * m_ij
    wx = s * m(0, 1) + j * m(0, -1)
    wy = -s * m(1, 0) - i * m(-1, 0)
    wz = i * m(-1, 1) - j * m(1, -1)
    L = np.stack([vx, vy, vz, wx, wy, wz], axis=-1)
    return L * order_mask(order - 1)[..., None]


def interaction_centroid(moments: Moments, plane=(0.0, 0.0, 1.0), L_raw=None):
    """(L_xg, L_yg) from L_m00, L_m10, L_m01: L_xg = (L_m10 - x_g L_m00) / m00."""
    if L_raw is None:
        L_raw = interaction_raw(moments, plane)
    m00 = moments.m00[..., None]
    L_xg = (L_raw[..., 1, 0, :] - moments.xg[..., None] * L_raw[..., 0, 0, :]) / m00
    L_yg = (L_raw[..., 0, 1, :] - moments.yg[..., None] * L_raw[..., 0, 0, :]) / m00
    return L_xg, L_yg


def interaction_central_chain(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_muij by the chain rule through mu_pq = sum C(p,k) C(q,l) (-xg)^(p-k) (-yg)^(q-l) m_kl.

    dmu_pq/dxg = -p mu_(p-1,q), so L_mu_pq = T(-xg, -yg) L_m - p mu_(p-1,q) L_xg - q mu_(p,q-1) L_yg.
    Exact for regions and point sets alike.
    """
    _check(moments)
    order = moments.order
    L_raw = interaction_raw(moments, plane)
    L_xg, L_yg = interaction_centroid(moments, plane, L_raw)
    # translate each of the six velocity components like a moment array
    L_t = np.moveaxis(L_raw, -1, -3)  # (..., 6, order, order)
    shifted = translate_moments(L_t, -moments.xg[..., None], -moments.yg[..., None], order - 1)
    L = np.moveaxis(shifted, -3, -1)
    mu = _shifted(moments.mu, order)
    p = np.arange(order)[:, None].astype(float)
    q = np.arange(order)[None, :].astype(float)
    L = L - (p * mu(-1, 0))[..., None] * L_xg[..., None, None, :]
    L = L - (q * mu(0, -1))[..., None] * L_yg[..., None, None, :]
    return L * order_mask(order - 1)[..., None]


def interaction_central(moments: Moments, plane=(0.0, 0.0, 1.0)) -> np.ndarray:
    """L_muij for all i + j <= order - 1: eqs. 2.34-2.35 for regions, the chain rule for points.

    Eq. 2.35 as printed in the thesis drops an index in mu_wx; the first term is
    (i + j + 3) mu_(i,j+1) as in Chaumette (2004), eq. 15.
    """
    _check(moments)
    if moments.discrete:
        return interaction_central_chain(moments, plane)
    order = moments.order
    plane = as_plane(plane, moments.batch_shape)
    A, B, C = (plane[..., k, None, None] for k in range(3))
    mu = _shifted(moments.mu, order)
    i = np.arange(order)[:, None].astype(float)
    j = np.arange(order)[None, :].astype(float)
    m00 = moments.m00[..., None, None]
    xg = moments.xg[..., None, None]
    yg = moments.yg[..., None, None]
    n11 = moments.mu[..., 1, 1, None, None] / m00
    n20 = moments.mu[..., 2, 0, None, None] / m00
    n02 = moments.mu[..., 0, 2, None, None] / m00
    mu_ij = mu(0, 0)
    vx = -(i + 1) * A * mu_ij - i * B * mu(-1, 1)
    vy = -j * A * mu(1, -1) - (j + 1) * B * mu_ij
    wx = (
        (i + j + 3) * mu(0, 1)
        + i * xg * mu(-1, 1)
        + (i + 2 * j + 3) * yg * mu_ij
        - 4 * i * n11 * mu(-1, 0)
        - 4 * j * n02 * mu(0, -1)
    )
    wy = (
        -(i + j + 3) * mu(1, 0)
        - (2 * i + j + 3) * xg * mu_ij
        - j * yg * mu(1, -1)
        + 4 * i * n20 * mu(-1, 0)
        + 4 * j * n11 * mu(0, -1)
    )
    vz = -A * wy + B * wx + (i + j + 2) * C * mu_ij
    wz = i * mu(-1, 1) - j * mu(1, -1)
    L = np.stack([vx, vy, vz, wx, wy, wz], axis=-1)
    return L * order_mask(order - 1)[..., None]
