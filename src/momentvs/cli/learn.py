"""``momentvs train dnn``, ``momentvs evaluate dnn`` and ``momentvs tune dnn`` (thesis ch. 5).

``train_app`` and ``evaluate_app`` are typer apps that :mod:`momentvs.cli` registers as
``momentvs train`` and ``momentvs evaluate``; :func:`tune_dnn_command` is added to the existing
``tune`` app (next to ``tune gains``) there. torch is imported only when a command trains.
Bad input exits with status 2 and one line ``error: ...``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from momentvs.cli.common import check_output_file, seed_option, setup_option, sub_app
from momentvs.errors import InputError

__all__ = ["evaluate_app", "evaluate_dnn_command", "train_app", "train_dnn_command",
           "train_dnn_refine_command", "train_pipeline_command", "tune_dnn_command"]  # fmt: skip

train_app = sub_app("Train learned features (the DNN pose features of thesis ch. 5).")
evaluate_app = sub_app("Evaluate learned features on a test set (thesis Tables 5.5-5.9).")


def _layers(text: str | None, what: str):
    if text is None:
        return None
    text = text.strip()
    if text in ("", "none", "-"):
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--{what} must be comma-separated layer sizes, got {text!r}") from None


@train_app.command("dnn")
def train_dnn_command(
    data: Path = typer.Option(..., "--data", help="Training data set (.npz)."),
    val: Path = typer.Option(..., "--val", help="Validation data set (.npz): picks the best."),
    out: Path = typer.Option(..., "--out", help="Output folder (model, curves, checkpoint)."),
    preset: str = typer.Option(
        "thesis",
        "--preset",
        help="table5.5, table5.6, table5.7, table5.8, thesis (Fig. 5.5, 1000 epochs) or ours "
        "(extended inputs, SiLU units, cosine schedule).",
    ),  # fmt: skip
    epochs: int = typer.Option(None, "--epochs", help="Epochs (preset's default)."),
    batch: int = typer.Option(None, "--batch", help="Batch size (Table 5.1: 512)."),
    lr: float = typer.Option(None, "--lr", help="Learning rate (Table 5.1: 1e-3)."),
    seed: int = seed_option(0, "Initialization and shuffling seed (>= 0)."),
    inputs: str = typer.Option(None, "--inputs", help="moments10, thesis15 or extended."),
    rotation: str = typer.Option(None, "--rotation", help="euler (thesis) or r6d."),
    shared: str = typer.Option(None, "--shared", help="Shared layer sizes, e.g. 80,224."),
    trans: str = typer.Option(None, "--trans", help="Translation branch sizes, or none."),
    rot: str = typer.Option(None, "--rot", help="Rotation branch sizes, or none."),
    schedule: str = typer.Option(None, "--schedule", help="constant or cosine."),
    loss: str = typer.Option(None, "--loss", help="mse or l1."),
    threads: int = typer.Option(None, "--threads", help="torch CPU threads (default <= 2)."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/checkpoint.pt."),
    init: Path = typer.Option(
        None,
        "--init",
        help="Fine-tune: start from this model's weights and normalization (same network and "
        "inputs as the preset).",
    ),  # fmt: skip
) -> None:
    """Train the DNN pose features (thesis 5.4): Adam, best model by validation loss."""
    from momentvs.learn.dnn.model import PRESETS

    if preset not in PRESETS:
        raise InputError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    kw = {"epochs": epochs, "batch": batch, "lr": lr, "inputs": inputs,
          "rotation": rotation, "schedule": schedule, "loss": loss,
          "shared": _layers(shared, "shared"), "trans": _layers(trans, "trans"),
          "rot": _layers(rot, "rot")}  # fmt: skip
    cfg = PRESETS[preset].replace(seed=seed, **{k: v for k, v in kw.items() if v is not None})
    from momentvs.learn.dnn.train import train_files

    def show(r):
        mark = " *" if r.best else ""
        typer.echo(f"epoch {r.epoch}/{r.epochs}  train {r.train_loss:.5f}  val "
                   f"{r.val_loss:.5f}{mark}  lr {r.lr:.2e}  {r.seconds:.1f} s",
                   err=True)  # fmt: skip

    res = train_files(data, val, cfg, out, resume=resume, threads=threads, progress=show,
                      init=init)  # fmt: skip
    m = res.model.meta["metrics"]
    typer.echo(
        f"best epoch {m['best_epoch']} of {m['epochs_run']}: validation loss "
        f"{m['best_val_loss']:.5f}, average scaled MAE {m['val_average_scaled_mae']:.3e}"
    )
    typer.echo(f"wrote {out}/model.json, weights.npz, loss.png, history.json")  # fmt: skip


@evaluate_app.command("dnn")
def evaluate_dnn_command(
    model: Path = typer.Argument(None, help="Model folder (default: the shipped model)."),
    data: Path = typer.Option(..., "--data", help="Test data set (.npz)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    plot: Path = typer.Option(None, "--plot", help="Write actual-vs-predicted PNG here."),
    no_refine: bool = typer.Option(
        False, "--no-refine", help="The network alone, without the model's refinement."
    ),
) -> None:
    """MAE, scaled MAE (Tables 5.5-5.9) and the interaction matrix of eq. 5.6."""
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.evaluate import (
        evaluate_model,
        plot_actual_vs_predicted,
        report_lines,
    )
    from momentvs.learn.dnn.model import load_model
    from momentvs.setup.reference import dnn_reference

    check_output_file(plot, "--plot", (".png", ".pdf", ".svg"))
    mdl = load_model(model)
    res = evaluate_model(mdl, load_dataset(data), refine=not no_refine)
    if plot is not None:
        plot_actual_vs_predicted(res["_actual"], res["_pred"], plot)
    res = {k: v for k, v in res.items() if not k.startswith("_")}
    res["model"] = mdl.path
    if as_json:
        json.dump(res, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return
    typer.echo(f"model {mdl.path} on {data}")
    for line in report_lines(res, dnn_reference()):
        typer.echo(line)
    if plot is not None:
        typer.echo(f"wrote {plot}")


@train_app.command("pipeline")
def train_pipeline_command(
    setup: str = setup_option(),
    out: Path = typer.Option(..., "--out", help="Output folder: model, refine.json, card.md."),
    budget_min: float = typer.Option(
        60.0, "--budget-min", help="Wall-time budget in minutes (>= 3): sets data and epochs."
    ),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted run in OUT."),
    seed: int = seed_option(0, "Seed of the data sets and the training (>= 0)."),
    model: str = typer.Option(
        "mlp",
        "--model",
        help="mlp (moments -> MLP, thesis ch. 5) or cnn (a small CNN on the "
        "pipeline's region of interest, thesis 6.2.3; no refinement).",
    ),
    work: Path = typer.Option(None, "--work", help="Data sets and stage models (OUT/work)."),
    workers: int = typer.Option(2, "--workers", help="Processes that render the data sets."),
    threads: int = typer.Option(
        1,
        "--threads",
        help="torch CPU threads (1: the small network gains little from more, "
        "and 2 threads on a loaded 2-core machine run several times slower).",
    ),
) -> None:
    """Data, training, refinement, evaluation on held-out lightings and a model card, in one
    resumable command (module momentvs.learn.dnn.pipeline)."""
    from momentvs.learn.dnn.pipeline import plan_for, run_pipeline

    plan_for(setup, budget_min, seed, model, workers)  # bad input: one line, before anything
    if model == "cnn":  # the direct-image CNN: its own stages (momentvs.learn.cnn)
        from momentvs.learn.cnn.pipeline_cnn import run_cnn_pipeline as run_pipeline
    try:
        extra = {} if model == "cnn" else {"model": model}
        state = run_pipeline(setup, out, budget_min=budget_min, seed=seed, **extra,
                             work=work, resume=resume, workers=workers, threads=threads,
                             say=lambda line: typer.echo(line, err=True))  # fmt: skip
    except KeyboardInterrupt:
        typer.echo(f"interrupted: rerun with --resume to continue {out}", err=True)
        raise typer.Exit(code=130) from None
    ev = state["done"]["evaluate"]
    single = [r for n, r in ev.items() if n.startswith("test_lighting")]
    net = sum(r["network"] for r in single) / len(single)
    if model == "cnn":
        typer.echo(f"wrote {out}/model.json, weights.npz, card.md: on held-out lightings the "
                   f"CNN scores {net:.2e} average scaled MAE in "
                   f"{state['spent_s'] / 60:.1f} min")  # fmt: skip
        return
    ref = sum(r["refined"] for r in single) / len(single)
    typer.echo(f"wrote {out}/model.json, weights.npz, refine.json, card.md: on held-out "
               f"lightings the network scores {net:.2e}, refined {ref:.2e} average scaled MAE "
               f"in {state['spent_s'] / 60:.1f} min")  # fmt: skip


@train_app.command("dnn-refine")
def train_dnn_refine_command(
    model: Path = typer.Argument(None, help="Model folder (default: the shipped model)."),
    data: Path = typer.Option(
        ..., "--data", help="Realistic-profile data set (.npz) the network was not trained on."
    ),
    n: int = typer.Option(30000, "--n", help="Samples to use (a random subset)."),
    iterations: int = typer.Option(2, "--iterations", help="Gauss-Newton steps."),
) -> None:
    """Fit the refinement of a model's poses with the exact moment model (refine.json)."""
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.evaluate import evaluate_model
    from momentvs.learn.dnn.model import load_model
    from momentvs.learn.dnn.refine import fit_refiner

    mdl = load_model(model)
    ds = load_dataset(data)
    mdl.refiner = fit_refiner(mdl, ds, n=n, iterations=iterations)
    path = mdl.refiner.save(mdl.path)
    res = evaluate_model(mdl, ds)
    typer.echo(f"wrote {path}; on {data} (its fitting data): average scaled MAE "
               f"{res['network']['average_scaled_mae']:.3e} (network) -> "
               f"{res['average_scaled_mae']:.3e} (refined)")  # fmt: skip


def tune_dnn_command(
    data: Path = typer.Option(..., "--data", help="Training data set (.npz)."),
    val: Path = typer.Option(..., "--val", help="Validation data set (.npz): the objective."),
    trials: int = typer.Option(10, "--trials", help="Trials this process runs."),
    storage: str = typer.Option(
        None,
        "--storage",
        help="Optuna RDB storage shared by processes, e.g. sqlite:///study.db or "
        "postgresql://user@host/db across machines (default: in memory).",
    ),  # fmt: skip
    study: str = typer.Option("dnn", "--study", help="Study name in the storage."),
    epochs: int = typer.Option(20, "--epochs", help="Epochs per trial."),
    max_train: int = typer.Option(None, "--max-train", help="Use at most N training samples."),
    seed: int = seed_option(None, "Sampler seed (>= 0; default: random)."),
    threads: int = typer.Option(None, "--threads", help="torch CPU threads (default <= 2)."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Random search of thesis 5.2 (Table 5.1's space) with Optuna's random sampler."""
    from momentvs.learn.dnn.tune import tune

    res = tune(data, val, trials=trials, storage=storage, study_name=study, epochs=epochs,
               max_train=max_train, seed=seed, threads=threads,
               progress=lambda s: typer.echo(s, err=True))  # fmt: skip
    if as_json:
        json.dump(res, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return
    typer.echo(f"study {res['study']}: {res['n_trials']} trials in all, best value "
               f"{res['best_value']:.5f} with {res['best_params']}")  # fmt: skip
