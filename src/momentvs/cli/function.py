"""``momentvs train function`` and ``momentvs evaluate function`` (thesis chapter 4).

The two commands are plain functions, registered by the main CLI under its ``train`` and
``evaluate`` apps: ``app.command("function")(train_function_command)``. torch is imported
only when they run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer

__all__ = ["evaluate_function_command", "train_function_command"]


def _literature(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def train_function_command(
    axis: str = typer.Option("x", "--axis", help="x (R_x) or y (R_y); also vx..wz (6.2.2)."),
    cost: int = typer.Option(1, "--cost", help="1 (eq. 4.14), 2 (eq. 4.16) or 3 (ours)."),
    data: Path = typer.Option(..., "--data", help="Training data set (.npz)."),
    val: Path | None = typer.Option(None, "--val", help="Validation data set (.npz)."),
    out: Path = typer.Option(..., "--out", help="Output folder for the model."),
    epochs: int = typer.Option(500, "--epochs", help="Epochs (Table 4.5: 500)."),
    lr: float = typer.Option(1e-2, "--lr", help="Learning rate (Table 4.5: 1e-2)."),
    batch_size: int = typer.Option(0, "--batch-size", help="Samples a step; 0: the whole set."),
    max_samples: int = typer.Option(0, "--max-samples", help="Use the first N samples (0: all)."),
    literature: str = typer.Option("", "--literature", help="Terms, e.g. sx_liu,sy_liu,c1,c2."),
    init: str = typer.Option("random", "--init", help="random or literature."),
    init_from: Path | None = typer.Option(
        None, "--init-from", help="Start from this saved model (e.g. cost II from cost I)."
    ),
    signed_powers: bool = typer.Option(False, "--signed-powers", help="All powers trainable."),
    seed: int = typer.Option(0, "--seed"),
    quiet: bool = typer.Option(False, "--quiet", help="No per-epoch progress."),
) -> None:
    """Optimize the 252-parameter feature function F = A/B (eqs. 4.1-4.4) for one axis.

    Writes OUT/weights.npz, OUT/config.json, OUT/history.json and OUT/cost_curve.png
    (Figs. 4.4-4.5); the kept model is the one with the least validation cost.
    """
    import torch

    from momentvs.datasets.store import load_dataset
    from momentvs.learn.function.config import TrainConfig
    from momentvs.learn.function.evaluate import plot_cost_curves
    from momentvs.learn.function.io import save_model
    from momentvs.learn.function.train import prepare, train

    torch.set_num_threads(1)
    cfg = TrainConfig(
        axis=axis,
        cost=cost,
        epochs=epochs,
        learning_rate=lr,
        batch_size=batch_size or None,
        structure_literature=_literature(literature),
        signed_powers=signed_powers,
        init=init,
        init_from=str(init_from) if init_from else None,
        seed=seed,
    )
    cfg.check()
    n = max_samples or None
    tr = prepare(load_dataset(data), n)
    va = prepare(load_dataset(val), n) if val is not None else None
    every = max(1, epochs // 20)

    def progress(epoch, row):
        if not quiet and (epoch % every == 0 or epoch == 1 or epoch == epochs):
            typer.echo(
                f"epoch {epoch}/{epochs}: train {row['train_cost']:.6g}  "
                f"val {row['val_cost']:.6g}  mse {row['val_mse']:.4g}  "
                f"diff {row['val_difference_penalty']:.4g}  "
                f"corr {row['val_correlation_penalty']:.4g}  lr {row['lr']:.2g}",
                err=True,
            )

    res = train(tr, va, cfg, progress)
    save_model(
        out, res, extra={"data": str(data), "val": str(val) if val else None, "n_train": tr.n}
    )
    plot_cost_curves(
        res.history,
        Path(out) / "cost_curve.png",
        f"R_{axis} cost function {'I' * cost if cost < 3 else 'III'}",
    )
    typer.echo(
        f"wrote {out}: {res.model.n_parameters} parameters, best epoch {res.best_epoch} "
        f"(validation cost {res.best_val_cost:.6g}), {res.seconds:.1f} s"
    )


def _fmt(x) -> str:
    if x is None:
        return "n/a"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}" if abs(x) < 1e6 else f"{x:.3e}"


def evaluate_function_command(
    model_dir: Path = typer.Argument(..., help="Folder written by `train function`."),
    data: Path = typer.Option(..., "--data", help="Test data set (.npz)."),
    as_json: bool = typer.Option(False, "--json", help="Print the JSON object only."),
    figures: Path | None = typer.Option(
        None,
        "--figures",
        help="Also write the sweep (Figs. 4.6-4.7) and the constrained "
        "servo test (Figs. 4.8-4.11, from +10 and -10 deg) here (PNG + JSON).",
    ),
    max_samples: int = typer.Option(0, "--max-samples", help="Use the first N samples (0: all)."),
) -> None:
    """The cost table of a trained feature against Liu's (Tables 4.6, 4.7).

    --json prints {"n_parameters", "axis", "cost_function", "function": {"cost", "mse",
    "difference_penalty", "correlation_penalty", "mae"}, "liu": {same keys}}.
    """
    import torch

    from momentvs.datasets.store import load_dataset
    from momentvs.learn.function.evaluate import cost_table
    from momentvs.learn.function.io import load_model
    from momentvs.learn.function.train import prepare

    torch.set_num_threads(1)
    model, meta = load_model(model_dir)
    table = cost_table(model, meta, prepare(load_dataset(data), max_samples or None))
    if figures is not None:
        table["figures"] = write_figures(model, meta, figures)
    if as_json:
        keep = ("n_parameters", "axis", "cost_function", "function", "liu")
        typer.echo(json.dumps({k: table[k] for k in keep}))
        return
    typer.echo(
        f"{model_dir}: R_{table['axis']}, cost function {table['cost_function']}, "
        f"{table['n_parameters']} parameters, {table['n_samples']} test samples"
    )
    typer.echo(
        f"{'method':<14}"
        + "".join(f"{k:>22}" for k in ("cost", "mse", "difference", "correlation", "mae"))
    )
    for name, label in (("liu", "Liu"), ("function", "Optimization")):
        row = table[name]
        typer.echo(
            f"{label:<14}"
            + "".join(
                f"{_fmt(row[k]):>22}"
                for k in ("cost", "mse", "difference_penalty", "correlation_penalty", "mae")
            )
        )
    if "figures" in table:
        f = table["figures"]
        typer.echo(f"sweep: {f['sweep_monotonicity']}; servo: {f['servo_summary']}")


def write_figures(model, meta: dict, out) -> dict:
    """Sweep and constrained servo figures + JSON of a model into ``out``."""
    from momentvs.learn.function.evaluate import (
        constrained_servo,
        plot_servo,
        plot_sweep,
        sweep,
        sweep_monotonicity,
        write_json,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dof = int(meta["dof_index"])
    s = sweep(model, dof)
    mono = sweep_monotonicity(s["function"], s["offset_deg"])
    mono_liu = sweep_monotonicity(s["liu"], s["offset_deg"])
    plot_sweep({"function": s}, out / "sweep.png", f"R_{meta['axis']} sweep, 40 cm")
    runs = [constrained_servo(model, dof, deviation_deg=d) for d in (10.0, -10.0)]
    plot_servo(runs, out / "servo.png", f"R_{meta['axis']} constrained servo, +-10 deg")
    keys = ("converged", "final_error_deg", "min_abs_error_deg", "status")
    summary = {f"{r['deviation_deg']:+g}": {k: r[k] for k in keys} for r in runs}
    write_json(
        {"sweep": s, "monotonicity": mono, "liu_monotonicity": mono_liu, "servo": runs},
        out / "figures.json",
    )
    return {
        "sweep_monotonicity": mono,
        "liu_sweep_monotonicity": mono_liu,
        "servo_summary": summary,
        "dir": str(out),
    }
