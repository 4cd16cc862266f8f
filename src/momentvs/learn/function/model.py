"""The function feature F = A / B (eqs. 4.1-4.4) as a torch module with trainable parameters.

:class:`FunctionFeature` holds the parameters of A and B (:class:`Polynomial`, Table A.1) and
evaluates F and its interaction row L_F (eqs. 4.5-4.6) three ways: by autograd
(:meth:`~FunctionFeature.value_and_interaction`, what :meth:`~FunctionFeature.evaluate` and
the servo use), and, for training, in closed form from parameter-free inputs computed once a
data set (:meth:`~FunctionFeature.fast_inputs`): vectorized torch
(:meth:`~FunctionFeature.torch_value_and_interaction`) or the fused numba kernels of
:mod:`momentvs.learn.function.kernels`. The terms themselves are defined in
:mod:`momentvs.learn.function.structure`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from momentvs.compiled import lazy_kernel
from momentvs.errors import InputError
from momentvs.learn.function.structure import (
    AXIS_LITERATURE,
    ITEMS,
    POSITIVE_INDEX,
    SIGNED_INDEX,
    TYPE1_PAIRS,
    TYPE2_ITEM,
    TYPE2_MOMENT,
    TYPE3_PAIRS,
    FunctionStructure,
    literature_feature,
    moment_inputs,
)
from momentvs.moments import Moments

__all__ = ["FunctionFeature", "Polynomial", "fused_kernels"]

_KERNELS: list = []


def fused_kernels():
    """The module :mod:`momentvs.learn.function.kernels`, or None without numba.

    Imported on the first call (numba compiles each kernel on its first call and caches it on
    disk); without it training takes the torch closed form.
    """
    return lazy_kernel(_KERNELS, "momentvs.learn.function.kernels")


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
        buffer = lambda name, v: self.register_buffer(name, v, persistent=False)  # noqa: E731
        buffer("i1", torch.tensor([a for a, _ in TYPE1_PAIRS]))
        buffer("j1", torch.tensor([b for _, b in TYPE1_PAIRS]))
        buffer("it_m", torch.tensor([m for m, _ in ITEMS]))
        buffer("it_p", torch.tensor([float(p) for _, p in ITEMS], dtype=torch.float64))
        buffer("v2", torch.tensor(TYPE2_MOMENT))
        buffer("q2", torch.tensor(TYPE2_ITEM))
        buffer("a3", torch.tensor([a for a, _ in TYPE3_PAIRS]))
        buffer("b3", torch.tensor([b for _, b in TYPE3_PAIRS]))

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


class FunctionFeature(nn.Module):
    """F = A / B (eq. 4.1) of scaled central moments; ``forward(mu)`` takes raw mu (N, 8)."""

    def __init__(self, structure: FunctionStructure | None = None):
        super().__init__()
        self.structure = structure = structure or FunctionStructure()
        n_lit = len(structure.literature)
        self.A = Polynomial(n_lit, structure.signed_powers)
        self.B = Polynomial(n_lit, structure.signed_powers)
        S = torch.zeros(40, 100, dtype=torch.float64)
        for k, (a, b) in enumerate(TYPE1_PAIRS):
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
        name = AXIS_LITERATURE.get(dof)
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
        log_pos = torch.log(x[:, POSITIVE_INDEX])
        signed = x[:, SIGNED_INDEX]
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
        log_pos = torch.log(x[:, POSITIVE_INDEX])
        xs, Ls = x[:, SIGNED_INDEX].contiguous(), Lx[:, SIGNED_INDEX].contiguous()
        out = {
            "log_pos": log_pos,
            "log_a3": log_pos[:, [0, 0, 1]].contiguous(),
            "log_b3": log_pos[:, [1, 2, 2]].contiguous(),
            "lp_rep": log_pos[:, self.A.v2].contiguous(),
            "xs": xs,
            "Ls": Ls,
        }
        rows = [L_mu[:, POSITIVE_INDEX] / mu[:, POSITIVE_INDEX, None]]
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

    def fast_value_and_interaction(self, inputs: dict[str, torch.Tensor], denominator=False):
        """F and L_F as :meth:`value_and_interaction`, in closed form (for training).

        Float64 inputs of a structure with fixed signed powers go through the fused numba
        kernels (one pass a sample, the backward derived by hand:
        :class:`~momentvs.learn.function.kernels.FusedRows`); other inputs through
        :meth:`torch_value_and_interaction`. Both equal autograd (tested).
        """
        kernels = None
        if not self.structure.signed_powers and inputs["log_pos"].dtype == torch.float64:
            kernels = fused_kernels()
        if kernels is not None:
            W = (self._stacked("w1") @ self.pair_scatter).view(2, 10, 10)
            params = [W] + [self._stacked(n) for n in kernels.PARAMS[1:-1]]
            if self.structure.literature:
                params.append(self._stacked("wl"))
            else:
                params.append(torch.zeros(2, 0, dtype=torch.float64))
            F, LF, B = kernels.FusedRows.apply(inputs, *params)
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
