"""Optimization of the function feature (thesis 4.3, Fig. 4.1): data, Adam, best model.

:func:`prepare` turns a :class:`~momentvs.learn.Dataset` into tensors, :func:`train` runs
cost function I (eqs. 4.7-4.14), II (eqs. 4.15-4.16) or III (ours, 6.2.2) with Adam, the
learning rate reduced on a plateau, and keeps the model of least validation cost (4.3-4.4,
Table 4.5 defaults). Training goes through the closed form of
:meth:`~momentvs.learn.function.model.FunctionFeature.fast_value_and_interaction`.

Imports torch (the package's other torch modules: ``model``, ``kernels``, ``costs``).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from momentvs.errors import InputError
from momentvs.learn.function.config import CostWeights, TrainConfig, TrainResult
from momentvs.learn.function.costs import cost_terms, monotonicity_penalty, training_cost
from momentvs.learn.function.io import load_model
from momentvs.learn.function.model import FunctionFeature, fused_kernels
from momentvs.learn.function.structure import (
    FunctionStructure,
    dof_index,
    moment_inputs,
    moment_scales,
)
from momentvs.learn.function.sweeps import sweep_inputs
from momentvs.moments import Moments

__all__ = ["Prepared", "evaluate_terms", "prepare", "train", "training_sweeps"]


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
    config: TrainConfig | None = None,
    progress: Callable[[int, dict], None] | None = None,
    model: FunctionFeature | None = None,
) -> TrainResult:
    """Optimize the coefficients (4.3, Fig. 4.1): Adam, LR reduction on plateau, best model.

    ``val_data`` None validates on the training set. ``progress(epoch, row)`` is called after
    every epoch with that epoch's history row.
    """
    config = config or TrainConfig()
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
    fused = not model.structure.signed_powers and fused_kernels() is not None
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
            loss = training_cost(terms, config.cost, mono, w)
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
