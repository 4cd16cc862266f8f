"""Compiled interaction matrices of one view (numba): L_mij and L_muij of a region.

The same formulas as :func:`momentvs.interaction.raw_interaction_t` (eqs. 2.32-2.33) and
:func:`~momentvs.interaction.central_interaction_t` (eqs. 2.34-2.35, with the index of eq. 2.35
corrected as there), entry by entry, for a single (unbatched) region. The numpy versions cost
about 0.15 ms a view in per-call overhead on (order, order) grids, which dominated the servo
loop's feature step; these take a few microseconds. Imported (with numba) on first use.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _at(a, i, j, n):
    """a[i, j] on the (n + 1, n + 1) moment array, zero outside it."""
    if i < 0 or j < 0 or i > n or j > n:
        return 0.0
    return a[i, j]


@numba.njit(cache=True)
def region_interaction(m, mu, A, B, C, order, out_raw, out_mu):
    """Fill out_raw, out_mu (6, order, order) with L_mij, L_muij (zero where i + j >= order).

    ``m``, ``mu``: raw and central moments (n + 1, n + 1) of one region, n >= order.
    """
    n = m.shape[0] - 1
    m00 = m[0, 0]
    xg = m[1, 0] / m00
    yg = m[0, 1] / m00
    n11 = mu[1, 1] / m00
    n20 = mu[2, 0] / m00
    n02 = mu[0, 2] / m00
    out_raw[:] = 0.0
    out_mu[:] = 0.0
    for i in range(order):
        for j in range(order - i):
            fi = float(i)
            fj = float(j)
            s = fi + fj + 3.0
            r = m[i, j]
            out_raw[0, i, j] = (
                -fi * (A * r + B * _at(m, i - 1, j + 1, n) + C * _at(m, i - 1, j, n)) - A * r
            )
            out_raw[1, i, j] = (
                -fj * (A * _at(m, i + 1, j - 1, n) + B * r + C * _at(m, i, j - 1, n)) - B * r
            )
            out_raw[2, i, j] = (
                s * (A * _at(m, i + 1, j, n) + B * _at(m, i, j + 1, n) + C * r) - C * r
            )
            out_raw[3, i, j] = s * _at(m, i, j + 1, n) + fj * _at(m, i, j - 1, n)
            out_raw[4, i, j] = -s * _at(m, i + 1, j, n) - fi * _at(m, i - 1, j, n)
            out_raw[5, i, j] = fi * _at(m, i - 1, j + 1, n) - fj * _at(m, i + 1, j - 1, n)
            c = mu[i, j]
            out_mu[0, i, j] = -(fi + 1.0) * A * c - fi * B * _at(mu, i - 1, j + 1, n)
            out_mu[1, i, j] = -fj * A * _at(mu, i + 1, j - 1, n) - (fj + 1.0) * B * c
            wx = (
                s * _at(mu, i, j + 1, n)
                + fi * xg * _at(mu, i - 1, j + 1, n)
                + (fi + 2.0 * fj + 3.0) * yg * c
                - 4.0 * fi * n11 * _at(mu, i - 1, j, n)
                - 4.0 * fj * n02 * _at(mu, i, j - 1, n)
            )
            wy = (
                -s * _at(mu, i + 1, j, n)
                - (2.0 * fi + fj + 3.0) * xg * c
                - fj * yg * _at(mu, i + 1, j - 1, n)
                + 4.0 * fi * n20 * _at(mu, i - 1, j, n)
                + 4.0 * fj * n11 * _at(mu, i, j - 1, n)
            )
            out_mu[3, i, j] = wx
            out_mu[4, i, j] = wy
            out_mu[2, i, j] = -A * wy + B * wx + (fi + fj + 2.0) * C * c
            out_mu[5, i, j] = fi * _at(mu, i - 1, j + 1, n) - fj * _at(mu, i + 1, j - 1, n)


def compute(m: np.ndarray, mu: np.ndarray, plane, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(L_raw, L_mu), each (6, order, order), of one region (``plane`` = (A, B, C))."""
    out_raw = np.empty((6, order, order))
    out_mu = np.empty((6, order, order))
    A, B, C = (float(x) for x in plane)
    region_interaction(m, mu, A, B, C, order, out_raw, out_mu)
    return out_raw, out_mu
