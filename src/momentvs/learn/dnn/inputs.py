"""Inputs and targets of the DNN pose features (thesis 5.1, 5.4, 5.5.2), numpy only.

Input sets (names are the columns of :func:`input_matrix`):

============  =================================================================  ==========
name          columns                                                            thesis
============  =================================================================  ==========
moments10     m00, xg, yg, mu11, mu20, mu02, mu21, mu12, mu30, mu03              Tab. 5.5-5.6
thesis15      moments10 + alpha, c1, c2, c3, c4                                  Tab. 5.7-5.9
extended      m00, xg, yg, the 18 scale-normalized eta_pq (2 <= p+q <= 5),       ours
              cos alpha, sin alpha, c1..c4, 1/sqrt(m00)
============  =================================================================  ==========

``eta_pq = mu_pq / m00^(1 + (p+q)/2)`` (as Hu's invariants use) removes the scale that the
raw mu_pq share with the distance; ``1/sqrt(m00)`` grows with depth like Z; cos/sin of alpha
avoid the jump of alpha at +-pi. The values equal those of :func:`momentvs.features.
compute_features` (tested) without their interaction matrices, so one frame costs a few
microseconds.

Targets are the pose as the thesis prints it (x, y, z mm, rx, ry, rz deg) with rx in [0, 360)
(the "negative rx + 360" wrap of 5.4, already the data set's convention).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from momentvs.errors import InputError

__all__ = [
    "INPUT_SETS",
    "POSE_NAMES",
    "TABLE_5_4_RANGES",
    "input_matrix",
    "input_vector",
    "valid_rows",
]

_MOMENTS10 = ("m00", "xg", "yg", "mu11", "mu20", "mu02", "mu21", "mu12", "mu30", "mu03")
_ETA = tuple(f"eta{p}{o - p}" for o in range(2, 6) for p in range(o, -1, -1))
INPUT_SETS: dict[str, tuple[str, ...]] = {
    "moments10": _MOMENTS10,
    "thesis15": _MOMENTS10 + ("alpha", "c1", "c2", "c3", "c4"),
    "extended": ("m00", "xg", "yg") + _ETA
    + ("cos_alpha", "sin_alpha", "c1", "c2", "c3", "c4", "inv_sqrt_m00"),
}  # fmt: skip
#: Output names and units (thesis 5.5 tables).
POSE_NAMES = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
#: Table 5.4: range of each pose element over the thesis' data set (mm, deg), for scaled MAE.
TABLE_5_4_RANGES = (254.04, 300.0, 350.0, 110.59, 111.68, 246.47)


def _alpha(mu: np.ndarray) -> np.ndarray:
    """alpha (eq. 2.39) with the branch of :func:`momentvs.features` (positive skewness)."""
    a0 = 0.5 * np.arctan2(2.0 * mu[..., 1, 1], mu[..., 2, 0] - mu[..., 0, 2])
    co, si = np.cos(a0), np.sin(a0)
    skew = (mu[..., 3, 0] * co**3 + 3 * mu[..., 2, 1] * co**2 * si
            + 3 * mu[..., 1, 2] * co * si**2 + mu[..., 0, 3] * si**3)  # fmt: skip
    a = a0 + np.pi * (skew < 0)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _tahri(mu: np.ndarray) -> tuple[np.ndarray, ...]:
    """c1..c4 of eq. 5.4 with [T05]'s I5, I6 (see :mod:`momentvs.features`)."""
    return _tahri_values(mu[..., 2, 0], mu[..., 1, 1], mu[..., 0, 2], mu[..., 3, 0],
                         mu[..., 2, 1], mu[..., 1, 2], mu[..., 0, 3])  # fmt: skip


def _tahri_values(u20, u11, u02, u30, u21, u12, u03):
    """c1..c4 from the central moments (floats or arrays alike)."""
    i1 = u11**2 - u20 * u02
    i2 = (u20 - u02) ** 2 + 4.0 * u11**2
    i3 = (u30 - 3.0 * u12) ** 2 + (3.0 * u21 - u03) ** 2
    i4 = (u30 + u12) ** 2 + (u21 + u03) ** 2
    i5 = (6.0 * u30 * u21 * u12 * u03 - u30**2 * u03**2 - 4.0 * u30 * u12**3
          - 4.0 * u21**3 * u03 + 3.0 * u21**2 * u12**2)  # fmt: skip
    i6 = (3.0 * u12**4 + 2.0 * u30 * u12**3 + (3.0 * u30**2 - 6.0 * u03 * u21) * u12**2
          - 6.0 * u30 * u21 * (u21 + u03) * u12 + 2.0 * u30**2 * u03**2
          + 2.0 * u21**3 * u03 + 3.0 * u21**2 * u03**2 + 3.0 * u21**4)  # fmt: skip
    i7 = ((3.0 * u21 + 2.0 * u03) * u12**3 + 3.0 * u30 * (u03 + 2.0 * u21) * u12**2
          - 3.0 * u21 * (u30 + u03 + u21) * (u03 + u21 - u30) * u12
          + u30 * (u03**3 - u30**2 * u03 - 2.0 * u21**3 - 3.0 * u03 * u21**2))  # fmt: skip
    return i1 / i2, i3 / i4, i5 / i6, i7 / i6


def _columns(m: np.ndarray, mu: np.ndarray, names) -> dict[str, np.ndarray]:
    m00 = m[..., 0, 0]
    cols: dict[str, np.ndarray] = {"m00": m00, "xg": m[..., 1, 0] / m00, "yg": m[..., 0, 1] / m00}
    need = set(names)
    for p in range(mu.shape[-2]):
        for q in range(mu.shape[-1] - p):
            if f"mu{p}{q}" in need:
                cols[f"mu{p}{q}"] = mu[..., p, q]
            if f"eta{p}{q}" in need:
                cols[f"eta{p}{q}"] = mu[..., p, q] / m00 ** (1.0 + (p + q) / 2.0)
    if need & {"alpha", "cos_alpha", "sin_alpha"}:
        a = _alpha(mu)
        cols.update(alpha=a, cos_alpha=np.cos(a), sin_alpha=np.sin(a))
    if need & {"c1", "c2", "c3", "c4"}:
        cols.update(zip(("c1", "c2", "c3", "c4"), _tahri(mu), strict=True))
    if "inv_sqrt_m00" in need:
        cols["inv_sqrt_m00"] = 1.0 / np.sqrt(m00)
    return cols


def _resolve(names) -> tuple[str, ...]:
    if isinstance(names, str):
        if names not in INPUT_SETS:
            raise InputError(f"unknown input set {names!r}; known: {', '.join(INPUT_SETS)}")
        return INPUT_SETS[names]
    return tuple(names)


def input_matrix(m, mu, names="thesis15") -> np.ndarray:
    """DNN inputs (N, k) float64 from raw and central moments (N, n, n) (thesis 5.1, 5.5.2).

    ``names`` is an input-set name of :data:`INPUT_SETS` or a sequence of column names.
    """
    m = np.asarray(m, dtype=float)
    mu = np.asarray(mu, dtype=float)
    names = _resolve(names)
    if m.shape != mu.shape or m.ndim < 2 or m.shape[-1] < 4:
        raise InputError(f"m and mu must be (..., n, n) with n >= 4, got {m.shape}, {mu.shape}")
    cols = _columns(m, mu, names)
    missing = [n for n in names if n not in cols]
    if missing:
        raise InputError(f"unknown or unavailable DNN input(s) {missing} for moments {m.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([cols[n] for n in names], axis=-1)


@functools.lru_cache(maxsize=32)
def _plan(names: tuple[str, ...]):
    """What :func:`input_vector` computes for ``names``: moment columns and feature flags."""
    mom = []
    for n in names:
        if n.startswith("mu") and len(n) == 4:
            mom.append((n, int(n[2]), int(n[3]), 0.0))
        elif n.startswith("eta") and len(n) == 5:
            p, q = int(n[3]), int(n[4])
            mom.append((n, p, q, 1.0 + (p + q) / 2.0))
    need = set(names)
    flags = (bool(need & {"alpha", "cos_alpha", "sin_alpha"}),
             bool(need & {"c1", "c2", "c3", "c4"}), "inv_sqrt_m00" in need)  # fmt: skip
    return names, tuple(mom), flags


def input_vector(moments, names="thesis15") -> np.ndarray:
    """Inputs (k,) of one view from a :class:`~momentvs.moments.Moments` (servo loop).

    The same values as :func:`input_matrix` computed on Python floats: numpy's per-call
    overhead on 0-d arrays would cost ~0.1 ms a frame.
    """
    names, mom, flags = _plan(_resolve(names))
    m, mu = moments.m.tolist(), moments.mu.tolist()
    m00 = m[0][0]
    c = {"m00": m00, "xg": m[1][0] / m00, "yg": m[0][1] / m00}
    for n, p, q, e in mom:
        c[n] = mu[p][q] if e == 0.0 else mu[p][q] / m00**e
    u20, u11, u02 = mu[2][0], mu[1][1], mu[0][2]
    u30, u21, u12, u03 = mu[3][0], mu[2][1], mu[1][2], mu[0][3]
    if flags[0]:
        a = 0.5 * math.atan2(2.0 * u11, u20 - u02)
        co, si = math.cos(a), math.sin(a)
        skew = u30 * co**3 + 3 * u21 * co**2 * si + 3 * u12 * co * si**2 + u03 * si**3
        if skew < 0:
            a, co, si = a + math.pi, -co, -si
        c.update(alpha=math.pi - (math.pi - a) % (2.0 * math.pi), cos_alpha=co, sin_alpha=si)
    if flags[1]:
        cs = _tahri_values(u20, u11, u02, u30, u21, u12, u03)
        c.update(zip(("c1", "c2", "c3", "c4"), cs, strict=True))
    if flags[2]:
        c["inv_sqrt_m00"] = 1.0 / math.sqrt(m00)
    try:
        return np.array([c[n] for n in names])
    except KeyError as exc:
        raise InputError(f"unknown DNN input {exc.args[0]!r}") from None


def valid_rows(ds, X: np.ndarray | None = None) -> np.ndarray:
    """Samples usable for learning: valid (thesis 3.4) with finite moments and inputs."""
    ok = np.asarray(ds["valid"], bool) & np.all(np.isfinite(ds["pose"]), axis=1)
    if X is not None:
        ok &= np.all(np.isfinite(X), axis=1)
    return ok
