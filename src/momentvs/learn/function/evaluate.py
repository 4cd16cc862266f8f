"""Evaluation of the function-based features as in thesis 4.4-4.5 (torch on demand).

* :func:`cost_table` -- Tables 4.6 / 4.7: cost, MSE, difference and correlation penalties and
  MAE of a trained feature and of Liu's feature of the same axis (eq. 2.50) on the same data;
* :func:`sweep` -- Figs. 4.6-4.7: the feature along rotations of the camera 40 cm above the
  centred target (165-195 deg about x, -15..15 deg about y, 0.5 deg steps), with monotonicity
  figures (sign changes of the slope, Spearman's rho, the range where it is monotonic);
* :func:`constrained_servo` -- Figs. 4.8-4.11: a 10 deg deviation about one axis, only that
  rotation commanded (``w = -g e / L_F,w``, other DOFs held), velocity and pose error per
  iteration;
* plots of the cost curves (Figs. 4.4-4.5), sweeps and servo runs.

Importing this module does not import torch; the functions do.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from momentvs.errors import InputError
from momentvs.learn.function.sweeps import sweep_inputs

__all__ = [
    "constrained_servo",
    "cost_table",
    "plot_cost_curves",
    "plot_servo",
    "plot_sweep",
    "sweep",
    "sweep_monotonicity",
]

KEYS = ("cost", "mse", "difference_penalty", "correlation_penalty", "mae")


#: Liu's set (eq. 2.50 with xg, yg, a, alpha), the comparison feature of each DOF.
LIU_SET = ("xg", "yg", "a", "sx_liu", "sy_liu", "alpha")


def _liu_name(dof: int) -> str:
    if 0 <= dof < 6:
        return LIU_SET[dof]
    raise InputError(f"no comparison feature for DOF index {dof}")


def cost_table(model, meta: dict, data) -> dict:
    """The evaluation JSON of ``momentvs evaluate function`` (Tables 4.6, 4.7).

    ``{"n_parameters", "axis", "cost_function", "function": {cost, mse, difference_penalty,
    correlation_penalty, mae}, "liu": {...}}``; ``cost`` is the model's cost function
    (I: eq. 4.14, II: eq. 4.16, III: ours) evaluated for both.
    """
    import torch

    from momentvs.features import compute_features
    from momentvs.learn.function.config import CostWeights
    from momentvs.learn.function.costs import cost_terms
    from momentvs.learn.function.io import train_config_from_meta
    from momentvs.learn.function.train import evaluate_terms

    cfg = train_config_from_meta(meta)
    dof = int(meta["dof_index"])
    w = cfg.weights if isinstance(cfg.weights, CostWeights) else CostWeights()
    ours = evaluate_terms(model.double(), data.to(torch.float64), dof, w)
    f = compute_features(data.moments, data.plane, (_liu_name(dof),))[_liu_name(dof)]
    liu = {
        k: float(v)
        for k, v in cost_terms(
            torch.from_numpy(np.ascontiguousarray(f.L)),
            torch.from_numpy(np.asarray(f.v)),
            data.pose[:, dof].double(),
            dof,
            w,
        ).items()
    }
    key = {1: "cost1", 2: "cost2", 3: "mse_full"}[cfg.cost]

    def pick(t):
        out = {k: t[k] for k in KEYS[1:]}
        out = {
            "cost": t[key] + (w.lambda2 * t["correlation_penalty"] if cfg.cost == 3 else 0.0),
            **out,
        }
        return {
            k: (v if math.isfinite(v) else (None if math.isnan(v) else v)) for k, v in out.items()
        }

    return {
        "n_parameters": int(meta["n_parameters"]),
        "axis": meta["axis"],
        "cost_function": int(cfg.cost),
        "n_samples": int(data.n),
        "function": pick(ours),
        "liu": pick(liu),
    }


def sweep(model, dof: int, z_mm: float = 400.0, step_deg: float = 0.5, target="pin") -> dict:
    """Feature values (and Liu's) along the sweep of Figs. 4.6-4.7; angles in deg."""
    from momentvs.features import compute_features

    d, mom, plane = sweep_inputs(dof, target, z_mm=z_mm, step_deg=step_deg)
    F, L = model.evaluate(mom, plane)
    liu = compute_features(mom, plane, (_liu_name(dof),))[_liu_name(dof)]
    base = 180.0 if dof == 3 else 0.0
    return {
        "angle_deg": (base + d).tolist(),
        "offset_deg": d.tolist(),
        "function": F.tolist(),
        "function_L": L.tolist(),
        "liu": np.asarray(liu.v).tolist(),
        "dof": dof,
        "z_mm": z_mm,
    }


def sweep_monotonicity(values, offsets) -> dict:
    """Monotonicity of a sweep: slope sign changes, Spearman rho, monotonic range about 0."""
    v = np.asarray(values, float)
    x = np.asarray(offsets, float)
    dv = np.diff(v)
    sg = np.sign(dv[np.abs(dv) > 1e-12 * max(1.0, np.abs(v).max())])
    changes = int(np.sum(sg[1:] != sg[:-1])) if sg.size > 1 else 0
    rv = np.argsort(np.argsort(v))
    rx = np.argsort(np.argsort(x))
    rho = float(np.corrcoef(rv, rx)[0, 1]) if np.std(rv) > 0 else 0.0
    c = int(np.argmin(np.abs(x)))  # widest interval around 0 where the slope keeps one sign
    s0 = np.sign(dv[min(c, dv.size - 1)])
    lo = c
    while lo > 0 and np.sign(dv[lo - 1]) == s0:
        lo -= 1
    hi = c
    while hi < dv.size and np.sign(dv[hi]) == s0:
        hi += 1
    return {
        "slope_sign_changes": changes,
        "spearman": rho,
        "monotonic": changes == 0,
        "monotonic_range_deg": [float(x[lo]), float(x[hi])],
        "slope_at_zero_per_rad": float(np.gradient(v, np.radians(x))[c]),
    }


def constrained_servo(
    model,
    dof: int,
    deviation_deg: float = 10.0,
    z_mm: float = 400.0,
    gain: float = 0.5,
    dt: float = 1.0 / 30.0,
    iterations: int = 600,
    target="pin",
    max_angular: float = 0.5,
) -> dict:
    """The constrained test of 4.5 (Figs. 4.8-4.11): one rotation, the other DOFs held.

    Desired: the camera ``z_mm`` above the centred target, parallel. Start: rotated by
    ``deviation_deg`` about the camera's x (dof 3) or y (dof 4) axis. Each iteration
    ``w = -gain (F - F*) / L_F[dof]`` (the 1-DOF IBVS law, eq. 2.7, with the current L),
    saturated to ``max_angular`` rad/s, integrated over ``dt``. Pose error = desired -
    current (deg) of that axis.
    """
    from momentvs.geometry import pose_from_thesis, pose_to_thesis, se3_exp
    from momentvs.sim.truth import camera_from_target, exact_moments

    if dof not in (3, 4):
        raise InputError("the constrained servo test is defined for R_x and R_y")
    desired = np.array([307.5, 0.0, z_mm, 180.0, 0.0, 0.0])
    Td = pose_from_thesis(*desired)

    def measure(T):
        view = exact_moments(camera_from_target(T), target)
        F, L = model.evaluate(view.moments, view.plane)
        return float(F), np.asarray(L, float)

    F_star, _ = measure(Td)
    start = desired.copy()
    start[dof] += deviation_deg
    T = pose_from_thesis(*start)
    vel, err, feat = [], [], []
    status = "ok"
    for _ in range(iterations):
        try:
            F, L = measure(T)
        except InputError as exc:  # the target left the view
            status = f"lost: {exc}"
            break
        e = F - F_star
        Lw = L[dof]
        w = 0.0 if abs(Lw) < 1e-12 else -gain * e / Lw
        w = float(np.clip(w, -max_angular, max_angular))
        screw = np.zeros(6)
        screw[dof] = w
        pose = pose_to_thesis(T)
        e_deg = (desired[dof] - pose[dof] + 180.0) % 360.0 - 180.0
        vel.append(screw.tolist())
        err.append(float(e_deg))
        feat.append(F)
        T = T @ se3_exp(screw * dt)
    err_a = np.abs(np.asarray(err))
    return {
        "dof": dof,
        "deviation_deg": deviation_deg,
        "gain": gain,
        "dt": dt,
        "velocity": vel,
        "pose_error_deg": err,
        "feature": feat,
        "status": status,
        "final_error_deg": err[-1] if err else None,
        "converged": bool(err and err_a[-1] < 0.5 and err_a[-30:].max() < 0.5),
        "min_abs_error_deg": float(err_a.min()) if err else None,
    }


# ---------------------------------------------------------------------------------------------
# Plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_cost_curves(history: dict, path, title: str = "") -> Path:
    """Training and validation cost per epoch (Figs. 4.4-4.5), log scale."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    ep = history["epoch"]
    for key, label in (("train_cost", "training"), ("val_cost", "validation")):
        y = np.asarray(history[key], float)
        y[~np.isfinite(y)] = np.nan
        ax.plot(ep, y, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("cost")
    ax.set_title(title or "Cost over epoch")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_sweep(sweeps: dict[str, dict], path, title: str = "") -> Path:
    """Feature value against angle (Figs. 4.6-4.7), one curve a model, plus Liu's (right)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    liu = None
    for label, s in sweeps.items():
        ax.plot(s["angle_deg"], s["function"], label=label)
        liu = s
    ax.set_xlabel("R_x (deg)" if liu and liu["dof"] == 3 else "R_y (deg)")
    ax.set_ylabel("function value")
    if liu is not None:
        ax2 = ax.twinx()
        ax2.plot(liu["angle_deg"], liu["liu"], "k--", lw=1, label="Liu (right axis)")
        ax2.set_ylabel("Liu feature")
        ax2.legend(loc="lower right")
    ax.legend(loc="upper left")
    ax.set_title(title or "Feature vs angle")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_servo(runs: dict | list[dict], path, title: str = "") -> Path:
    """Velocity and pose error over iterations (Figs. 4.8-4.11); one run or several.

    With several runs (e.g. +10 and -10 deg starts) only the commanded rotation is drawn.
    """
    plt = _plt()
    runs = [runs] if isinstance(runs, dict) else list(runs)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    names = ("vx", "vy", "vz", "wx", "wy", "wz")
    for run in runs:
        v = np.asarray(run["velocity"])
        it = np.arange(len(v))
        tag = f" (start {run['deviation_deg']:+g} deg)" if len(runs) > 1 else ""
        for k in range(6) if len(runs) == 1 else (run["dof"],):
            if len(v):
                a.plot(it, v[:, k], label=names[k] + tag)
        b.plot(it, run["pose_error_deg"], label=tag.strip() or None)
    a.set_xlabel("iteration")
    a.set_ylabel("velocity (m/s, rad/s)")
    a.legend(fontsize=7)
    a.set_title("velocity")
    if len(runs) > 1:
        b.legend(fontsize=7)
    b.set_xlabel("iteration")
    b.set_ylabel(("R_x" if runs[0]["dof"] == 3 else "R_y") + " error (deg)")
    b.axhline(0, color="k", lw=0.5)
    b.set_title("pose error")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_json(obj, path) -> Path:
    """JSON with non-finite numbers as strings."""

    def fix(x):
        if isinstance(x, float) and not math.isfinite(x):
            return str(x)
        if isinstance(x, dict):
            return {k: fix(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [fix(v) for v in x]
        return x

    Path(path).write_text(json.dumps(fix(obj), indent=1) + "\n")
    return Path(path)
