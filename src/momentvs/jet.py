"""Forward-mode derivatives along the six camera velocity directions.

A :class:`Jet` carries a value ``v`` (shape ``(...)``) and its interaction matrix ``d``, stored
component-first (shape ``(6, ...)``, so that every operation runs over the contiguous batch;
``L`` gives it as ``(..., 6)``), with dv/dt = L @ (vx, vy, vz, wx, wy, wz).
Arithmetic on jets applies the chain
rule, so a feature written once as a formula of moment jets yields both its value and its exact
interaction matrix, L_f = sum_ij (df/dmu_ij) L_mu_ij, for any plane (A, B, C).
"""

from __future__ import annotations

import numpy as np


class Jet:
    """A batched value with its 1x6 interaction matrix."""

    __slots__ = ("v", "d")
    __array_priority__ = 1000  # numpy scalars defer to Jet's reflected operators

    def __init__(self, v, d):
        self.v = v
        self.d = d

    @property
    def value(self):
        """The feature value, shape (...)."""
        return self.v

    @property
    def L(self):
        """The interaction matrix row, shape (..., 6)."""
        return np.moveaxis(self.d, 0, -1)

    def __add__(self, other):
        if isinstance(other, Jet):
            return Jet(self.v + other.v, self.d + other.d)
        return Jet(self.v + other, self.d)

    __radd__ = __add__

    def __sub__(self, other):
        if isinstance(other, Jet):
            return Jet(self.v - other.v, self.d - other.d)
        return Jet(self.v - other, self.d)

    def __rsub__(self, other):
        return Jet(other - self.v, -self.d)

    def __neg__(self):
        return Jet(-self.v, -self.d)

    def __mul__(self, other):
        if isinstance(other, Jet):
            return Jet(self.v * other.v, self.d * other.v + other.d * self.v)
        return Jet(self.v * other, self.d * other)

    __rmul__ = __mul__

    def __truediv__(self, other):
        if isinstance(other, Jet):
            q = self.v / other.v
            return Jet(q, (self.d - other.d * q) / other.v)
        return Jet(self.v / other, self.d / other)

    def __rtruediv__(self, other):
        q = other / self.v
        return Jet(q, -self.d * (q / self.v))

    def __pow__(self, p: float):
        if isinstance(p, Jet):
            raise TypeError("Jet ** Jet is not supported; only constant exponents")
        if p == 2:
            return Jet(self.v * self.v, self.d * (2.0 * self.v))
        vp1 = self.v ** (p - 1)
        return Jet(vp1 * self.v, self.d * (p * vp1))

    def square(self) -> Jet:
        return Jet(self.v * self.v, self.d * (2.0 * self.v))

    def sqrt(self) -> Jet:
        r = np.sqrt(self.v)
        return Jet(r, self.d * (0.5 / r))

    def abs(self) -> Jet:
        s = np.sign(self.v)
        return Jet(np.abs(self.v), self.d * s)

    def __repr__(self) -> str:
        return f"Jet(v={self.v!r}, d={self.d!r})"


def atan2(y: Jet, x: Jet) -> Jet:
    """Jet of arctan2(y, x): d = (x dy - y dx) / (x^2 + y^2)."""
    r2 = x.v * x.v + y.v * y.v
    return Jet(np.arctan2(y.v, x.v), (y.d * x.v - x.d * y.v) / r2)
