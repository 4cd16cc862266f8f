"""Gain tuning: per-feature gains searched with Optuna's TPE on simulated runs.

:func:`tune_gains` scores gains (:func:`evaluate_gains`, :func:`_score`) on training poses of
the Table 3.2 distribution and reports the best and the default gains on held-out poses; the
result can be merged into a tuned-gains file (:func:`~.tuned.save_tuned`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, replace

import numpy as np

from momentvs.errors import InputError
from momentvs.experiments.methods import template
from momentvs.experiments.montecarlo import random_initial_poses, wilson_interval
from momentvs.experiments.parallel import Runner
from momentvs.experiments.runs import ERR_KEYS, SimConfig
from momentvs.setup.lab import TOL_DEG, TOL_MM

__all__ = ["evaluate_gains", "tune_gains"]


def _score(summary: dict, duration_s: float) -> float:
    """Lower is better: time to converge, or the duration plus the scaled final error."""
    if summary["converged"]:
        return float(summary["time_to_converge_s"])
    fe = summary["final_error"]
    err = max(max(abs(fe[k]) for k in ERR_KEYS[:3]) / TOL_MM,
              max(abs(fe[k]) for k in ERR_KEYS[3:]) / TOL_DEG)  # fmt: skip
    return duration_s * (1.0 + min(err, 100.0))


def evaluate_gains(gains, poses, base: SimConfig, runner: Runner | None = None) -> dict:
    """Runs of ``base`` with ``gains`` from each pose: mean score, success, median ttc
    (``runner``: where they run, default this process)."""
    scores, ok, ttcs = [], 0, []
    cfgs = [replace(base, initial=pose, gains=tuple(gains), seed=base.seed + k)
            for k, pose in enumerate(poses)]  # fmt: skip
    for s in (runner or Runner()).map(cfgs):
        if "error" in s:
            continue
        scores.append(_score(s, base.duration_s))
        ok += s["converged"]
        if s["converged"]:
            ttcs.append(s["time_to_converge_s"])
    n = len(scores)
    return {
        "score": float(np.mean(scores)) if scores else float("inf"),
        "runs": n,
        "converged": ok,
        "success_rate": ok / n if n else None,
        "success_ci95": list(wilson_interval(ok, n)),
        "median_time_to_converge_s": float(np.median(ttcs)) if ttcs else None,
    }


def tune_gains(
    base: SimConfig,
    trials: int = 30,
    n_train: int = 8,
    n_test: int = 8,
    seed: int = 0,
    gain_range: tuple[float, float] = (0.05, 2.0),
    progress: Callable[[str], None] | None = None,
    workers: int = 1,
    dask=None,
    named: bool = False,
) -> dict:
    """Search per-feature gains (log-uniform in ``gain_range``, 1/s) with Optuna's TPE.

    Training and held-out poses are disjoint draws of the Table 3.2 distribution; ``named``
    adds the set-up's named initial poses (thesis-lab: Table 5.10's A-E) to the training
    poses, so that the gains are found for the poses that will be reported (held-out poses
    stay random). The objective is the mean :func:`_score` over the training poses; the best
    gains and the defaults are then evaluated on the held-out poses. Each trial's runs go to
    ``workers`` local processes or the ``dask`` cluster (:class:`~momentvs.experiments.
    parallel.Runner`, started once), the trials one after the other: the result does not
    depend on them.
    """
    try:
        import optuna
    except ImportError:
        raise InputError("tuning needs optuna: pip install optuna") from None
    base.check()
    if trials < 1 or n_train < 1 or n_test < 1:
        raise InputError("need trials, train and test counts >= 1")
    lo, hi = gain_range
    if not (0 < lo < hi):
        raise InputError(f"gain range must satisfy 0 < low < high, got {gain_range}")
    fs = template(base.method)
    poses = random_initial_poses(n_train + n_test, seed, base.scene())
    train, test = poses[:n_train], poses[n_train:]
    named_poses = base.scene().initial_poses if named else {}
    names = list(named_poses)
    train = [tuple(p) for p in named_poses.values()] + list(train)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial(
        {f"g_{f}": float(np.clip(g, lo, hi)) for f, g in zip(fs.features, fs.gains, strict=True)}
    )

    with Runner(workers, dask) as runner:

        def objective(trial):
            g = [trial.suggest_float(f"g_{f}", lo, hi, log=True) for f in fs.features]
            r = evaluate_gains(g, train, base, runner)
            if progress is not None:
                progress(f"trial {trial.number}")
            return r["score"]

        study.optimize(objective, n_trials=trials)
        best = [study.best_params[f"g_{f}"] for f in fs.features]
        held_out = {"best": evaluate_gains(best, test, base, runner),
                    "default": evaluate_gains(fs.gains, test, base, runner)}  # fmt: skip
    return {
        "method": base.method,
        "features": list(fs.features),
        "best_gains": best,
        "default_gains": list(fs.gains),
        "train_score": float(study.best_value),
        "held_out": held_out,
        "trials": trials,
        "n_train": n_train,
        "n_test": n_test,
        "named_poses": names,
        "seed": seed,
        "config": asdict(base),
    }
