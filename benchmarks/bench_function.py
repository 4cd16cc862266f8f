"""Benchmark of the function-feature optimization (thesis 4.3): 500 epochs over 400,000 samples.

Run: ``python benchmarks/bench_function.py [--quick] [--epochs K] [--n N] [--full] [--out FILE]``.
Generates ``N`` (default 400,000) exact training samples and N/10 validation samples, then times
``K`` (default 3) full epochs of :func:`~momentvs.learn.function.train.train` (cost function
I, one thread, the whole set a step, plus the validation pass) and extrapolates to 500 epochs
(target <= 600 s). The baseline, timed in the same process on the same data, is a faithful copy
of the training step this module replaced (the per-term closed form in float32 with its
(N, 7, 51) table of fixed terms), projected the same way (with the same preparation and
set-up). ``--full`` runs all 500 epochs; ``--quick`` 2,048 samples, one epoch.
"""

from __future__ import annotations

import sys
import tempfile
import time
from itertools import combinations
from pathlib import Path

from _figures import standalone

N_TRAIN, EPOCHS, TARGET_S = 400_000, 500, 600.0


# --- the replaced step (baseline), a copy of its non-signed-power path ------------------------


def legacy_inputs(model, mu, L_mu):
    """Inputs of the replaced closed form (float32)."""
    import torch

    from momentvs.learn.function.structure import POSITIVE_INDEX as _POS
    from momentvs.learn.function.structure import SIGNED_INDEX as _SIG

    sc = torch.tensor(model.structure.scales, dtype=mu.dtype)
    x, Lx = mu / sc, L_mu / sc[:, None]
    log_pos = torch.log(x[:, _POS])
    G = L_mu[:, _POS] / mu[:, _POS, None]
    xs, Ls = x[:, _SIG], Lx[:, _SIG]
    n = xs.shape[0]
    Q = torch.stack([xs, xs * xs], -1).reshape(n, 10)
    LQ = torch.stack([Ls, 2.0 * xs[..., None] * Ls], 2).reshape(n, 10, 6)
    i1, j1 = model.A.i1, model.A.j1
    vals = torch.cat([torch.ones(n, 1, dtype=Q.dtype), Q, Q[:, i1] * Q[:, j1]], 1)
    rows = torch.cat(
        [
            torch.zeros(n, 1, 6, dtype=Q.dtype),
            LQ,
            LQ[:, i1] * Q[:, j1, None] + Q[:, i1, None] * LQ[:, j1],
        ],
        1,
    )
    out = {
        "log_pos": log_pos,
        "log_a3": log_pos[:, [0, 0, 1]],
        "log_b3": log_pos[:, [1, 2, 2]],
        "Q": Q,
        "GLQ": torch.cat([G, LQ], 1).contiguous(),
        "Phi": torch.cat([vals[:, None, :], rows.transpose(1, 2)], 1).contiguous(),
    }
    return {k: v.float() for k, v in out.items()}


def legacy_value_and_interaction(model, inputs):
    """F, L_F, B as the replaced implementation computed them."""
    import torch

    st = model._stacked
    lp = inputs["log_pos"]
    n = lp.shape[0]
    Q = inputs["Q"]
    Qb = Q[:, None, :]
    w_int = torch.cat([st("w6"), st("w5"), st("w1")], 1).T
    vl = (inputs["Phi"].view(-1, 51) @ w_int).view(n, 7, 2)
    val, L_int = vl[:, 0], vl[:, 1:].transpose(1, 2)
    p4, w4 = st("p4"), st("w4")
    t4 = torch.exp(lp[:, None, :] * p4) * w4
    val = val + t4.sum(-1)
    alpha = t4 * p4
    p2 = st("p2").view(2, 3, 10)
    c2 = torch.exp(lp[:, None, :, None] * p2) * st("w2").view(2, 3, 10)
    cq = c2 * Qb[:, :, None, :]
    val = val + cq.sum((-1, -2))
    alpha = alpha + (cq * p2).sum(-1)
    beta = c2.sum(-2)
    p3 = st("p3")
    e3 = inputs["log_a3"][:, None, :] * p3[..., 0] + inputs["log_b3"][:, None, :] * p3[..., 1]
    t3 = torch.exp(e3) * st("w3")
    val = val + t3.sum(-1)
    tri = list(combinations(range(3), 2))
    eye = torch.eye(3, dtype=lp.dtype)
    a3 = torch.tensor([a for a, _ in tri])
    b3 = torch.tensor([b for _, b in tri])
    M3 = p3[..., :1] * eye[a3] + p3[..., 1:] * eye[b3]
    alpha = alpha + torch.einsum("npk,pkv->npv", t3, M3)
    L = torch.bmm(torch.cat([alpha, beta], -1), inputs["GLQ"]) + L_int
    F = val[:, 0] / val[:, 1]
    LF = (L[:, 0] - F[:, None] * L[:, 1]) / val[:, 1:2]
    return F, LF, val[:, 1]


def legacy_epoch_seconds(tr, va, steps: int = 2) -> float:
    """Seconds of one epoch (one full-batch Adam step + validation) of the replaced code."""
    import torch

    from momentvs.learn.function.config import CostWeights
    from momentvs.learn.function.costs import cost_terms
    from momentvs.learn.function.model import FunctionFeature
    from momentvs.learn.function.structure import FunctionStructure, moment_scales

    model = FunctionFeature(FunctionStructure(moment_scales(tr))).init_random(0).float()
    inp = legacy_inputs(model.double(), tr.mu, tr.L_mu)
    model = model.float()
    vinp = legacy_inputs(model.double(), va.mu, va.L_mu)
    model = model.float()
    ang = tr.pose[:, 3].double()
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    w = CostWeights()
    times = []
    for _ in range(steps + 1):
        t0 = time.perf_counter()
        F, L, _ = legacy_value_and_interaction(model, inp)
        loss = cost_terms(L.double(), F.double(), ang, 3, w)["cost1"]
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        with torch.no_grad():
            Fv, Lv, _ = legacy_value_and_interaction(model, vinp)
            cost_terms(Lv.double(), Fv.double(), va.pose[:, 3].double(), 3, w)
        times.append(time.perf_counter() - t0)
    return min(times[1:])


# --- the benchmark ------------------------------------------------------------------------------


def run(report, quick: bool = False, epochs: int | None = None, n: int | None = None) -> None:
    """Add the epoch time and the projected 500 epochs, each against the replaced step."""
    import torch

    from momentvs.datasets.generate import generate
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.function.config import TrainConfig
    from momentvs.learn.function.model import fused_kernels as _kernels
    from momentvs.learn.function.train import prepare, train

    k = epochs if epochs is not None else (1 if quick else 3)
    n = n if n is not None else (2048 if quick else N_TRAIN)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    _kernels()
    compile_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        generate(d / "tr.npz", n, seed=1, mode="exact", workers=1)
        generate(d / "va.npz", max(n // 10, 64), seed=2, mode="exact", workers=1)
        t0 = time.perf_counter()
        tr, va = prepare(load_dataset(d / "tr.npz")), prepare(load_dataset(d / "va.npz"))
        prep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    train(tr, va, TrainConfig(axis="x", cost=1, epochs=1))  # set-up (closed-form inputs) + 1
    setup_and_one = time.perf_counter() - t0
    res = train(tr, va, TrainConfig(axis="x", cost=1, epochs=k))
    per_epoch = res.seconds / k
    setup = max(0.0, setup_and_one - per_epoch)
    scale = N_TRAIN / n
    total = prep_s + setup + EPOCHS * per_epoch * scale
    base = legacy_epoch_seconds(tr, va, steps=1 if quick else 2)
    base_total = prep_s + setup + EPOCHS * base * scale
    readme = "function features, 500 epochs x 400,000 samples (projected from 3 epochs)"
    baseline = "the replaced float32 per-term step, same data"
    note = (
        f"{tr.n} samples (+{va.n} validation), cost I, 1 thread, full batch; kernels "
        f"{compile_s:.1f} s, prepare {prep_s:.1f} s, set-up {setup:.1f} s"
    )
    report.add("function_epoch", per_epoch, "s", baseline, base, note=f"{k} epochs timed")
    report.add(
        "function_500_epochs_projected",
        total,
        "s",
        baseline,
        base_total,
        target=TARGET_S,
        readme=readme,
        note=note,
    )


def main(argv: list[str] | None = None):
    argv = sys.argv[1:] if argv is None else argv
    k = EPOCHS if "--full" in argv else None
    if "--epochs" in argv:
        k = int(argv[argv.index("--epochs") + 1])
    n = int(argv[argv.index("--n") + 1]) if "--n" in argv else None
    return standalone("bench_function", lambda r, q: run(r, q, k, n), argv)


if __name__ == "__main__":
    main()
