"""Cost functions of the function-feature optimization (thesis 4.3.1, 6.2.2), in torch.

* cost I (eq. 4.14): the MSE of the non-targeted elements of L_F (eq. 4.9), the difference
  penalty (eq. 4.10) and the correlation penalty 1 - |rho| (eqs. 4.12-4.13);
* cost II (eqs. 4.15-4.16): the per-element penalty phi of the deviation of L_F from the
  target row, summed over the 6 elements, mean over samples; its exponent capped in training
  (:func:`penalty_ii`);
* cost III (ours, 6.2.2 "cost function adjustments"): the signed squared error of the whole
  row, the correlation term and a monotonicity hinge over camera sweeps
  (:func:`monotonicity_penalty`), plus a barrier on the denominator in training.

The weights are :class:`~momentvs.learn.function.config.CostWeights` (Table 4.5).
"""

from __future__ import annotations

import torch

from momentvs.learn.function.config import CostWeights

__all__ = ["cost_terms", "monotonicity_penalty", "pearson", "penalty_ii", "training_cost"]

_DEFAULT = CostWeights()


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
    w: CostWeights = _DEFAULT,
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


def training_cost(
    terms: dict, cost: int, mono: torch.Tensor | None, w: CostWeights
) -> torch.Tensor:
    """The minimized cost of a batch from its :func:`cost_terms` (and the sweeps' hinge)."""
    if cost == 1:
        return terms["cost1"]
    if cost == 2:
        return terms["cost2_train"]
    out = terms["mse_full"] + w.lambda2 * terms["correlation_penalty"]
    return out if mono is None else out + w.lambda_mono * mono
