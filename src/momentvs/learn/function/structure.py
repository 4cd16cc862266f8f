"""What the function feature F = A / B is made of (thesis 4.2, eqs. 4.1-4.6), in numpy.

The feature is a fraction of two polynomials of the central moments
``M = {mu00, mu11, mu20, mu02, mu30, mu03, mu21, mu12}`` (eq. 4.1). The always-positive
moments mu00, mu20, mu02 (gamma = 0, eq. 4.4) take trainable real powers; the others take the
powers 1 and 2 (Table 4.2). Each of A (eq. 4.2) and B (eq. 4.3) holds the six term types of
Table A.1:

====  ===========================  =======  =====  ======
type  example                      params   terms  total
====  ===========================  =======  =====  ======
1     c mu11 mu30^2                1        40     40
2     c mu02^p mu11                2        30     60
3     c mu02^p mu20^q              3        3      9
4     c mu00^p                     2        3      6
5     c mu21                       1        10     10
6     c                            1        1      1
====  ===========================  =======  =====  ======

126 parameters in A and 126 in B, 252 in all. The interaction row is the chain rule of
eqs. 4.5-4.6, ``L_F = sum_t dF/dmu_t L_mu_t``, with L_mu from
:func:`momentvs.interaction.interaction_central`.

Moments enter divided by fixed per-moment scales (:func:`moment_scales`, stored with the
model): ``(mu / s)^p = s^-p mu^p``, so the function class is that of eq. 4.1, only better
conditioned. The extensions of thesis 6.2.2 are options of :class:`FunctionStructure`:
literature features as terms (``literature``: Liu's sx, sy of eq. 2.50 and Tahri's c1, c2 of
eq. 5.4, one weight each in A and in B) and all powers trainable (``signed_powers``: the powers
1 and 2 of the signed moments become sgn(mu)|mu|^p and |mu|^q, p, q >= 1, 10 more parameters
per polynomial).

:func:`value_and_interaction` evaluates F and L_F of given parameters in numpy, in forward mode
along the camera screw (:class:`momentvs.jet.Jet`): the reference, independent of the torch
model (:mod:`momentvs.learn.function.model`) and of the fused kernels
(:mod:`momentvs.learn.function.kernels`), that the tests compare them with.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from momentvs.errors import InputError
from momentvs.interaction import interaction_central
from momentvs.jet import Jet
from momentvs.moments import Moments

__all__ = [
    "DOFS",
    "LITERATURE",
    "MOMENTS",
    "FunctionStructure",
    "dof_index",
    "literature_feature",
    "moment_inputs",
    "moment_scales",
    "value_and_interaction",
]

#: The set M of eq. 4.2, in the thesis' order.
MOMENTS: tuple[str, ...] = ("00", "11", "20", "02", "30", "03", "21", "12")
#: gamma(t) = 0 (variable power, always positive) for these, eq. 4.4.
POSITIVE: tuple[str, ...] = ("00", "20", "02")
SIGNED: tuple[str, ...] = ("11", "30", "03", "21", "12")
#: Targeted element (Tables 4.1, 4.3) of each degree of freedom; "x", "y" are R_x, R_y.
DOFS: dict[str, int] = {"vx": 0, "vy": 1, "vz": 2, "wx": 3, "wy": 4, "wz": 5, "x": 3, "y": 4}
#: Literature features available as terms (6.2.2): eq. 2.50 and eq. 5.4.
LITERATURE: tuple[str, ...] = ("sx_liu", "sy_liu", "c1", "c2")
#: The literature feature that ``init="literature"`` starts from, per targeted element.
AXIS_LITERATURE: dict[int, str] = {3: "sx_liu", 4: "sy_liu"}
MOMENT_INDEX: dict[str, int] = {t: k for k, t in enumerate(MOMENTS)}
POSITIVE_INDEX: list[int] = [MOMENT_INDEX[t] for t in POSITIVE]
SIGNED_INDEX: list[int] = [MOMENT_INDEX[t] for t in SIGNED]

#: The 10 signed items of Table 4.2: (index into SIGNED, power 1 or 2).
ITEMS: tuple[tuple[int, int], ...] = tuple((k, p) for k in range(len(SIGNED)) for p in (1, 2))
#: Type 1: pairs of items of two distinct signed moments, C(10, 2) - 5 = 40 (Table A.1).
TYPE1_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (a, b) for a, b in combinations(range(10), 2) if ITEMS[a][0] != ITEMS[b][0]
)
#: Type 2, term k = 10 v + q: positive moment v (to a power) times item q.
TYPE2_MOMENT: tuple[int, ...] = tuple(v for v in range(3) for _ in range(10))
TYPE2_ITEM: tuple[int, ...] = tuple(q for _ in range(3) for q in range(10))
#: Type 3: the pairs of distinct positive moments, each to its own power.
TYPE3_PAIRS: tuple[tuple[int, int], ...] = tuple(combinations(range(3), 2))


def dof_index(dof: str | int) -> int:
    """Index 0..5 of the targeted interaction-matrix element (Table 4.3)."""
    if isinstance(dof, int) and 0 <= dof < 6:
        return dof
    try:
        return DOFS[str(dof)]
    except KeyError:
        raise InputError(f"unknown axis {dof!r}; known: {', '.join(DOFS)}") from None


@dataclass(frozen=True)
class FunctionStructure:
    """What the feature function is made of (eqs. 4.1-4.4 and the 6.2.2 extensions).

    Attributes
    ----------
    scales : (8,) per-moment scales, in the order of :data:`MOMENTS`
    literature : literature features added as terms (subset of ``LITERATURE``)
    signed_powers : trainable powers on the signed moments too (6.2.2)
    """

    scales: tuple[float, ...] = (1.0,) * 8
    literature: tuple[str, ...] = ()
    signed_powers: bool = False

    def __post_init__(self):
        if len(self.scales) != 8 or not all(s > 0 and math.isfinite(s) for s in self.scales):
            raise InputError("scales must be 8 positive finite numbers")
        for name in self.literature:
            if name not in LITERATURE:
                raise InputError(f"unknown literature term {name!r}; known: {LITERATURE}")


def _literature(name: str, g: Callable):
    """Literature feature ``name`` of the moments ``g(t)`` (arrays, tensors or jets)."""
    if name in ("sx_liu", "sy_liu"):
        c1, s1 = g("20") - g("02"), 2.0 * g("11")
        c2, s2 = g("03") - 3.0 * g("21"), g("30") - 3.0 * g("12")
        i3 = (g("20") + g("02")) ** 2.25
        if name == "sx_liu":
            return 0.1 - (c1 * c2 + s1 * s2) / i3
        return (s1 * c2 - c1 * s2) / i3
    if name == "c1":
        i1 = g("11") ** 2 - g("20") * g("02")
        i2 = (g("20") - g("02")) ** 2 + 4.0 * g("11") ** 2
        return i1 / i2
    if name == "c2":
        i3 = (g("30") - 3.0 * g("12")) ** 2 + (3.0 * g("21") - g("03")) ** 2
        i4 = (g("30") + g("12")) ** 2 + (g("21") + g("03")) ** 2
        return i3 / i4
    raise InputError(f"unknown literature term {name!r}")


def literature_feature(name: str, mu):
    """Liu's sx, sy (eq. 2.50) or Tahri's c1, c2 (eq. 5.4) of central moments (N, 8).

    ``mu`` is a numpy array or a torch tensor, in the order of :data:`MOMENTS`.
    """
    return _literature(name, lambda t: mu[:, MOMENT_INDEX[t]])


def moment_inputs(moments: Moments, plane) -> tuple[np.ndarray, np.ndarray]:
    """(..., 8) central moments of :data:`MOMENTS` and their L_mu (..., 8, 6) (eqs. 2.34-2.35)."""
    if not isinstance(moments, Moments) or moments.order < 4:
        raise InputError("function features need Moments of order >= 4")
    L = interaction_central(moments, plane)
    ij = [(int(t[0]), int(t[1])) for t in MOMENTS]
    mu = np.stack([moments.mu[..., i, j] for i, j in ij], -1)
    L_mu = np.stack([L[..., i, j, :] for i, j in ij], -2)
    return np.ascontiguousarray(mu), np.ascontiguousarray(L_mu)


def moment_scales(data) -> tuple[float, ...]:
    """Median of mu00, mu20, mu02 and RMS of the signed moments over a training set.

    ``data`` is the (N, 8) central moments (array or tensor) or a set holding them as ``mu``.
    """
    mu = np.asarray(getattr(data, "mu", data), dtype=np.float64)
    out = []
    for k, t in enumerate(MOMENTS):
        out.append(float(np.median(mu[:, k]) if t in POSITIVE else np.sqrt(np.mean(mu[:, k] ** 2))))
    return tuple(max(s, 1e-300) for s in out)


# ---------------------------------------------------------------------------------------------
# Reference evaluation (numpy, forward mode)


def _take(j: Jet, idx) -> Jet:
    idx = list(idx)
    return Jet(j.v[..., idx], j.d[..., idx])


def _dot(j: Jet, w: np.ndarray) -> Jet:
    return Jet(j.v @ w, j.d @ w)


def _pow(j: Jet, p: np.ndarray) -> Jet:
    """``j ** p`` for positive values and per-term powers ``p``."""
    vp = j.v**p
    return Jet(vp, j.d * (p * vp / j.v))


def _polynomial(w: Callable[[str], np.ndarray], pos: Jet, sig: Jet, lit: Jet | None, q=None):
    """A or B (eqs. 4.2-4.3) of the scaled moments: the six types of Table A.1 (+ 6.2.2)."""
    x = _take(sig, [m for m, _ in ITEMS])
    first = np.array([p == 1 for _, p in ITEMS])
    if q is None:
        x2 = x * x
        Q = Jet(np.where(first, x.v, x2.v), np.where(first, x.d, x2.d))
    else:
        mag = _pow(x.abs() + 1e-12, np.maximum(q, 1.0))
        sg = np.sign(x.v)
        Q = Jet(np.where(first, sg * mag.v, mag.v), np.where(first, sg * mag.d, mag.d))
    out = _dot(Q, w("w5")) + float(w("w6")[0])  # types 5, 6
    out = out + _dot(
        _take(Q, [a for a, _ in TYPE1_PAIRS]) * _take(Q, [b for _, b in TYPE1_PAIRS]), w("w1")
    )
    out = out + _dot(_pow(_take(pos, TYPE2_MOMENT), w("p2")) * _take(Q, TYPE2_ITEM), w("w2"))
    p3 = w("p3")
    t3 = _pow(_take(pos, [a for a, _ in TYPE3_PAIRS]), p3[:, 0])
    t3 = t3 * _pow(_take(pos, [b for _, b in TYPE3_PAIRS]), p3[:, 1])
    out = out + _dot(t3, w("w3")) + _dot(_pow(pos, w("p4")), w("w4"))  # types 3, 4
    if lit is not None:
        out = out + _dot(lit, w("wl"))
    return out


def value_and_interaction(
    params: Mapping[str, np.ndarray], structure: FunctionStructure, mu, L_mu
) -> tuple[np.ndarray, np.ndarray]:
    """F (N,) of eq. 4.1 and L_F (N, 6) of eqs. 4.5-4.6, in numpy (forward mode).

    Parameters
    ----------
    params : the parameters by their model names, ``"A.w1"`` ... ``"B.w6"`` (and ``"A.wl"``,
        ``"A.q"`` ... with the 6.2.2 options), as in a saved model's ``weights.npz``
    structure : scales and options of the feature
    mu, L_mu : (N, 8) central moments in the order of :data:`MOMENTS`, their rows (N, 8, 6)
    """
    mu = np.asarray(mu, dtype=np.float64)
    L_mu = np.asarray(L_mu, dtype=np.float64)
    sc = np.asarray(structure.scales, dtype=np.float64)
    x, Lx = mu / sc, L_mu / sc[:, None]
    jets = Jet(x, np.moveaxis(Lx, -1, 0))
    pos, sig = _take(jets, POSITIVE_INDEX), _take(jets, SIGNED_INDEX)
    lit = None
    if structure.literature:
        raw = [Jet(mu[:, k], L_mu[:, k, :].T) for k in range(8)]
        terms = [_literature(n, lambda t: raw[MOMENT_INDEX[t]]) for n in structure.literature]
        lit = Jet(np.stack([t.v for t in terms], -1), np.stack([t.d for t in terms], -1))
    A, B = (
        _polynomial(
            lambda n, P=P: np.asarray(params[f"{P}.{n}"], dtype=np.float64),
            pos,
            sig,
            lit,
            np.asarray(params[f"{P}.q"], dtype=np.float64) if structure.signed_powers else None,
        )
        for P in "AB"
    )
    F = A / B
    return F.v, F.L
