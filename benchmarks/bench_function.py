"""Benchmark of the function-feature optimization (thesis 4.3): 500 epochs over 400,000 samples.

Run: ``python benchmarks/bench_function.py [--epochs K] [--full]``. Generates 400,000 exact
samples, then times ``K`` (default 3) full epochs of :func:`~momentvs.learn.function_features.
train` (cost function I, one thread, float32, the whole set a step, plus the validation pass
over 40,000 samples) and extrapolates to 500 epochs (target <= 600 s). ``--full`` runs all 500.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

N_TRAIN, N_VAL, EPOCHS, TARGET_S = 400_000, 40_000, 500, 600.0


def main(argv: list[str] | None = None) -> dict[str, float]:
    import torch

    from momentvs.learn.dataset import generate, load_dataset
    from momentvs.learn.function_features import TrainConfig, prepare, train

    argv = sys.argv[1:] if argv is None else argv
    k = EPOCHS if "--full" in argv else 3
    if "--epochs" in argv:
        k = int(argv[argv.index("--epochs") + 1])
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        generate(d / "tr.npz", N_TRAIN, seed=1, mode="exact", workers=2)
        generate(d / "va.npz", N_VAL, seed=2, mode="exact", workers=2)
        t0 = time.perf_counter()
        tr, va = prepare(load_dataset(d / "tr.npz")), prepare(load_dataset(d / "va.npz"))
        prep_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    train(tr, va, TrainConfig(axis="x", cost=1, epochs=1))  # set-up (closed-form inputs) + 1
    setup_and_one = time.perf_counter() - t0
    res = train(tr, va, TrainConfig(axis="x", cost=1, epochs=k))
    per_epoch = res.seconds / k
    setup = max(0.0, setup_and_one - per_epoch)
    total = prep_s + setup + EPOCHS * per_epoch
    out = {
        "n_train": float(tr.n),
        "prepare_s": prep_s,
        "setup_s": setup,
        "epoch_s": per_epoch,
        "epochs_timed": float(k),
        "projected_500_epochs_s": total,
    }
    print(f"train function, cost I, {tr.n} samples, 1 thread, float32, full batch:")
    print(f"  prepare {prep_s:.1f} s, set-up {setup:.1f} s, {per_epoch:.3f} s/epoch ({k} timed)")
    verdict = "meets" if total <= TARGET_S else "misses"
    print(f"  500 epochs: {total:.0f} s projected ({verdict} the {TARGET_S:.0f} s target)")
    return out


if __name__ == "__main__":
    main()
