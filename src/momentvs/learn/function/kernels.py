"""Fused numba kernels of the closed-form F, L_F (eqs. 4.1, 4.5-4.6), forward and backward.

One pass a sample: the values of A and B (eqs. 4.2-4.3) and their derivatives ``c`` with
respect to the logs of the positive moments, the signed items and the literature terms, then
``L_F = sum_k (c_A,k - F c_B,k) / B rows_k`` (the quotient rule of eq. 4.1 contracted with
the fixed rows of :meth:`~momentvs.learn.function.model.FunctionFeature.fast_inputs`). The
backward is derived by hand. :class:`FusedRows` wraps them as a torch autograd function.

Only for the fixed signed powers and float64. The references they are tested against are the
vectorized torch closed form
(:meth:`~momentvs.learn.function.model.FunctionFeature.torch_value_and_interaction`), torch
autograd (:meth:`~momentvs.learn.function.model.FunctionFeature.value_and_interaction`) and
the numpy forward mode (:func:`momentvs.learn.function.structure.value_and_interaction`).

Imported (with numba) on first use by :func:`momentvs.learn.function.model.fused_kernels`;
compiled on the first call and cached on disk by numba (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np
import torch

from momentvs.learn.function.structure import (
    TYPE1_PAIRS,
    TYPE2_ITEM,
    TYPE2_MOMENT,
    TYPE3_PAIRS,
)

__all__ = ["PARAMS", "FusedRows"]

#: Parameter arrays of the kernels, each stacked (A, B); ``w1`` as the symmetric (10, 10) W.
PARAMS = ("w1", "w2", "p2", "w3", "p3", "w4", "p4", "w5", "w6", "wl")
#: Index arrays (i1, j1, v2, q2, a3, b3) of the term types (Table A.1).
INDEX = tuple(
    np.asarray(a, dtype=np.int64)
    for a in (
        [a for a, _ in TYPE1_PAIRS],
        [b for _, b in TYPE1_PAIRS],
        TYPE2_MOMENT,
        TYPE2_ITEM,
        [a for a, _ in TYPE3_PAIRS],
        [b for _, b in TYPE3_PAIRS],
    )
)


def _jit(fn):
    return numba.njit(cache=True, nogil=True, fastmath=True)(fn)


def _jit_inline(fn):
    return numba.njit(cache=True, fastmath=True, inline="always")(fn)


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


class FusedRows(torch.autograd.Function):
    """F, L_F, B of the closed form by the numba kernels, with their hand-derived backward.

    ``FusedRows.apply(inputs, *params)``: ``inputs`` of
    :meth:`~momentvs.learn.function.model.FunctionFeature.fast_inputs` (float64), ``params``
    the arrays of :data:`PARAMS`, stacked (A, B). The 72 exponentials a sample (types 2-4 of
    A and B) are one vectorized torch ``exp`` of ``log_pos @ P`` (:func:`_exponent_matrix`);
    the kernels do the rest in one pass a sample, saving the derivatives ``c`` of A and B for
    the backward.
    """

    @staticmethod
    def forward(ctx, inputs, *params):
        lp, Q, rows, lit = _kernel_arrays(inputs)
        idx = INDEX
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
        return (None,) + grads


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
