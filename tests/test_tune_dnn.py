"""Random search of thesis 5.2: two processes add their trials to one SQLite study."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("torch")
optuna = pytest.importorskip("optuna")


def test_two_processes_share_one_sqlite_study(tmp_path):
    from momentvs.datasets.generate import generate
    from momentvs.datasets.store import load_dataset, save_dataset

    generate(tmp_path / "all.npz", 900, seed=9, mode="exact")
    ds = load_dataset(tmp_path / "all.npz")
    save_dataset(ds.take(np.arange(600)), tmp_path / "train.npz")
    save_dataset(ds.take(np.arange(600, 900)), tmp_path / "val.npz")
    url = f"sqlite:///{tmp_path / 'study.db'}"
    args = [sys.executable, "-m", "momentvs.cli", "tune", "dnn", "--data",
            str(tmp_path / "train.npz"), "--val", str(tmp_path / "val.npz"), "--trials", "2",
            "--epochs", "1", "--storage", url, "--study", "s", "--threads", "1"]  # fmt: skip
    # create the study first so the two processes do not race to create its tables
    optuna.create_study(study_name="s", storage=url, direction="minimize")
    procs = [subprocess.Popen(args + ["--seed", str(k)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for k in range(2)]  # fmt: skip
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    study = optuna.load_study(study_name="s", storage=url)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 4
    assert all(np.isfinite(t.value) and t.value > 0 for t in done)
    assert {"activation", "batch", "lr", "optimizer", "n_layers"} <= set(done[0].params)
