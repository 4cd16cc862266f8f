"""Function-based image features (thesis chapter 4): F = A / B of eqs. 4.1-4.4, trained.

The feature is a fraction of two polynomials of the central moments
``M = {mu00, mu11, mu20, mu02, mu30, mu03, mu21, mu12}`` (eq. 4.1). The always-positive
moments mu00, mu20, mu02 (gamma = 0, eq. 4.4) take trainable real powers; the others take the
powers 1 and 2 (Table 4.2). Each of A and B holds the six term types of Table A.1:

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

126 parameters in A and 126 in B, 252 in all. Its interaction matrix is the chain rule of
eqs. 4.5-4.6, ``L_F = sum_t dF/dmu_t L_mu_t``, with dF/dmu by autograd and L_mu from
:func:`momentvs.interaction.interaction_central`.

Moments enter divided by fixed per-moment scales (the median of mu00, mu20, mu02 and the RMS
of the signed moments over the training set, stored with the model): ``(mu / s)^p =
s^-p mu^p``, so the function class is that of eq. 4.1, only better conditioned. The extensions
of thesis 6.2.2 are options of :class:`FunctionStructure`: literature features as terms
(``literature``, e.g. Liu's sx, sy of eq. 2.50 and Tahri's c1, c2 of eq. 5.4, each one
weight in A and one in B; ``init="literature"`` starts from F = the literature feature of the
axis) and all powers trainable (``signed_powers``: the powers 1 and 2 of the signed moments
become sgn(mu)|mu|^p and |mu|^q, p, q >= 1 trainable, 10 more parameters per polynomial).

Training (:func:`train`): cost function I (eqs. 4.7-4.14), II (eqs. 4.15-4.16) or III (ours,
6.2.2 "cost function adjustments": the signed squared error of the whole row, the
correlation term and a monotonicity hinge over camera sweeps), Adam with learning-rate
reduction on a plateau and the best model by validation cost (4.3-4.4, Table 4.5 defaults).

Models are saved as ``weights.npz`` (plain arrays, loaded with ``allow_pickle=False``) and
``config.json``; nothing is ever unpickled.

This is the only momentvs module that imports torch at module level.
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from itertools import combinations
from pathlib import Path

import numpy as np
import torch
from torch import nn

try:
    import numba as _numba
except ImportError:  # pragma: no cover - numba is a dependency
    _numba = None

from momentvs.errors import InputError
from momentvs.interaction import interaction_central
from momentvs.moments import Moments

__all__ = [
    "DOFS",
    "MOMENTS",
    "CostWeights",
    "FunctionFeature",
    "FunctionStructure",
    "TrainConfig",
    "TrainResult",
    "cost_terms",
    "literature_feature",
    "load_model",
    "moment_scales",
    "prepare",
    "save_model",
    "train",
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
_AXIS_LITERATURE = {3: "sx_liu", 4: "sy_liu"}
_IDX = {t: k for k, t in enumerate(MOMENTS)}
_POS = [_IDX[t] for t in POSITIVE]
_SIG = [_IDX[t] for t in SIGNED]


def dof_index(dof: str | int) -> int:
    """Index 0..5 of the targeted interaction-matrix element (Table 4.3)."""
    if isinstance(dof, int) and 0 <= dof < 6:
        return dof
    try:
        return DOFS[str(dof)]
    except KeyError:
        raise InputError(f"unknown axis {dof!r}; known: {', '.join(DOFS)}") from None


# ---------------------------------------------------------------------------------------------
# Structure


def _items() -> list[tuple[int, int]]:
    """The 10 (signed moment index into SIGNED, power) items of Table 4.2."""
    return [(k, p) for k in range(len(SIGNED)) for p in (1, 2)]


def _type1_pairs() -> list[tuple[int, int]]:
    """Pairs of items of two distinct signed moments: C(10,2) - C(5,1) = 40 (Table A.1)."""
    items = _items()
    return [(a, b) for a, b in combinations(range(10), 2) if items[a][0] != items[b][0]]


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


class Polynomial(nn.Module):
    """One of A (eq. 4.2) or B (eq. 4.3): the six term types of Table A.1.

    Parameters are named by type: ``w1`` (40), ``w2``/``p2`` (30 + 30), ``w3``/``p3``
    (3 + 3x2), ``w4``/``p4`` (3 + 3), ``w5`` (10), ``w6`` (1); optionally ``wl`` (one per
    literature term) and ``q`` (the 10 signed powers).
    """

    def __init__(self, n_literature: int = 0, signed_powers: bool = False):
        super().__init__()
        z = lambda *s: nn.Parameter(torch.zeros(*s, dtype=torch.float64))  # noqa: E731
        self.w1, self.w2, self.p2 = z(40), z(30), z(30)
        self.w3, self.p3 = z(3), z(3, 2)
        self.w4, self.p4 = z(3), z(3)
        self.w5, self.w6 = z(10), z(1)
        self.wl = z(n_literature) if n_literature else None
        self.q = (
            nn.Parameter(torch.tensor([1.0, 2.0] * 5, dtype=torch.float64))
            if signed_powers
            else None
        )
        items = _items()
        pairs = _type1_pairs()
        self.register_buffer("i1", torch.tensor([a for a, _ in pairs]), persistent=False)
        self.register_buffer("j1", torch.tensor([b for _, b in pairs]), persistent=False)
        self.register_buffer("it_m", torch.tensor([m for m, _ in items]), persistent=False)
        self.register_buffer(
            "it_p",
            torch.tensor([float(p) for _, p in items], dtype=torch.float64),
            persistent=False,
        )
        self.register_buffer("v2", torch.arange(3).repeat_interleave(10), persistent=False)
        self.register_buffer("q2", torch.arange(10).repeat(3), persistent=False)
        tri = list(combinations(range(3), 2))
        self.register_buffer("a3", torch.tensor([a for a, _ in tri]), persistent=False)
        self.register_buffer("b3", torch.tensor([b for _, b in tri]), persistent=False)

    def breakdown(self) -> dict[str, int]:
        """Trainable parameters per term type (Table A.1)."""
        out = {
            "type1": self.w1.numel(),
            "type2": self.w2.numel() + self.p2.numel(),
            "type3": self.w3.numel() + self.p3.numel(),
            "type4": self.w4.numel() + self.p4.numel(),
            "type5": self.w5.numel(),
            "type6": self.w6.numel(),
        }
        if self.wl is not None:
            out["literature"] = self.wl.numel()
        if self.q is not None:
            out["signed_powers"] = self.q.numel()
        return out

    def items(self, signed: torch.Tensor) -> torch.Tensor:
        """The 10 signed items mu^1, mu^2 (or sgn(mu)^k |mu|^q), (N, 10)."""
        x = signed[:, self.it_m]
        if self.q is None:
            return torch.where(self.it_p == 1.0, x, x * x)
        q = self.q.clamp(min=1.0)
        mag = (x.abs() + 1e-12) ** q
        return torch.where(self.it_p == 1.0, torch.sign(x) * mag, mag)

    def forward(self, log_pos: torch.Tensor, signed: torch.Tensor, lit: torch.Tensor | None):
        Q = self.items(signed)
        out = self.w6 + Q @ self.w5  # types 6, 5
        out = out + (Q[:, self.i1] * Q[:, self.j1]) @ self.w1  # type 1
        out = out + torch.exp(log_pos * self.p4) @ self.w4  # type 4
        out = out + (torch.exp(log_pos[:, self.v2] * self.p2) * Q[:, self.q2]) @ self.w2  # type 2
        e3 = log_pos[:, self.a3] * self.p3[:, 0] + log_pos[:, self.b3] * self.p3[:, 1]
        out = out + torch.exp(e3) @ self.w3  # type 3
        if self.wl is not None:
            out = out + lit @ self.wl
        return out


def literature_feature(name: str, mu: torch.Tensor) -> torch.Tensor:
    """Liu's sx, sy (eq. 2.50) or Tahri's c1, c2 (eq. 5.4) from central moments (N, 8)."""
    g = lambda t: mu[:, _IDX[t]]  # noqa: E731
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


class FunctionFeature(nn.Module):
    """F = A / B (eq. 4.1) of scaled central moments; ``forward(mu)`` takes raw mu (N, 8)."""

    def __init__(self, structure: FunctionStructure = FunctionStructure()):
        super().__init__()
        self.structure = structure
        n_lit = len(structure.literature)
        self.A = Polynomial(n_lit, structure.signed_powers)
        self.B = Polynomial(n_lit, structure.signed_powers)
        S = torch.zeros(40, 100, dtype=torch.float64)
        for k, (a, b) in enumerate(_type1_pairs()):
            S[k, a * 10 + b] = S[k, b * 10 + a] = 1.0
        self.register_buffer("pair_scatter", S, persistent=False)
        eye3 = torch.eye(3, dtype=torch.float64)
        self.register_buffer("onehot_v", eye3[self.A.v2], persistent=False)  # (30, 3)
        self.register_buffer(
            "onehot_q", torch.eye(10, dtype=torch.float64)[self.A.q2], persistent=False
        )
        self.register_buffer("eye3", eye3, persistent=False)

    # -- parameters --------------------------------------------------------------------------
    @property
    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def breakdown(self) -> dict[str, dict[str, int]]:
        """Parameters per term type in A and in B (Table A.1)."""
        return {"A": self.A.breakdown(), "B": self.B.breakdown()}

    def init_random(self, seed: int = 0, scale: float = 0.01) -> FunctionFeature:
        """Random start (4.3 step 1): A's coefficients N(0, scale^2), powers U(-1, 1); B = 1.

        B starts at its constant alone so that F = A / B has no pole at the start (a random B
        crosses zero on some samples of a real data set and the training never recovers).
        """
        g = torch.Generator().manual_seed(int(seed))
        with torch.no_grad():
            for poly, s in ((self.A, scale), (self.B, 0.0)):
                for name in ("w1", "w2", "w3", "w4", "w5", "w6"):
                    w = getattr(poly, name)
                    w.copy_(torch.randn(w.shape, generator=g, dtype=w.dtype) * s)
                for name in ("p2", "p3", "p4"):
                    p = getattr(poly, name)
                    p.copy_(torch.rand(p.shape, generator=g, dtype=p.dtype) * 2.0 - 1.0)
            self.B.w6.fill_(1.0)
        return self

    def init_literature(self, dof: int, seed: int = 0) -> FunctionFeature:
        """Start at F = the literature feature of the axis (A = sx or sy, B = 1), powers 1."""
        name = _AXIS_LITERATURE.get(dof)
        if name is None or name not in self.structure.literature:
            raise InputError(f"init='literature' needs the term {name!r} for this axis")
        self.init_random(seed, scale=0.0)
        with torch.no_grad():
            for poly in (self.A, self.B):
                for name_p in ("p2", "p3", "p4"):
                    getattr(poly, name_p).fill_(1.0)
            self.A.wl.zero_()
            self.A.wl[self.structure.literature.index(name)] = 1.0
        return self

    # -- evaluation ----------------------------------------------------------------------------
    def forward(self, mu: torch.Tensor) -> torch.Tensor:
        x = mu / torch.tensor(self.structure.scales, dtype=mu.dtype)
        log_pos = torch.log(x[:, _POS])
        signed = x[:, _SIG]
        lit = None
        if self.structure.literature:
            lit = torch.stack([literature_feature(n, mu) for n in self.structure.literature], 1)
        return self.A(log_pos, signed, lit) / self.B(log_pos, signed, lit)

    def value_and_interaction(self, mu: torch.Tensor, L_mu: torch.Tensor, create_graph=False):
        """F (N,) and L_F (N, 6) = dF/dmu (autograd) . L_mu (eqs. 4.5-4.6).

        ``mu`` (N, 8) central moments in the order of :data:`MOMENTS`, ``L_mu`` (N, 8, 6).
        """
        mu = mu.detach().requires_grad_(True)
        with torch.enable_grad():
            F = self(mu)
            (dF,) = torch.autograd.grad(F.sum(), mu, create_graph=create_graph)
        return F, torch.einsum("nk,nkd->nd", dF, L_mu)

    def fast_inputs(self, mu: torch.Tensor, L_mu: torch.Tensor) -> dict[str, torch.Tensor]:
        """Parameter-free inputs of :meth:`fast_value_and_interaction`, computed once a set.

        The terms of A and B are fixed monomials of the moments but for the trainable powers,
        so everything that does not depend on a parameter is computed here: ``log_pos`` (N, 3)
        the logs of the scaled positive moments (and ``log_a3``, ``log_b3``, ``lp_rep`` (N, 30)
        gathered for types 3 and 2), ``Q`` (N, 10) the signed items mu, mu^2 and ``Q_rep``
        (N, 30) gathered for type 2 (fixed powers only), ``xs``, ``Ls`` the scaled signed
        moments and their L rows, ``lit`` the literature terms, and ``rows`` (N, K, 6) the
        rows every derivative is contracted with: L_mu / mu of the positive moments (the row
        of log mu), then the rows of the 10 items (fixed powers), then those of the literature
        terms.
        """
        sc = torch.tensor(self.structure.scales, dtype=mu.dtype)
        x = mu / sc
        Lx = L_mu / sc[:, None]
        log_pos = torch.log(x[:, _POS])
        xs, Ls = x[:, _SIG].contiguous(), Lx[:, _SIG].contiguous()
        out = {
            "log_pos": log_pos,
            "log_a3": log_pos[:, [0, 0, 1]].contiguous(),
            "log_b3": log_pos[:, [1, 2, 2]].contiguous(),
            "lp_rep": log_pos[:, self.A.v2].contiguous(),
            "xs": xs,
            "Ls": Ls,
        }
        rows = [L_mu[:, _POS] / mu[:, _POS, None]]
        if not self.structure.signed_powers:
            n = xs.shape[0]
            Q = torch.stack([xs, xs * xs], -1).reshape(n, 10)
            rows.append(torch.stack([Ls, 2.0 * xs[..., None] * Ls], 2).reshape(n, 10, 6))
            out["Q"], out["Q_rep"] = Q, Q[:, self.A.q2].contiguous()
        if self.structure.literature:
            lits, Llits = [], []
            for name in self.structure.literature:
                m = mu.detach().requires_grad_(True)
                with torch.enable_grad():
                    f = literature_feature(name, m)
                    (g,) = torch.autograd.grad(f.sum(), m)
                lits.append(f.detach())
                Llits.append(torch.einsum("nk,nkd->nd", g, L_mu))
            out["lit"] = torch.stack(lits, 1)
            rows.append(torch.stack(Llits, 1))
        out["rows"] = torch.cat(rows, 1).contiguous()
        return out

    def _stacked(self, name: str) -> torch.Tensor:
        return torch.stack([getattr(self.A, name), getattr(self.B, name)])

    def _kernel_index(self):
        return tuple(
            getattr(self.A, n).numpy().astype(np.int64)
            for n in ("i1", "j1", "v2", "q2", "a3", "b3")
        )

    def fast_value_and_interaction(self, inputs: dict[str, torch.Tensor], denominator=False):
        """F and L_F as :meth:`value_and_interaction`, in closed form (for training).

        Float64 inputs of a structure with fixed signed powers go through the fused numba
        kernels (one pass a sample, the backward derived by hand: :class:`_FusedRows`); other
        inputs through :meth:`torch_value_and_interaction`. Both equal autograd (tested).
        """
        if (
            not self.structure.signed_powers
            and inputs["log_pos"].dtype == torch.float64
            and _kernels() is not None
        ):
            W = (self._stacked("w1") @ self.pair_scatter).view(2, 10, 10)
            params = [W] + [self._stacked(n) for n in _PARAMS[1:-1]]
            if self.structure.literature:
                params.append(self._stacked("wl"))
            else:
                params.append(torch.zeros(2, 0, dtype=torch.float64))
            F, LF, B = _FusedRows.apply(self, inputs, *params)
            return (F, LF, B) if denominator else (F, LF)
        return self.torch_value_and_interaction(inputs, denominator)

    def torch_value_and_interaction(self, inputs: dict[str, torch.Tensor], denominator=False):
        """F and L_F in closed form, vectorized in torch (any structure, float32 or 64).

        A and B are evaluated together (polynomial-first layout, (2, N, ...)) with their
        derivatives with respect to the logs of the positive moments (``alpha``), the signed
        items (``beta``) and the literature terms (their weights): the row of either is
        ``sum_k c_k rows_k``, so ``L_F = (L_A - F L_B) / B`` (eq. 4.1 by the quotient rule,
        eqs. 4.5-4.6) is one contraction of ``(c_A - F c_B) / B`` with the fixed rows. Types 1,
        5, 6 are the quadratic form ``w6 + Q.w5 + Q'WQ/2`` (one small matmul), type 2 is one
        exponential a term and two batched matmuls, types 3, 4 six exponentials. Equal to the
        autograd path to rounding (tested); with float32 about 3-4x faster to train than the
        per-term version it replaced (``benchmarks/bench_function.py``).
        """
        lp = inputs["log_pos"]
        n = lp.shape[0]
        signed = self.structure.signed_powers
        W = (self._stacked("w1") @ self.pair_scatter).view(2, 10, 10)  # symmetric, 0 diagonal
        w5 = self._stacked("w5")[:, None, :]
        if signed:
            Q, LQ = self._signed_items(inputs["xs"], inputs["Ls"])  # (2, N, 10), (2, N, 10, 6)
            Qr = Q[:, :, self.A.q2]
        else:
            Q, Qr = inputs["Q"], inputs["Q_rep"]  # shared by A and B
        QW = torch.matmul(Q, W)  # (2, N, 10)
        val = self._stacked("w6") + ((0.5 * QW + w5) * Q).sum(-1)  # types 6, 5, 1: (2, N)
        beta = QW + w5
        p2, w2 = self._stacked("p2"), self._stacked("w2")  # type 2, (2, 30)
        E = torch.exp(inputs["lp_rep"] * p2[:, None, :])  # (2, N, 30)
        M2 = torch.cat([w2[..., None], (w2 * p2)[..., None] * self.onehot_v], -1)
        va = torch.bmm(E * Qr, M2)  # value and d/dlog(mu_v): (2, N, 4)
        val = val + va[..., 0]
        alpha = va[..., 1:]
        beta = beta + torch.bmm(E, w2[..., None] * self.onehot_q)
        p4, w4 = self._stacked("p4")[:, None, :], self._stacked("w4")[:, None, :]  # type 4
        t4 = torch.exp(lp * p4) * w4
        val = val + t4.sum(-1)
        alpha = alpha + t4 * p4
        p3 = self._stacked("p3")  # type 3, (2, 3, 2)
        e3 = inputs["log_a3"] * p3[:, None, :, 0] + inputs["log_b3"] * p3[:, None, :, 1]
        t3 = torch.exp(e3) * self._stacked("w3")[:, None, :]
        val = val + t3.sum(-1)
        M3 = p3[..., :1] * self.eye3[self.A.a3] + p3[..., 1:] * self.eye3[self.A.b3]
        alpha = alpha + torch.bmm(t3, M3)
        parts = [alpha] if signed else [alpha, beta]
        if self.structure.literature:
            wl = self._stacked("wl")
            val = val + (inputs["lit"] @ wl.T).T
            parts.append(wl[:, None, :].expand(2, n, wl.shape[1]))
        c = torch.cat(parts, -1)
        F = val[0] / val[1]
        inv_b = 1.0 / val[1]
        cF = (c[0] - F[:, None] * c[1]) * inv_b[:, None]
        LF = (cF[..., None] * inputs["rows"]).sum(1)
        if signed:
            LP = (beta[..., None] * LQ).sum(2)  # rows of the items' part of A and B
            LF = LF + (LP[0] - F[:, None] * LP[1]) * inv_b[:, None]
        return (F, LF, val[1]) if denominator else (F, LF)

    def _signed_items(self, xs: torch.Tensor, Ls: torch.Tensor):
        """sgn(x)|x|^p, |x|^q items (2, N, 10) and rows (2, N, 10, 6) for trainable powers."""
        q = self._stacked("q").clamp(min=1.0).view(2, 1, 5, 2)  # (odd p, even q) per moment
        a = xs.abs()[None, :, :, None] + 1e-12  # (1, N, 5, 1)
        mag = a**q
        dmag = q * a ** (q - 1.0)
        sg = torch.sign(xs)[None, :, :, None]
        odd = torch.tensor([True, False])  # the odd item keeps the sign
        Q = torch.where(odd, sg * mag, mag)
        dQ = torch.where(odd, dmag, sg * dmag)
        n = xs.shape[0]
        LQ = dQ[..., None] * Ls[None, :, :, None, :]
        return Q.reshape(2, n, 10), LQ.reshape(2, n, 10, 6)

    def evaluate(self, moments: Moments, plane) -> tuple[np.ndarray, np.ndarray]:
        """F and L_F (..., 6) of moments of order >= 4 for planes (A, B, C), float64 numpy."""
        mu, L_mu = moment_inputs(moments, plane)
        shape = mu.shape[:-1]
        mu_t = torch.from_numpy(mu.reshape(-1, 8))
        L_t = torch.from_numpy(L_mu.reshape(-1, 8, 6))
        model = self.double()
        F, L = model.value_and_interaction(mu_t, L_t)
        return F.detach().numpy().reshape(shape), L.detach().numpy().reshape(shape + (6,))


# ---------------------------------------------------------------------------------------------
# Fused kernels (numba) of the closed form: one pass a sample, forward and backward


def _kernels():
    """The compiled (forward, backward) kernels, or None without numba (torch path then).

    Compiled on the first call and cached on disk by numba (``cache=True``).
    """
    if _numba is None:  # pragma: no cover - numba is a dependency
        return None
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = (_k_forward, _k_backward)
    return _KERNELS


_KERNELS = None


def _jit(fn):
    return _numba.njit(cache=True, nogil=True, fastmath=True)(fn) if _numba else fn


def _jit_inline(fn):
    return _numba.njit(cache=True, fastmath=True, inline="always")(fn) if _numba else fn


@_jit_inline
def _k_poly(P, n, Q, lit, E, w1, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, w5, w6, wl, c):
    # value of A (P = 0) or B (P = 1); c = d/d(log mu_v) (3), d/dQ (10), literature weights
    o = 36 * P
    val = w6[P, 0]
    for k in range(c.size):
        c[k] = 0.0
    for q in range(10):
        val += w5[P, q] * Q[n, q]
        c[3 + q] = w5[P, q]
    for i in range(10):  # type 1: Q'WQ / 2, W symmetric with a zero diagonal
        s = 0.0
        for j in range(10):
            s += w1[P, i, j] * Q[n, j]
        c[3 + i] += s
        val += 0.5 * s * Q[n, i]
    for v in range(3):  # type 2, term k = 10 v + q
        for q in range(10):
            k = 10 * v + q
            t = w2[P, k] * E[n, o + k]
            val += t * Q[n, q]
            c[v] += t * p2[P, k] * Q[n, q]
            c[3 + q] += t
    for v in range(3):  # type 4
        t = w4[P, v] * E[n, o + 30 + v]
        val += t
        c[v] += t * p4[P, v]
    for k in range(3):  # type 3
        t = w3[P, k] * E[n, o + 33 + k]
        val += t
        c[a3[k]] += t * p3[P, k, 0]
        c[b3[k]] += t * p3[P, k, 1]
    for k in range(lit.shape[1]):
        val += wl[P, k] * lit[n, k]
        c[13 + k] = wl[P, k]
    return val


@_jit_inline
def _k_poly_back(P, n, gv, gc, lp, Q, lit, E, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, g):
    # accumulate d loss / d parameters of A or B from d loss / d value (gv) and / d c (gc)
    g1, g2, gp2, g3, gp3, g4, gp4, g5, g6, gl = g
    o = 36 * P
    g6[P, 0] += gv
    for q in range(10):
        g5[P, q] += gv * Q[n, q] + gc[3 + q]
    for i in range(10):  # d/dW_ij, W's entries taken as independent (autograd sums W_ij, W_ji)
        a = 0.5 * gv * Q[n, i] + gc[3 + i]
        for j in range(10):
            g1[P, i, j] += a * Q[n, j]
    for v in range(3):  # e = exp(p lp_v): de/dp = lp_v e
        for q in range(10):
            k = 10 * v + q
            p, e = p2[P, k], E[n, o + k]
            h = gv * Q[n, q] + gc[v] * p * Q[n, q] + gc[3 + q]
            g2[P, k] += e * h
            gp2[P, k] += w2[P, k] * e * (lp[n, v] * h + gc[v] * Q[n, q])
    for v in range(3):
        e = E[n, o + 30 + v]
        h = gv + gc[v] * p4[P, v]
        g4[P, v] += e * h
        gp4[P, v] += w4[P, v] * e * (lp[n, v] * h + gc[v])
    for k in range(3):
        a, b, pa, pb, e = a3[k], b3[k], p3[P, k, 0], p3[P, k, 1], E[n, o + 33 + k]
        h = gv + gc[a] * pa + gc[b] * pb
        g3[P, k] += e * h
        we = w3[P, k] * e
        gp3[P, k, 0] += we * (lp[n, a] * h + gc[a])
        gp3[P, k, 1] += we * (lp[n, b] * h + gc[b])
    for k in range(lit.shape[1]):
        gl[P, k] += gv * lit[n, k] + gc[13 + k]


@_jit
def _k_forward(Q, rows, lit, E, idx, prm, F, LF, Bv, C):
    i1, j1, v2, q2, a3, b3 = idx
    w1, w2, p2, w3, p3, w4, p4, w5, w6, wl = prm
    K = rows.shape[1]
    for n in range(Q.shape[0]):
        c0, c1 = C[n, 0], C[n, 1]
        A = _k_poly(
            0, n, Q, lit, E, w1, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, w5, w6, wl, c0
        )
        B = _k_poly(
            1, n, Q, lit, E, w1, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, w5, w6, wl, c1
        )
        f = A / B
        F[n], Bv[n] = f, B
        for d in range(6):
            s = 0.0
            for k in range(K):
                s += (c0[k] - f * c1[k]) * rows[n, k, d]
            LF[n, d] = s / B


@_jit
def _k_backward(lp, Q, rows, lit, E, idx, prm, F, Bv, C, gF, gL, gB, g):
    i1, j1, v2, q2, a3, b3 = idx
    w1, w2, p2, w3, p3, w4, p4, w5, w6, wl = prm
    K = rows.shape[1]
    g0, g1 = np.empty(K), np.empty(K)
    for n in range(Q.shape[0]):
        c0, c1 = C[n, 0], C[n, 1]
        f, ib = F[n], 1.0 / Bv[n]
        gf, gb = gF[n], gB[n]
        for k in range(K):  # L_F = sum_k (c0_k - F c1_k) / B rows_k
            gc = 0.0
            for d in range(6):
                gc += gL[n, d] * rows[n, k, d]
            g0[k] = gc * ib
            g1[k] = -f * gc * ib
            gf -= gc * c1[k] * ib
            gb -= gc * (c0[k] - f * c1[k]) * ib * ib
        ga = gf * ib  # F = A / B
        gb -= gf * f * ib
        _k_poly_back(0, n, ga, g0, lp, Q, lit, E, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, g)
        _k_poly_back(1, n, gb, g1, lp, Q, lit, E, i1, j1, w2, p2, v2, q2, w3, p3, a3, b3, w4, p4, g)


@_jit
def _k_exponents(lp, Pm, Z):
    # Z = log_pos @ Pm without a (slow, skinny) matmul
    for n in range(lp.shape[0]):
        a, b, c = lp[n, 0], lp[n, 1], lp[n, 2]
        for j in range(Pm.shape[1]):
            Z[n, j] = a * Pm[0, j] + b * Pm[1, j] + c * Pm[2, j]


_PARAMS = ("w1", "w2", "p2", "w3", "p3", "w4", "p4", "w5", "w6", "wl")


def _exponent_matrix(idx, prm) -> np.ndarray:
    """(3, 72) P with exp(log_pos @ P) = the 36 variable-power factors of A, then of B."""
    _, _, v2, q2, a3, b3 = idx
    _, _, p2, _, p3, _, p4, _, _, _ = prm
    Pm = np.zeros((3, 72))
    for P in range(2):
        o = 36 * P
        Pm[v2, o + np.arange(30)] = p2[P]
        Pm[np.arange(3), o + 30 + np.arange(3)] = p4[P]
        Pm[a3, o + 33 + np.arange(3)] += p3[P, :, 0]
        Pm[b3, o + 33 + np.arange(3)] += p3[P, :, 1]
    return Pm


class _FusedRows(torch.autograd.Function):
    """F, L_F, B of the closed form by the numba kernels, with their hand-derived backward.

    The 72 exponentials a sample (types 2-4 of A and B) are one vectorized torch ``exp`` of
    ``log_pos @ P`` (:func:`_exponent_matrix`); the kernels do the rest in one pass a
    sample, saving the derivatives ``c`` of A and B for the backward.
    """

    @staticmethod
    def forward(ctx, model, inputs, *params):
        lp, Q, rows, lit = _kernel_arrays(inputs)
        idx = model._kernel_index()
        prm = tuple(p.detach().double().contiguous().numpy() for p in params)
        E = np.empty((lp.shape[0], 72))
        _k_exponents(lp, _exponent_matrix(idx, prm), E)
        torch.from_numpy(E).exp_()  # vectorized exp, in place
        n, K = rows.shape[:2]
        F, LF, B, C = np.empty(n), np.empty((n, 6)), np.empty(n), np.empty((n, 2, K))
        _k_forward(Q, rows, lit, E, idx, prm, F, LF, B, C)
        ctx.state = (lp, Q, rows, lit, E, idx, prm, F, B, C, [p.dtype for p in params])
        return torch.from_numpy(F), torch.from_numpy(LF), torch.from_numpy(B)

    @staticmethod
    def backward(ctx, gF, gL, gB):
        lp, Q, rows, lit, E, idx, prm, F, B, C, dtypes = ctx.state
        n = F.shape[0]
        gF = np.zeros(n) if gF is None else np.ascontiguousarray(gF.double().numpy())
        gL = np.zeros((n, 6)) if gL is None else np.ascontiguousarray(gL.double().numpy())
        gB = np.zeros(n) if gB is None else np.ascontiguousarray(gB.double().numpy())
        g = tuple(np.zeros_like(p) for p in prm)
        _k_backward(lp, Q, rows, lit, E, idx, prm, F, B, C, gF, gL, gB, g)
        del ctx.state
        grads = tuple(torch.from_numpy(a).to(dt) for a, dt in zip(g, dtypes, strict=True))
        return (None, None) + grads


def _kernel_arrays(inputs: dict[str, torch.Tensor]):
    """(log_pos, Q, rows, lit) as contiguous float64 numpy arrays (no copy when they are)."""
    lp = inputs["log_pos"]
    lit = inputs.get("lit")
    if lit is None:
        lit = torch.zeros(lp.shape[0], 0, dtype=torch.float64)
    return tuple(
        np.ascontiguousarray(t.detach().double().numpy())
        for t in (lp, inputs["Q"], inputs["rows"], lit)
    )


# ---------------------------------------------------------------------------------------------
# Data


def moment_inputs(moments: Moments, plane) -> tuple[np.ndarray, np.ndarray]:
    """(..., 8) central moments of :data:`MOMENTS` and their L_mu (..., 8, 6) (eqs. 2.34-2.35)."""
    if not isinstance(moments, Moments) or moments.order < 4:
        raise InputError("function features need Moments of order >= 4")
    L = interaction_central(moments, plane)
    ij = [(int(t[0]), int(t[1])) for t in MOMENTS]
    mu = np.stack([moments.mu[..., i, j] for i, j in ij], -1)
    L_mu = np.stack([L[..., i, j, :] for i, j in ij], -2)
    return np.ascontiguousarray(mu), np.ascontiguousarray(L_mu)


@dataclass
class Prepared:
    """Tensors of a data set: mu (N, 8), L_mu (N, 8, 6), pose (N, 6) mm/deg, the moments."""

    mu: torch.Tensor
    L_mu: torch.Tensor
    pose: torch.Tensor
    moments: Moments
    plane: np.ndarray

    @property
    def n(self) -> int:
        return int(self.mu.shape[0])

    def to(self, dtype) -> Prepared:
        return replace(
            self, mu=self.mu.to(dtype), L_mu=self.L_mu.to(dtype), pose=self.pose.to(dtype)
        )


def prepare(ds, max_samples: int | None = None) -> Prepared:
    """Valid samples of a :class:`~momentvs.learn.Dataset` as float64 tensors."""
    ok = np.asarray(ds["valid"], bool) & np.all(np.isfinite(ds["mu"]), axis=(1, 2))
    ok &= np.asarray(ds["m"])[:, 0, 0] > 0
    idx = np.flatnonzero(ok)
    if max_samples is not None:
        idx = idx[: int(max_samples)]
    if idx.size < 2:
        raise InputError(f"{getattr(ds, 'path', 'data set')}: fewer than 2 valid samples")
    mom = Moments(m=np.asarray(ds["m"])[idx], mu=np.asarray(ds["mu"])[idx], order=5)
    plane = np.asarray(ds["plane"])[idx]
    mu, L_mu = moment_inputs(mom, plane)
    pose = np.asarray(ds["pose"], float)[idx].copy()
    pose[:, 3] = np.mod(pose[:, 3], 360.0)  # rx about 180 deg: contiguous
    pose[:, 4:] = (pose[:, 4:] + 180.0) % 360.0 - 180.0
    return Prepared(
        torch.from_numpy(mu), torch.from_numpy(L_mu), torch.from_numpy(pose), mom, plane
    )


def moment_scales(data: Prepared) -> tuple[float, ...]:
    """Median of mu00, mu20, mu02 and RMS of the signed moments (see the module docstring)."""
    mu = data.mu.double().numpy()
    out = []
    for k, t in enumerate(MOMENTS):
        out.append(float(np.median(mu[:, k]) if t in POSITIVE else np.sqrt(np.mean(mu[:, k] ** 2))))
    return tuple(max(s, 1e-300) for s in out)


# ---------------------------------------------------------------------------------------------
# Costs


@dataclass(frozen=True)
class CostWeights:
    """Hyperparameters of the costs (Table 4.5 defaults; ``mono`` etc. for cost III)."""

    lambda1: float = 1e3  # difference penalty weight, eq. 4.14
    lambda2: float = 10.0  # correlation penalty weight, eq. 4.14
    delta_min: float = 1.0  # eq. 4.10
    delta: float = 0.1  # threshold, eq. 4.15
    eta: float = 1e-2  # exponential scale, eq. 4.15
    lambda3: float = 1e3  # penalty weight, eq. 4.15
    lambda_mono: float = 100.0  # cost III: monotonicity hinge weight
    mono_margin: float = 0.5  # cost III: least slope dF/dtheta (1/rad) along the sweeps
    lambda_pole: float = 100.0  # cost III: barrier keeping the denominator B >= b_min
    b_min: float = 0.5
    exp_cap: float = 20.0  # cost II in training: exponent eta (d - delta) exact up to this


def pearson(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Correlation coefficient (eq. 4.12, with the usual denominator sqrt(Sxx Syy))."""
    xc, yc = x - x.mean(), y - y.mean()
    return (xc * yc).sum() / torch.sqrt((xc * xc).sum() * (yc * yc).sum() + 1e-300)


def penalty_ii(d: torch.Tensor, w: CostWeights, cap: float | None = None) -> torch.Tensor:
    """phi of eq. 4.15 for deviations ``d = |L - L*|``; with ``cap``, overflow-free.

    Exact: ``d`` if ``d <= delta``, else ``lambda3 exp(eta (d - delta))``. With ``cap`` the
    exponent ``u = eta (d - delta)`` is evaluated exactly up to ``cap`` and continued linearly
    (value and slope of the exponential at ``cap``) beyond it: equal to eq. 4.15 wherever
    ``u <= cap`` (``d <= delta + cap / eta`` = 2000.1 with Table 4.5), monotonic, finite, and
    with a bounded gradient. Without it a random start (rows of 1e4 and more on some samples)
    gives costs of 1e60-1e250 or inf in float64 and gradients that overflow or swamp Adam.
    """
    u = w.eta * (d - w.delta)
    if cap is None:
        big = w.lambda3 * torch.exp(u)
    else:
        uc = u.clamp(max=cap)
        big = w.lambda3 * torch.exp(uc) * (1.0 + (u - uc))
    return torch.where(d <= w.delta, d, big)


def cost_terms(
    L: torch.Tensor,
    F: torch.Tensor,
    angle: torch.Tensor,
    dof: int,
    w: CostWeights = CostWeights(),
    cost: int | None = None,
) -> dict[str, torch.Tensor]:
    """All the cost components of 4.3.1 for rows L (N, 6), values F (N,), angles (N,).

    Returns ``mse`` (eq. 4.9), ``difference_penalty`` (eq. 4.10), ``correlation_penalty``
    (eq. 4.13, 1 - |rho|), ``cost1`` (eq. 4.14), ``cost2`` (eqs. 4.15-4.16, exact; may be
    inf), ``cost2_train`` (the same with the exponent capped, see :func:`penalty_ii`; what
    training minimizes), ``mae`` (mean |L - L*| over samples and the 6 elements, Table 4.7)
    and ``mse_full`` (the signed squared error of the whole row, summed over the 6 elements,
    mean over samples; cost III). ``cost`` 1, 2 or 3: only the terms that cost needs (the
    training step).
    """
    target = torch.zeros(6, dtype=L.dtype)
    target[dof] = 1.0
    out = {}
    if cost in (None, 1):
        others = torch.cat([L[:, :dof], L[:, dof + 1 :]], 1)
        out["mse"] = (others**2).sum(1).mean()
        out["difference_penalty"] = torch.relu(
            w.delta_min - (L[:, dof] - others.mean(1)).abs()
        ).mean()
    if cost in (None, 1, 3):
        out["correlation_penalty"] = 1.0 - pearson(F, angle).abs()
    if cost in (None, 1):
        out["cost1"] = (
            out["mse"]
            + w.lambda1 * out["difference_penalty"]
            + w.lambda2 * out["correlation_penalty"]
        )
    d = (L - target).abs() if cost in (None, 2) else None
    if cost is None:
        out["cost2"] = penalty_ii(d, w).sum(1).mean()
    if cost in (None, 2):
        out["cost2_train"] = penalty_ii(d, w, w.exp_cap).sum(1).mean()
    if cost is None:
        out["mae"] = d.mean()
    if cost in (None, 3):
        out["mse_full"] = ((L - target) ** 2).sum(1).mean()
    return out


def monotonicity_penalty(F_sweeps: torch.Tensor, step_rad: float, margin: float) -> torch.Tensor:
    """Mean hinge ReLU(margin - dF/dtheta) over consecutive sweep points, (S, K) values."""
    slope = (F_sweeps[:, 1:] - F_sweeps[:, :-1]) / step_rad
    return torch.relu(margin - slope).mean()


# ---------------------------------------------------------------------------------------------
# Sweeps (4.5): the camera above the centred target, rotated about one axis


def sweep_poses(
    dof: int, z_mm: float = 400.0, half_range_deg: float = 15.0, step_deg=0.5, rz_deg: float = 0.0
):
    """Angles (deg) and camera poses (x, y, z mm; rx, ry, rz deg) of the sweep of Figs. 4.6-4.7.

    R_x: rx from 180 - 15 to 180 + 15; R_y: ry from -15 to 15; 0.5 deg steps; the camera
    ``z_mm`` above the target at (307.5, 0, 0) mm.
    """
    if dof not in (3, 4):
        raise InputError("sweeps are defined for R_x and R_y")
    d = np.arange(-half_range_deg, half_range_deg + 1e-9, step_deg)
    poses = np.zeros((d.size, 6))
    poses[:, 0], poses[:, 2], poses[:, 3], poses[:, 5] = 307.5, z_mm, 180.0, rz_deg
    poses[:, dof] += d
    return d, poses


def sweep_inputs(dof: int, target="pin", **kw) -> tuple[np.ndarray, Moments, np.ndarray]:
    """Angles (deg), exact moments and planes along a sweep (see :func:`sweep_poses`)."""
    from momentvs.geometry import pose_from_thesis
    from momentvs.sim.truth import camera_from_target, exact_moments

    d, poses = sweep_poses(dof, **kw)
    m, mu, planes = [], [], []
    for p in poses:
        view = exact_moments(camera_from_target(pose_from_thesis(*p)), target)
        m.append(view.moments.m)
        mu.append(view.moments.mu)
        planes.append(view.plane)
    return d, Moments(np.array(m), np.array(mu), order=5), np.array(planes)


def training_sweeps(dof: int, target="pin"):
    """Sweeps of cost III: 3 distances x 3 rotations about the optical axis, +-15 deg, 1 deg.

    Returns mu (S*K, 8), L_mu (S*K, 8, 6), shape (S, K) and the step (rad).
    """
    mus, Ls = [], []
    for z in (300.0, 400.0, 500.0):
        for rz in (-30.0, 0.0, 30.0):
            _, mom, plane = sweep_inputs(dof, target, z_mm=z, rz_deg=rz, step_deg=1.0)
            mu, L = moment_inputs(mom, plane)
            mus.append(mu)
            Ls.append(L)
    mu = np.concatenate(mus)
    return (
        torch.from_numpy(mu),
        torch.from_numpy(np.concatenate(Ls)),
        (len(mus), len(mus[0])),
        math.radians(1.0),
    )


# ---------------------------------------------------------------------------------------------
# Training


@dataclass(frozen=True)
class TrainConfig:
    """Options of one optimization (4.3, Table 4.5 defaults).

    ``axis`` "x" / "y" (R_x, R_y) or any of :data:`DOFS`; ``cost`` 1, 2 or 3; ``init``
    "random" or "literature"; ``init_from`` a saved model folder to start from (4.3 step 1,
    "loaded from a previously saved state", e.g. cost II from the cost-I model; its structure
    is kept); ``batch_size`` samples per Adam step (None: the whole set, one step per epoch);
    the learning rate is multiplied by ``plateau_factor`` when the training cost has not
    fallen by ``plateau_threshold`` (relative) for ``plateau_patience`` epochs. ``dtype``
    "auto" is float32 for every cost (cost II is overflow-free with its capped exponent,
    :func:`penalty_ii`; the cost itself is summed in float64).
    """

    axis: str = "x"
    cost: int = 1
    epochs: int = 500
    learning_rate: float = 1e-2
    batch_size: int | None = None
    weights: CostWeights = field(default_factory=CostWeights)
    structure_literature: tuple[str, ...] = ()
    signed_powers: bool = False
    init: str = "random"
    init_from: str | None = None
    seed: int = 0
    plateau_factor: float = 0.5
    plateau_patience: int = 10
    plateau_threshold: float = 1e-3
    min_learning_rate: float = 1e-5
    grad_clip: float = 10.0
    dtype: str = "auto"  # float32, float64; auto: float32
    threads: int = 1

    def check(self) -> None:
        dof_index(self.axis)
        if self.cost not in (1, 2, 3):
            raise InputError(f"--cost must be 1, 2 or 3, got {self.cost}")
        if self.epochs < 1:
            raise InputError(f"--epochs must be >= 1, got {self.epochs}")
        if self.init not in ("random", "literature"):
            raise InputError(f"init must be 'random' or 'literature', got {self.init!r}")
        if self.batch_size is not None and self.batch_size < 2:
            raise InputError("batch size must be >= 2")
        if self.dtype not in ("auto", "float32", "float64"):
            raise InputError("dtype must be auto, float32 or float64")


@dataclass
class TrainResult:
    """The best model (by validation cost) and the per-epoch history."""

    model: FunctionFeature
    config: TrainConfig
    history: dict[str, list[float]]
    best_epoch: int
    best_val_cost: float
    seconds: float


def _cost_of(terms: dict, cost: int, mono: torch.Tensor | None, w: CostWeights) -> torch.Tensor:
    if cost == 1:
        return terms["cost1"]
    if cost == 2:
        return terms["cost2_train"]
    out = terms["mse_full"] + w.lambda2 * terms["correlation_penalty"]
    return out if mono is None else out + w.lambda_mono * mono


def _fast_all(model: FunctionFeature, data: Prepared, chunk: int = 65536, inputs=None):
    """F, L_F of a whole data set by the closed form, in chunks, without a graph."""
    dt = next(model.parameters()).dtype
    Fs, Ls = [], []
    with torch.no_grad():
        for s in range(0, data.n, chunk):
            if inputs is None:
                inp = model.fast_inputs(
                    data.mu[s : s + chunk].double(), data.L_mu[s : s + chunk].double()
                )
                inp = {k: v.to(dt) for k, v in inp.items()}
            else:
                inp = {k: v[s : s + chunk] for k, v in inputs.items()}
            F, L = model.fast_value_and_interaction(inp)
            Fs.append(F)
            Ls.append(L)
    return torch.cat(Fs), torch.cat(Ls)


def evaluate_terms(
    model: FunctionFeature, data: Prepared, dof: int, w: CostWeights, chunk: int = 65536
) -> dict[str, float]:
    """Cost components of a model over a whole data set (no graph)."""
    F, L = _fast_all(model, data, chunk)
    terms = cost_terms(L.double(), F.double(), data.pose[:, dof].double(), dof, w)
    return {k: float(v) for k, v in terms.items()}


def train(
    train_data: Prepared,
    val_data: Prepared | None,
    config: TrainConfig = TrainConfig(),
    progress: Callable[[int, dict], None] | None = None,
    model: FunctionFeature | None = None,
) -> TrainResult:
    """Optimize the coefficients (4.3, Fig. 4.1): Adam, LR reduction on plateau, best model.

    ``val_data`` None validates on the training set. ``progress(epoch, row)`` is called after
    every epoch with that epoch's history row.
    """
    config.check()
    torch.set_num_threads(max(1, int(config.threads)))
    dof = dof_index(config.axis)
    w = config.weights
    if model is None and config.init_from:
        model, _ = load_model(config.init_from)
        st = model.structure
        if (
            config.structure_literature and tuple(config.structure_literature) != st.literature
        ) or (config.signed_powers and not st.signed_powers):
            raise InputError(
                f"{config.init_from}: its structure (literature {list(st.literature)}, signed "
                f"powers {st.signed_powers}) differs from the one asked for"
            )
    if model is None:
        structure = FunctionStructure(
            moment_scales(train_data), tuple(config.structure_literature), config.signed_powers
        )
        model = FunctionFeature(structure)
        if config.init == "literature":
            model.init_literature(dof, config.seed)
        else:
            model.init_random(config.seed)
    model = model.double()
    fused = not model.structure.signed_powers and _kernels() is not None
    auto = torch.float64 if fused else torch.float32  # the fused kernels work in float64
    dtype = {"float64": torch.float64, "float32": torch.float32}.get(config.dtype, auto)
    gen = torch.Generator().manual_seed(int(config.seed))
    perm = torch.randperm(train_data.n, generator=gen)  # shuffled once; batches drawn below
    inputs = model.fast_inputs(train_data.mu[perm], train_data.L_mu[perm])
    inputs = {k: v.to(dtype) for k, v in inputs.items()}
    angle_tr = train_data.pose[perm].to(dtype)
    va = val_data or train_data
    val_inputs = {k: v.to(dtype) for k, v in model.fast_inputs(va.mu, va.L_mu).items()}
    model = model.to(dtype)
    sweeps = None
    if config.cost == 3 and dof in (3, 4) and w.lambda_mono > 0:
        mu_s, L_s, shape_s, step_s = training_sweeps(dof)
        sweeps = (mu_s.to(dtype), L_s.to(dtype), shape_s, step_s)
    opt = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(
        opt,
        mode="min",
        factor=config.plateau_factor,
        patience=config.plateau_patience,
        threshold=config.plateau_threshold,
        min_lr=config.min_learning_rate,
    )
    n_tr = train_data.n
    bs = n_tr if config.batch_size is None else min(int(config.batch_size), n_tr)
    starts = torch.arange(0, n_tr - bs + 1, bs)
    key = {1: "cost1", 2: "cost2_train", 3: "cost3"}[config.cost]
    hist: dict[str, list[float]] = {"epoch": [], "train_cost": [], "val_cost": [], "lr": []}
    for k in ("mse", "difference_penalty", "correlation_penalty", "mae", "monotonicity"):
        hist["val_" + k] = []
    best = (math.inf, -1, copy.deepcopy(model.state_dict()))
    t0 = time.perf_counter()
    for epoch in range(1, config.epochs + 1):
        model.train()
        total, count = 0.0, 0
        for s in starts[torch.randperm(len(starts), generator=gen)].tolist():
            batch = {k: v[s : s + bs] for k, v in inputs.items()}
            F, L, B = model.fast_value_and_interaction(batch, denominator=True)
            ang = angle_tr[s : s + bs, dof].double()
            terms = cost_terms(L.double(), F.double(), ang, dof, w, config.cost)
            mono = None
            if sweeps is not None:
                Fs = model(sweeps[0]).reshape(sweeps[2])
                mono = monotonicity_penalty(Fs, sweeps[3], w.mono_margin)
            loss = _cost_of(terms, config.cost, mono, w)
            if config.cost == 3 and w.lambda_pole > 0:
                loss = loss + w.lambda_pole * torch.relu(w.b_min - B).double().mean()
            if not torch.isfinite(loss):
                continue  # a batch where B crossed zero: skip the step, keep going
            opt.zero_grad(set_to_none=True)
            loss.backward()
            norm = nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip or math.inf)
            if not torch.isfinite(norm):
                continue  # overflowing gradient (cost II far from the band): skip the step
            opt.step()
            total += float(loss.detach()) * bs
            count += bs
        train_cost = total / count if count else math.inf
        Fv, Lv = _fast_all(model, va, inputs=val_inputs)
        vt = {
            k: float(v)
            for k, v in cost_terms(Lv.double(), Fv.double(), va.pose[:, dof], dof, w).items()
        }
        mono_v = math.nan
        if sweeps is not None:
            with torch.no_grad():
                Fs = model(sweeps[0]).reshape(sweeps[2])
                mono_v = float(monotonicity_penalty(Fs, sweeps[3], w.mono_margin))
        vt["cost3"] = (
            vt["mse_full"]
            + w.lambda2 * vt["correlation_penalty"]
            + (0.0 if sweeps is None else w.lambda_mono * mono_v)
        )
        val_cost = vt[key]
        sched.step(train_cost if math.isfinite(train_cost) else math.inf)
        row = {
            "epoch": epoch,
            "train_cost": train_cost,
            "val_cost": val_cost,
            "lr": opt.param_groups[0]["lr"],
        }
        for k in ("mse", "difference_penalty", "correlation_penalty", "mae"):
            row["val_" + k] = vt[k]
        row["val_monotonicity"] = mono_v
        for k, v in row.items():
            hist[k].append(float(v))
        if math.isfinite(val_cost) and val_cost < best[0]:
            best = (val_cost, epoch, copy.deepcopy(model.state_dict()))
        if progress is not None:
            progress(epoch, row)
    model.load_state_dict(best[2])
    model = model.double()
    return TrainResult(model, config, hist, best[1], best[0], time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# Saving (weights-only arrays + JSON; never a pickle)

WEIGHTS_FILE = "weights.npz"
CONFIG_FILE = "config.json"
HISTORY_FILE = "history.json"
FORMAT = "momentvs-function-feature"


def _config_json(cfg: TrainConfig) -> dict:
    d = asdict(cfg)
    d["structure_literature"] = list(cfg.structure_literature)
    return d


def save_model(
    out,
    result: TrainResult | FunctionFeature,
    config: TrainConfig | None = None,
    extra: dict | None = None,
) -> Path:
    """Write ``weights.npz``, ``config.json`` (and ``history.json`` of a TrainResult) to ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(result, TrainResult):
        model, config = result.model, result.config
    else:
        model, config = result, config or TrainConfig()
    state = {k: v.detach().double().cpu().numpy() for k, v in model.state_dict().items()}
    tmp = out / (WEIGHTS_FILE + ".tmp.npz")
    np.savez(tmp, **state)
    tmp.replace(out / WEIGHTS_FILE)
    st = model.structure
    meta = {
        "format": FORMAT,
        "version": 1,
        "n_parameters": model.n_parameters,
        "breakdown": model.breakdown(),
        "axis": config.axis,
        "dof_index": dof_index(config.axis),
        "cost_function": config.cost,
        "structure": {
            "scales": list(st.scales),
            "literature": list(st.literature),
            "signed_powers": st.signed_powers,
            "moments": list(MOMENTS),
        },
        "train": _config_json(config),
    }
    if isinstance(result, TrainResult):
        meta.update(
            best_epoch=result.best_epoch,
            best_val_cost=result.best_val_cost,
            train_seconds=result.seconds,
        )
        (out / HISTORY_FILE).write_text(json.dumps(result.history) + "\n")
    meta.update(extra or {})
    (out / CONFIG_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    return out


def load_model(path) -> tuple[FunctionFeature, dict]:
    """A saved model (float64) and its ``config.json``; raises InputError for a bad folder."""
    path = Path(path)
    cfg_p, w_p = path / CONFIG_FILE, path / WEIGHTS_FILE
    if not cfg_p.is_file() or not w_p.is_file():
        raise InputError(
            f"{path}: not a function-feature model (needs {CONFIG_FILE}, {WEIGHTS_FILE})"
        )
    try:
        meta = json.loads(cfg_p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{cfg_p}: unreadable ({exc})") from None
    if meta.get("format") != FORMAT:
        raise InputError(f"{cfg_p}: not a {FORMAT} config")
    st = meta["structure"]
    model = FunctionFeature(
        FunctionStructure(
            tuple(float(s) for s in st["scales"]),
            tuple(st["literature"]),
            bool(st["signed_powers"]),
        )
    )
    try:
        with np.load(w_p, allow_pickle=False) as z:
            state = {k: torch.from_numpy(np.array(z[k])) for k in z.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"{w_p}: unreadable ({exc})") from None
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise InputError(f"{w_p}: weights do not match the config ({exc})") from None
    return model.double(), meta


def train_config_from_meta(meta: dict) -> TrainConfig:
    """The :class:`TrainConfig` stored in a model's ``config.json``."""
    d = dict(meta["train"])
    d["weights"] = CostWeights(**d["weights"])
    d["structure_literature"] = tuple(d["structure_literature"])
    return TrainConfig(**d)
