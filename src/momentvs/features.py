"""Moment features, each with its value and its 1x6 interaction matrix for a plane (A, B, C).

Every feature is written once as a formula of moment :class:`~momentvs.jet.Jet` s, whose
interaction matrices come from eqs. 2.33 and 2.35, so the matrix of each feature is exact for a
tilted plane and reduces to the parallel forms of the thesis (eqs. 2.37, 2.38, 2.41, 2.46) when
A = B = 0. Names follow ``DESIGN.md``:

==============  ==========================================================  ================
name            definition                                                  reference
==============  ==========================================================  ================
xg, yg, a       centroid m10/m00, m01/m00 and area m00                      eq. 2.37
an, xn, yn      an = Z* sqrt(a*/a), xn = an xg, yn = an yg                  eq. 2.38, [T05]
alpha           1/2 atan2(2 mu11, mu20 - mu02), branch fixed by 3rd order   eqs. 2.39-2.42
hu1..hu7        Hu's invariants of eta_pq = mu_pq / m00^(1+(p+q)/2)         [Hu62]
I1, I2, I3      c1^2 + s1^2, c2^2 + s2^2, mu20 + mu02                       eqs. 2.43-2.44
px, py          I1 / I3^2, m00 I2 / I3^3                                    eq. 2.45
sx_c, sy_c      (c2 c3 + s2 s3)/K, (s2 c3 - c2 s3)/K                        eqs. 2.47-2.48
sx_liu, sy_liu  0.1 - (c1 c2 + s1 s2)/I3^(9/4), (s1 c2 - c1 s2)/I3^(9/4)    eq. 2.50
sx_liu_large,   the same with |mu20 - mu02| in place of I3 (large objects)  eq. 2.50, text
sy_liu_large
c1..c4          Tahri-Chaumette invariants I1/I2, I3/I4, I5/I6, I7/I6       eq. 5.4, [T05]
==============  ==========================================================  ================

[T05] Tahri & Chaumette, "Point-based and region-based image moments for visual servoing of
planar objects", IEEE T-RO 21(6), 2005. [Hu62] Hu, "Visual pattern recognition by moment
invariants", IRE Trans. Inf. Theory, 1962.

Two departures from the printed thesis, both checked by the tests: eq. 5.4's I5 and I6 carry
transcription errors (``6 mu30 mu21^3`` for ``6 mu30 mu21 mu12 mu03``; ``6 mu12^4`` and
``-12 mu21 mu12^2 mu03`` for ``3 mu12^4`` and ``-6 mu21 mu12^2 mu03``), which break their
rotation invariance; we use [T05]'s. Hu's invariants are taken on the scale-normalized eta_pq as
is standard (and as OpenCV computes them); I1, I2, I3 are the thesis' eq. 2.43 on mu_pq.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from momentvs import jet
from momentvs.compiled import lazy_kernel
from momentvs.errors import InputError
from momentvs.geometry import wrap_angle
from momentvs.interaction import as_plane, central_interaction_t, raw_interaction_t
from momentvs.jet import Jet
from momentvs.moments import Moments

#: Equation of the thesis (or paper) defining each feature.
EQUATIONS: dict[str, str] = {
    "xg": "2.37",
    "yg": "2.37",
    "a": "2.37",
    "an": "2.38 [T05]",
    "xn": "2.38 [T05]",
    "yn": "2.38 [T05]",
    "alpha": "2.39-2.42",
    **{f"hu{k}": "[Hu62]" for k in range(1, 8)},
    "I1": "2.43-2.44",
    "I2": "2.43-2.44",
    "I3": "2.43-2.44",
    "px": "2.45",
    "py": "2.45",
    "sx_c": "2.47-2.48",
    "sy_c": "2.47-2.48",
    "sx_liu": "2.50",
    "sy_liu": "2.50",
    "sx_liu_large": "2.50 (large objects)",
    "sy_liu_large": "2.50 (large objects)",
    **{f"c{k}": "5.4 [T05]" for k in range(1, 5)},
}

#: All feature names, in a stable order.
FEATURE_NAMES: tuple[str, ...] = tuple(EQUATIONS)

# highest moment order each feature uses (its interaction matrix needs one more)
_ORDER = {"xg": 1, "yg": 1, "a": 0, "an": 0, "xn": 1, "yn": 1, "I3": 2, "I1": 2, "px": 2}
_ORDER.update({"hu1": 2, "hu2": 2})  # everything else uses third-order moments


_CHUNK = 16384  # objects per block when computing long batches


def _needed_order(name: str) -> int:
    return _ORDER.get(name, 3)


_KERNEL: list = []


def _interaction_kernel():
    """:func:`momentvs.interaction_kernel.compute` (numba, imported on first use), or None."""
    return lazy_kernel(_KERNEL, "momentvs.interaction_kernel", "compute")


class FeatureContext:
    """Moment jets of one batch, shared by all features; sub-expressions are computed once."""

    def __init__(
        self,
        moments: Moments,
        plane=(0.0, 0.0, 1.0),
        a_star: float = 1.0,
        z_star: float = 1.0,
        alpha_ref=None,
    ):
        if not isinstance(moments, Moments):
            raise InputError("features need a Moments instance (see momentvs.moments)")
        if a_star <= 0 or z_star <= 0 or not np.isfinite(a_star) or not np.isfinite(z_star):
            raise InputError(f"a_star and z_star must be positive, got {a_star}, {z_star}")
        if np.any(moments.m00 <= 0):
            raise InputError("features need moments with m00 > 0")
        self.moments = moments
        self.plane = as_plane(plane, moments.batch_shape)
        self.a_star = float(a_star)
        self.z_star = float(z_star)
        self.alpha_ref = alpha_ref
        kernel = _interaction_kernel() if moments.batch_shape == () else None
        if kernel is not None and not moments.discrete:  # one region: compiled, same values
            m = np.ascontiguousarray(moments.m, dtype=float)
            mu = np.ascontiguousarray(moments.mu, dtype=float)
            self._L_raw, self._L_mu = kernel(m, mu, self.plane, moments.order)
        else:
            self._L_raw = raw_interaction_t(moments, self.plane, checked=True)  # (6, o, o, ...)
            self._L_mu = central_interaction_t(moments, self.plane, checked=True)
        self._cache: dict[str, Jet] = {}

    def _moment(self, kind: str, i: int, j: int) -> Jet:
        key = f"{kind}{i}{j}"
        if key not in self._cache:
            if i + j > self.moments.order - 1:
                raise InputError(
                    f"the interaction matrix of {key} needs moments of order {i + j + 1}; "
                    f"these have order {self.moments.order}"
                )
            values, L = (
                (self.moments.mu, self._L_mu) if kind == "mu" else (self.moments.m, self._L_raw)
            )
            self._cache[key] = Jet(values[..., i, j], L[:, i, j])
        return self._cache[key]

    def mu(self, i: int, j: int) -> Jet:
        """Jet of mu_ij."""
        return self._moment("mu", i, j)

    def m(self, i: int, j: int) -> Jet:
        """Jet of m_ij."""
        return self._moment("m", i, j)

    def get(self, name: str) -> Jet:
        """Jet of a named feature or intermediate quantity."""
        if name not in self._cache:
            try:
                rule = _RULES[name]
            except KeyError:
                raise InputError(
                    f"unknown feature {name!r}; known features: {', '.join(FEATURE_NAMES)}"
                ) from None
            self._cache[name] = rule(self)
        return self._cache[name]


_RULES: dict[str, Callable[[FeatureContext], Jet]] = {}


def _rule(name: str):
    def register(fn):
        _RULES[name] = fn
        return fn

    return register


# --- translation features (eqs. 2.37, 2.38)
_rule("a")(lambda c: c.m(0, 0))
_rule("xg")(lambda c: c.m(1, 0) / c.get("a"))
_rule("yg")(lambda c: c.m(0, 1) / c.get("a"))
_rule("an")(lambda c: (c.z_star * np.sqrt(c.a_star)) * c.get("a") ** -0.5)
_rule("xn")(lambda c: c.get("an") * c.get("xg"))
_rule("yn")(lambda c: c.get("an") * c.get("yg"))

# --- Hu's c, s (eq. 2.44) and I1, I2, I3 (eq. 2.43)
_rule("_c1")(lambda c: c.mu(2, 0) - c.mu(0, 2))
_rule("_s1")(lambda c: 2.0 * c.mu(1, 1))
_rule("_c2")(lambda c: c.mu(0, 3) - 3.0 * c.mu(2, 1))
_rule("_s2")(lambda c: c.mu(3, 0) - 3.0 * c.mu(1, 2))
_rule("_c3")(lambda c: c.get("_c1").square() - c.get("_s1").square())
_rule("_s3")(lambda c: 2.0 * c.get("_s1") * c.get("_c1"))
_rule("I1")(lambda c: c.get("_c1").square() + c.get("_s1").square())
_rule("I2")(lambda c: c.get("_c2").square() + c.get("_s2").square())
_rule("I3")(lambda c: c.mu(2, 0) + c.mu(0, 2))

# --- Chaumette's px, py (eq. 2.45) and sx, sy (eqs. 2.47-2.48)
_rule("px")(lambda c: c.get("I1") / c.get("I3").square())
_rule("py")(lambda c: c.get("a") * c.get("I2") / c.get("I3") ** 3)
_rule("_K")(lambda c: c.get("I1") * c.get("I3") ** 1.5 / c.get("a").sqrt())
_rule("sx_c")(lambda c: (c.get("_c2") * c.get("_c3") + c.get("_s2") * c.get("_s3")) / c.get("_K"))
_rule("sy_c")(lambda c: (c.get("_s2") * c.get("_c3") - c.get("_c2") * c.get("_s3")) / c.get("_K"))

# --- Liu et al. (eq. 2.50), and its large-object variant
_rule("_liu_num_x")(lambda c: c.get("_c1") * c.get("_c2") + c.get("_s1") * c.get("_s2"))
_rule("_liu_num_y")(lambda c: c.get("_s1") * c.get("_c2") - c.get("_c1") * c.get("_s2"))
_rule("sx_liu")(lambda c: 0.1 - c.get("_liu_num_x") / c.get("I3") ** 2.25)
_rule("sy_liu")(lambda c: c.get("_liu_num_y") / c.get("I3") ** 2.25)
_rule("_liu_large_den")(lambda c: c.get("_c1").abs() ** 2.25)
_rule("sx_liu_large")(lambda c: 0.1 - c.get("_liu_num_x") / c.get("_liu_large_den"))
_rule("sy_liu_large")(lambda c: c.get("_liu_num_y") / c.get("_liu_large_den"))


# --- orientation (eqs. 2.39-2.42)
@_rule("alpha")
def _alpha(c: FeatureContext) -> Jet:
    """alpha = 1/2 atan2(2 mu11, mu20 - mu02), made unique modulo 2 pi.

    atan2 gives alpha modulo pi. Without a reference the branch is the one along which the
    third-order moment of the object, mu30 cos^3 + 3 mu21 cos^2 sin + 3 mu12 cos sin^2 +
    mu03 sin^3, is positive (the heavier side of a non-symmetric object); with ``alpha_ref`` it
    is the branch nearest the reference. Result in (-pi, pi].
    """
    half = 0.5 * jet.atan2(c.get("_s1"), c.get("_c1"))
    a0 = half.v
    if c.alpha_ref is None:
        co, si = np.cos(a0), np.sin(a0)
        mu = c.moments.mu
        skew = (
            mu[..., 3, 0] * co**3
            + 3 * mu[..., 2, 1] * co**2 * si
            + 3 * mu[..., 1, 2] * co * si**2
            + mu[..., 0, 3] * si**3
        )
        flip = skew < 0
    else:
        ref = np.asarray(c.alpha_ref, dtype=float)
        flip = np.abs(wrap_angle(a0 - ref)) > np.pi / 2
    return Jet(wrap_angle(a0 + np.pi * flip), half.d)


# --- Hu's seven invariants on eta_pq = mu_pq / m00^(1 + (p+q)/2)
def _eta(c: FeatureContext, i: int, j: int) -> Jet:
    key = f"_eta{i}{j}"
    if key not in c._cache:
        c._cache[key] = c.mu(i, j) * c.get("a") ** (-1.0 - (i + j) / 2.0)
    return c._cache[key]


def _hu_terms(c: FeatureContext):
    e = lambda i, j: _eta(c, i, j)  # noqa: E731
    t1 = e(3, 0) + e(1, 2)  # eta30 + eta12
    t2 = e(2, 1) + e(0, 3)  # eta21 + eta03
    d1 = e(3, 0) - 3.0 * e(1, 2)
    d2 = 3.0 * e(2, 1) - e(0, 3)
    return e, t1, t2, d1, d2


_rule("hu1")(lambda c: _eta(c, 2, 0) + _eta(c, 0, 2))
_rule("hu2")(lambda c: (_eta(c, 2, 0) - _eta(c, 0, 2)).square() + 4.0 * _eta(c, 1, 1).square())


@_rule("hu3")
def _hu3(c):
    _, _, _, d1, d2 = _hu_terms(c)
    return d1.square() + d2.square()


@_rule("hu4")
def _hu4(c):
    _, t1, t2, _, _ = _hu_terms(c)
    return t1.square() + t2.square()


@_rule("hu5")
def _hu5(c):
    _, t1, t2, d1, d2 = _hu_terms(c)
    a, b = t1.square(), t2.square()
    return d1 * t1 * (a - 3.0 * b) + d2 * t2 * (3.0 * a - b)


@_rule("hu6")
def _hu6(c):
    e, t1, t2, _, _ = _hu_terms(c)
    return (e(2, 0) - e(0, 2)) * (t1.square() - t2.square()) + 4.0 * e(1, 1) * t1 * t2


@_rule("hu7")
def _hu7(c):
    _, t1, t2, d1, d2 = _hu_terms(c)
    a, b = t1.square(), t2.square()
    return d2 * t1 * (a - 3.0 * b) - d1 * t2 * (3.0 * a - b)


# --- Tahri & Chaumette's invariants (eq. 5.4 with [T05]'s I5, I6)
def _tahri(c: FeatureContext) -> dict[str, Jet]:
    if "_tahri" in c._cache:
        return c._cache["_tahri"]
    u30, u21, u12, u03 = c.mu(3, 0), c.mu(2, 1), c.mu(1, 2), c.mu(0, 3)
    u20, u11, u02 = c.mu(2, 0), c.mu(1, 1), c.mu(0, 2)
    u30_2, u21_2, u12_2, u03_2 = u30.square(), u21.square(), u12.square(), u03.square()
    u21_3, u12_3 = u21_2 * u21, u12_2 * u12
    inv = {
        "I1": u11.square() - u20 * u02,
        "I2": (u20 - u02).square() + 4.0 * u11.square(),
        "I3": (u30 - 3.0 * u12).square() + (3.0 * u21 - u03).square(),
        "I4": (u30 + u12).square() + (u21 + u03).square(),
        "I5": 6.0 * u30 * u21 * u12 * u03
        - u30_2 * u03_2
        - 4.0 * u30 * u12_3
        - 4.0 * u21_3 * u03
        + 3.0 * u21_2 * u12_2,
        "I6": 3.0 * u12_2.square()
        + 2.0 * u30 * u12_3
        + (3.0 * u30_2 - 6.0 * u03 * u21) * u12_2
        - 6.0 * u30 * u21 * (u21 + u03) * u12
        + 2.0 * u30_2 * u03_2
        + 2.0 * u21_3 * u03
        + 3.0 * u21_2 * u03_2
        + 3.0 * u21_2.square(),
        "I7": (3.0 * u21 + 2.0 * u03) * u12_3
        + 3.0 * u30 * (u03 + 2.0 * u21) * u12_2
        - 3.0 * u21 * (u30 + u03 + u21) * (u03 + u21 - u30) * u12
        + u30 * (u03_2 * u03 - u30_2 * u03 - 2.0 * u21_3 - 3.0 * u03 * u21_2),
    }
    c._cache["_tahri"] = inv
    return inv


_rule("c1")(lambda c: _tahri(c)["I1"] / _tahri(c)["I2"])
_rule("c2")(lambda c: _tahri(c)["I3"] / _tahri(c)["I4"])
_rule("c3")(lambda c: _tahri(c)["I5"] / _tahri(c)["I6"])
_rule("c4")(lambda c: _tahri(c)["I7"] / _tahri(c)["I6"])


def compute_features(
    moments: Moments,
    plane=(0.0, 0.0, 1.0),
    names: Iterable[str] | None = None,
    a_star: float = 1.0,
    z_star: float = 1.0,
    alpha_ref=None,
) -> dict[str, Jet]:
    """Values and interaction matrices of moment features.

    Parameters
    ----------
    moments : Moments
        Of order >= 4 for the third-order features (their matrices need order 4).
    plane : (A, B, C) or array (..., 3)
        The object's plane, 1/Z = A x + B y + C (eq. 2.29), per batch element or shared.
    names : feature names (default: all of :data:`FEATURE_NAMES`).
    a_star, z_star : desired area and depth of the normalized features an, xn, yn.
    alpha_ref : reference orientation (rad) that fixes the branch of alpha (see ``alpha``).

    Returns
    -------
    dict name -> Jet, with ``.value`` of the batch shape and ``.L`` of shape (..., 6).
    """
    names = FEATURE_NAMES if names is None else tuple(names)
    for name in names:
        if name not in EQUATIONS:
            raise InputError(
                f"unknown feature {name!r}; known features: {', '.join(FEATURE_NAMES)}"
            )
    need = max((_needed_order(n) for n in names), default=0) + 1
    if moments.order < need:
        raise InputError(
            f"features {', '.join(names)} need moments of order >= {need}, got {moments.order}"
        )
    if moments.order > need:  # higher orders change nothing here: skip their matrices
        k = need + 1
        moments = Moments(moments.m[..., :k, :k], moments.mu[..., :k, :k], need, moments.discrete)
    batch = moments.batch_shape
    size = int(np.prod(batch))
    if len(batch) != 1 or size <= _CHUNK:
        ctx = FeatureContext(moments, plane, a_star, z_star, alpha_ref)
        return {name: ctx.get(name) for name in names}
    # long batches in cache-sized blocks: about 3x faster than one pass over 100k objects
    plane = as_plane(plane, batch)
    ref = None if alpha_ref is None else np.broadcast_to(np.asarray(alpha_ref, float), batch)
    parts = []
    for s in range(0, size, _CHUNK):
        block = slice(s, s + _CHUNK)
        ctx = FeatureContext(
            moments[block], plane[block], a_star, z_star, None if ref is None else ref[block]
        )
        parts.append({name: ctx.get(name) for name in names})
    return {
        name: Jet(
            np.concatenate([p[name].v for p in parts]),
            np.concatenate([p[name].d for p in parts], axis=1),
        )
        for name in names
    }


def stack(features: dict[str, Jet], names: Iterable[str]) -> tuple[np.ndarray, np.ndarray]:
    """Stack chosen features into s (..., k) and L_s (..., k, 6)."""
    names = list(names)
    s = np.stack([features[n].v for n in names], axis=-1)
    L = np.moveaxis(np.stack([features[n].d for n in names]), (0, 1), (-2, -1))
    return s, L
