"""The IBVS control law of eq. 2.7, v = -lambda L^+ e, with the usual practical refinements.

* per-feature gains: a diagonal gain matrix (Table 5.11), ``v = -L^+ diag(lambda) e``;
* the interaction matrix at the current features, the desired ones, or their mean
  ``0.5 (L + L*)`` (Malis 2004; ViSP's ``vpServo::MEAN``);
* an SVD pseudo-inverse with a relative singular-value threshold and optional damping
  (``sigma / (sigma^2 + mu^2)``, Levenberg-style);
* an optional adaptive gain ``lambda(|e|) = (l0 - linf) exp(-l0' |e| / (l0 - linf)) + linf``
  (ViSP's ``vpAdaptiveGain``: ``l0`` at zero error, ``linf`` far away, ``l0'`` the slope at 0);
* velocity saturation that scales the whole screw, so its direction is kept, with separate
  linear (m/s) and angular (rad/s) limits;
* angle-type feature errors (alpha, theta-u is not one) wrapped to (-pi, pi].

References: Chaumette & Hutchinson, "Visual servo control, Part I", IEEE RAM 13(4), 2006;
Malis, "Improving vision-based control using efficient second-order minimization
techniques", ICRA 2004.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from momentvs.errors import InputError
from momentvs.geometry import wrap_angle

__all__ = [
    "AdaptiveGain",
    "IBVSLaw",
    "feature_error",
    "pinv",
    "saturate",
]

INTERACTION_CHOICES = ("current", "desired", "mean")


def _finite(name: str, arr, shape=None) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if shape is not None and a.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} contains NaN or inf")
    return a


def pinv(L, rcond: float = 1e-6, damping: float = 0.0) -> np.ndarray:
    """SVD pseudo-inverse ``L^+`` (6, k) of an interaction matrix ``L`` (k, 6).

    Singular values below ``rcond * sigma_max`` are dropped; the others are inverted as
    ``sigma / (sigma^2 + damping^2)`` (``damping = 0``: the Moore-Penrose inverse of eq. 2.7,
    equal to ``(L^T L)^-1 L^T`` at full rank).
    """
    L = np.asarray(L, dtype=float)
    if L.ndim != 2:
        raise InputError(f"L must be a 2-D (k, n) matrix, got shape {L.shape}")
    if not np.all(np.isfinite(L)):
        raise InputError("L contains NaN or inf")
    if rcond < 0 or damping < 0:
        raise InputError(f"rcond and damping must be >= 0, got {rcond}, {damping}")
    U, sig, Vt = np.linalg.svd(L, full_matrices=False)
    keep = sig > rcond * (sig[0] if sig.size else 0.0)
    inv = np.zeros_like(sig)
    inv[keep] = sig[keep] / (sig[keep] ** 2 + damping**2)
    return (Vt.T * inv) @ U.T


def saturate(v, max_linear: float | None = None, max_angular: float | None = None) -> np.ndarray:
    """Scale the whole screw ``v = (vx, vy, vz, wx, wy, wz)`` so that ``|v| <= max_linear``
    (m/s) and ``|w| <= max_angular`` (rad/s), keeping its direction. ``None``: no limit."""
    v = _finite("v", v, (6,))
    scale = 1.0
    for part, lim in ((v[:3], max_linear), (v[3:], max_angular)):
        if lim is None:
            continue
        if lim <= 0:
            raise InputError(f"velocity limits must be positive, got {lim}")
        n = float(np.linalg.norm(part))
        if n > lim:
            scale = min(scale, lim / n)
    return v * scale


def feature_error(s, s_star, angles=None) -> np.ndarray:
    """``e = s - s*`` with the entries flagged in ``angles`` (bool, (k,)) wrapped to (-pi, pi]."""
    s = _finite("s", s)
    if s.ndim != 1:
        raise InputError(f"s must be a vector (k,), got shape {s.shape}")
    s_star = _finite("s_star", s_star, s.shape)
    e = s - s_star
    if angles is not None:
        angles = np.asarray(angles, dtype=bool)
        if angles.shape != s.shape:
            raise InputError(f"angles must have shape {s.shape}, got {angles.shape}")
        e = np.where(angles, wrap_angle(e), e)
    return e


@dataclass(frozen=True)
class AdaptiveGain:
    """``lambda(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf`` for ``x = |e|_inf``.

    ``l0``: gain at zero error; ``linf``: gain for a large error; ``slope0`` (``l0'``): slope
    of ``lambda`` at zero. As ViSP's ``vpAdaptiveGain``; ``l0 == linf`` gives a constant.
    """

    l0: float
    linf: float
    slope0: float

    def __post_init__(self):
        if not (self.l0 > 0 and self.linf > 0 and self.slope0 >= 0):
            raise InputError("adaptive gain needs l0 > 0, linf > 0, slope0 >= 0")
        if self.linf > self.l0:
            raise InputError("adaptive gain needs linf <= l0 (the gain falls with the error)")

    def __call__(self, x: float) -> float:
        d = self.l0 - self.linf
        if d == 0.0:
            return self.l0
        return d * float(np.exp(-self.slope0 * x / d)) + self.linf


class IBVSLaw:
    """Eq. 2.7 with per-feature gains: ``v = -L^+ diag(g) e`` (camera-frame screw, SI).

    Parameters
    ----------
    gains : float or (k,)
        Per-feature gains (1/s): to first order each error obeys ``de_i/dt = -g_i e_i`` when
        L is square and invertible (whatever the feature's unit, see ``feature_sets``).
    interaction : "current" | "desired" | "mean"
        Which L: at the current features, at the desired ones (L*), or ``0.5 (L + L*)``.
    rcond, damping : pseudo-inverse threshold (relative) and damping, see :func:`pinv`.
    adaptive : AdaptiveGain, optional
        Multiplies the gains by ``adaptive(|e|_inf) / adaptive.l0`` (so ``gains`` are the gains
        at zero error).
    max_linear, max_angular : velocity limits (m/s, rad/s), see :func:`saturate`.
    angles : (k,) bool, optional
        Features whose error is an angle, wrapped to (-pi, pi].
    """

    def __init__(
        self,
        gains=1.0,
        interaction: str = "current",
        rcond: float = 1e-6,
        damping: float = 0.0,
        adaptive: AdaptiveGain | None = None,
        max_linear: float | None = None,
        max_angular: float | None = None,
        angles=None,
    ):
        if interaction not in INTERACTION_CHOICES:
            raise InputError(
                f"interaction must be one of {', '.join(INTERACTION_CHOICES)}, got {interaction!r}"
            )
        g = _finite("gains", gains)
        if g.ndim > 1 or np.any(g < 0):
            raise InputError("gains must be a non-negative scalar or vector (k,)")
        self.gains = g
        self.interaction = interaction
        self.rcond = float(rcond)
        self.damping = float(damping)
        self.adaptive = adaptive
        self.max_linear = max_linear
        self.max_angular = max_angular
        self.angles = None if angles is None else np.asarray(angles, dtype=bool)

    def matrix(self, L, L_star=None) -> np.ndarray:
        """The interaction matrix the law inverts, per ``interaction``."""
        if self.interaction == "current":
            return L
        if L_star is None:
            raise InputError(f"interaction={self.interaction!r} needs L_star")
        return L_star if self.interaction == "desired" else 0.5 * (L + L_star)

    def __call__(self, s, s_star, L, L_star=None) -> np.ndarray:
        """Camera screw ``(vx, vy, vz, wx, wy, wz)`` (m/s, rad/s) for features ``s``."""
        e = feature_error(s, s_star, self.angles)
        return self.velocity(e, L, L_star)

    def velocity(self, e, L, L_star=None) -> np.ndarray:
        """As ``__call__``, from an error ``e`` already formed (and wrapped)."""
        e = _finite("e", e)
        k = e.shape[0] if e.ndim == 1 else -1
        if e.ndim != 1:
            raise InputError(f"e must be a vector (k,), got shape {e.shape}")
        L = _finite("L", L, (k, 6))
        if L_star is not None:
            L_star = _finite("L_star", L_star, (k, 6))
        g = np.broadcast_to(self.gains, (k,)) if self.gains.ndim == 0 else self.gains
        if g.shape != (k,):
            raise InputError(f"{g.shape[0]} gains for {k} features")
        if self.adaptive is not None:
            g = g * (self.adaptive(float(np.max(np.abs(e)))) / self.adaptive.l0)
        M = self.matrix(L, L_star)
        v = -pinv(M, self.rcond, self.damping) @ (g * e)
        return saturate(v, self.max_linear, self.max_angular)
