"""Random search of the DNN's hyperparameters (thesis 5.2, Table 5.1) with Optuna.

The space of 5.2: activation (relu, leaky_relu, tanh, sigmoid), batch size 32-512 (powers of
two), 1-4 hidden layers of 16-256 units (one head, as the models the search suggested), learning
rate 1e-2, 1e-3 or 1e-4, Adam or AdamW. Optuna's ``RandomSampler`` draws the trials (the
thesis used Keras' RandomSearch); each trial trains for ``epochs`` and scores the validation
set's average scaled MAE (Table 5.4 ranges), the thesis' main metric.

Several processes share one study through Optuna's RDB storage: start the same command in
each with the same ``--storage`` and ``--study``, e.g. ``sqlite:///study.db`` on one machine
or ``postgresql://user:password@host/db`` across machines (needs ``psycopg2``); every process
adds its ``--trials`` to the study and the best trial is the study's. Seeds: with ``seed``
given, process-independent draws need a different seed per process (the default, None, draws
from the OS).
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np

from momentvs.errors import InputError

__all__ = ["SPACE", "suggest_config", "tune"]

SPACE = {
    "activation": ("relu", "leaky_relu", "tanh", "sigmoid"),
    "batch": (32, 64, 128, 256, 512),
    "n_layers": (1, 4),
    "units": (16, 256, 16),
    "lr": (1e-2, 1e-3, 1e-4),
    "optimizer": ("adam", "adamw"),
}


def suggest_config(trial, epochs: int, inputs: str = "thesis15"):
    """A :class:`~.dnn_model.DNNConfig` drawn from :data:`SPACE` by an Optuna trial."""
    from momentvs.learn.dnn.model import DNNConfig

    n = trial.suggest_int("n_layers", *SPACE["n_layers"])
    lo, hi, step = SPACE["units"]
    units = tuple(trial.suggest_int(f"units_{i}", lo, hi, step=step) for i in range(n))
    return DNNConfig(
        inputs=inputs, shared=units, trans=(), rot=(),
        activation=trial.suggest_categorical("activation", SPACE["activation"]),
        batch=trial.suggest_categorical("batch", SPACE["batch"]),
        lr=trial.suggest_categorical("lr", SPACE["lr"]),
        optimizer=(opt := trial.suggest_categorical("optimizer", SPACE["optimizer"])),
        weight_decay=0.01 if opt == "adamw" else 0.0,  # torch's AdamW default
        epochs=epochs, seed=trial.number,
    )  # fmt: skip


def redact_url(text: str | None, url: str | None = None) -> str | None:
    """``text`` with the password of a database URL (``scheme://user:password@host``) as
    ``***``; with ``url``, also every verbatim occurrence of that URL's password."""
    if text is None:
        return None
    out = re.sub(r"(//[^:/@\s]+):[^@/\s]*@", r"\1:***@", text)
    m = re.search(r"//[^:/@\s]+:([^@/\s]+)@", url or "")
    if m and m.group(1):
        out = out.replace(m.group(1), "***")
    return out


def tune(
    train_path,
    val_path,
    trials: int = 10,
    storage: str | None = None,
    study_name: str = "dnn",
    epochs: int = 20,
    max_train: int | None = None,
    seed: int | None = None,
    threads: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run ``trials`` random-search trials into the (shared) study; the study's summary."""
    try:
        import optuna
    except ImportError:
        raise InputError("tuning needs optuna: pip install optuna") from None
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.train import train

    if trials < 1 or epochs < 1:
        raise InputError("need --trials >= 1 and --epochs >= 1")
    tr, va = load_dataset(train_path), load_dataset(val_path)
    if max_train is not None and max_train < tr.n:
        tr = tr.take(np.arange(max_train))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(
            study_name=study_name, storage=storage, direction="minimize",
            sampler=optuna.samplers.RandomSampler(seed=seed), load_if_exists=True,
        )  # fmt: skip
    except Exception as exc:  # bad URL, unreachable database
        where, why = redact_url(storage), redact_url(str(exc), storage)
        raise InputError(f"cannot open study {study_name!r} in {where!r}: {why}") from None

    def objective(trial):
        cfg = suggest_config(trial, epochs)
        res = train(tr, va, cfg, threads=threads)
        score = res.model.meta["metrics"]["val_average_scaled_mae"]
        trial.set_user_attr("val_loss", res.model.meta["metrics"]["best_val_loss"])
        if progress is not None:
            progress(f"trial {trial.number}: {score:.4e} {trial.params}")
        return score

    study.optimize(objective, n_trials=trials)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    return {
        "study": study_name,
        "storage": redact_url(storage),
        "n_trials": len(done),
        "best_value": float(study.best_value),
        "best_params": study.best_params,
        "best_trial": study.best_trial.number,
    }
