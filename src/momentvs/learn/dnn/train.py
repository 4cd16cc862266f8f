"""Training the DNN pose features in torch (thesis 5.2-5.5, the algorithm of 5.4).

``import momentvs.learn.dnn.train`` imports torch; nothing else in momentvs does (inference is in
:mod:`.dnn_model`, numpy only).

Algorithm (5.4): (1) inputs of :mod:`.dnn_inputs` from the valid samples, targets the pose with
rx in [0, 360); z-score of inputs and targets on the training set (eq. 5.5), stored with the
model; (2) initialization from ``seed``; (3) the settings of :class:`~.dnn_model.DNNConfig`;
(4) mini-batch Adam(W) on the MSE (or L1) of the z-scored outputs; (5) the model of the lowest
validation loss is kept.

Files written to ``out``: ``model.json`` + ``weights.npz`` (the best model, see
:mod:`.dnn_model`), ``history.json`` and ``loss.png`` (Figs. 5.7b-5.11), ``checkpoint.pt`` (the
last epoch: weights, optimizer state, history, best weights), written atomically after every
epoch and read back with ``torch.load(weights_only=True)``, so an interrupted run resumes
(``resume=True``) exactly where it stopped. Shuffling uses a generator seeded by
``(seed, epoch)``, so a run is deterministic under its seed (on one machine and thread count)
whether or not it was interrupted.

Fine-tuning (``init``, CLI ``--init MODEL``): training starts from a saved model of the same
network and inputs and keeps its normalization; the starting model's validation loss is the
first candidate for the best, and its path, weight hash, provenance and metrics are stored
under ``provenance.init_model``. The shipped model is the ``ours`` run fine-tuned on
realistic-profile data only (``docs/dnn_results.md``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from momentvs import __version__
from momentvs.errors import InputError
from momentvs.learn.dnn.files import dataset_setup
from momentvs.learn.dnn.inputs import POSE_NAMES, TABLE_5_4_RANGES, input_matrix, valid_rows
from momentvs.learn.dnn.model import DNNConfig, DNNModel, pose_from_output

__all__ = [
    "EpochReport",
    "PoseNet",
    "TrainResult",
    "build_net",
    "check_init",
    "file_sha256",
    "prepare",
    "targets",
    "to_torch",
    "train",
    "train_files",
    "weights_sha256",
]

_ACT = {"relu": nn.ReLU, "leaky_relu": lambda: nn.LeakyReLU(0.01), "tanh": nn.Tanh,
        "sigmoid": nn.Sigmoid, "silu": nn.SiLU}  # fmt: skip


class PoseNet(nn.Module):
    """Shared layers, then translation and rotation branches (Fig. 5.5), or one head."""

    def __init__(self, cfg: DNNConfig):
        super().__init__()
        shapes = cfg.layer_shapes()
        self.cfg = cfg
        self.act = _ACT[cfg.activation]()

        def layers(prefix):
            return nn.ModuleList(
                nn.Linear(n_in, n_out)
                for (n_out, n_in) in (v for k, v in shapes.items() if k.startswith(prefix + "."))
            )

        self.shared = layers("shared")
        self.trans = layers("trans")
        self.rot = layers("rot")

    def _run(self, mods, h):
        for layer in mods[:-1]:
            h = self.act(layer(h))
        return mods[-1](h)

    def forward(self, x):
        for layer in self.shared:
            x = self.act(layer(x))
        if len(self.rot) == 0:
            return self._run(self.trans, x)
        return torch.cat([self._run(self.trans, x), self._run(self.rot, x)], dim=-1)


def build_net(cfg: DNNConfig, seed: int | None = None) -> PoseNet:
    """A freshly initialized :class:`PoseNet` (torch's default init under ``seed``)."""
    if seed is not None:
        torch.manual_seed(seed)
    return PoseNet(cfg)


def to_torch(model: DNNModel) -> PoseNet:
    """The torch network of a loaded model (for evaluation or fine-tuning)."""
    net = PoseNet(model.config)
    net.load_state_dict({k: torch.from_numpy(np.asarray(v, np.float32).copy())
                         for k, v in model.weights.items()})  # fmt: skip
    return net.eval()


def targets(ds, rotation: str = "euler") -> np.ndarray:
    """Training targets (N, 6 or 9): the pose (mm, deg, rx in [0, 360)) or (mm, R[:, :2])."""
    pose = np.asarray(ds["pose"], float)
    if rotation == "euler":
        return pose.copy()
    R = np.asarray(ds["camera_pose"], float)[:, :3, :3]
    return np.concatenate([pose[:, :3], R[:, :, 0], R[:, :, 1]], axis=1)


@dataclass
class Prepared:
    """z-scored float32 inputs and targets of the usable samples, and the raw poses."""

    X: np.ndarray
    Y: np.ndarray
    pose: np.ndarray
    n_dropped: int


def check_init(init: DNNModel, cfg: DNNConfig) -> None:
    """Refuse an ``init`` model whose network or inputs differ from ``cfg`` (InputError)."""
    a, b = init.config, cfg
    same = (a.layer_shapes() == b.layer_shapes() and a.inputs == b.inputs
            and a.rotation == b.rotation and a.activation == b.activation)  # fmt: skip
    if not same:
        raise InputError(
            f"cannot start from {init.path}: its network (inputs {a.inputs}, shared {a.shared}, "
            f"trans {a.trans}, rot {a.rot}, {a.activation}, {a.rotation}) differs from the "
            f"config's (inputs {b.inputs}, shared {b.shared}, trans {b.trans}, rot {b.rot}, "
            f"{b.activation}, {b.rotation})"
        )


def prepare(ds, cfg: DNNConfig, stats=None) -> tuple[Prepared, tuple]:
    """Inputs/targets of a data set; ``stats`` (x_mean, x_std, y_mean, y_std) or computed."""
    X = input_matrix(ds["m"], ds["mu"], cfg.input_names)
    ok = valid_rows(ds, X)
    if ok.sum() < 2:
        raise InputError(f"{ds.path}: fewer than 2 valid samples")
    X, Y, pose = X[ok], targets(ds, cfg.rotation)[ok], np.asarray(ds["pose"], float)[ok]
    if stats is None:
        x_std, y_std = X.std(0), Y.std(0)
        x_std[x_std == 0], y_std[y_std == 0] = 1.0, 1.0
        stats = (X.mean(0), x_std, Y.mean(0), y_std)
    xm, xs, ym, ys = stats
    p = Prepared(((X - xm) / xs).astype(np.float32), ((Y - ym) / ys).astype(np.float32), pose,
                 int((~ok).sum()))  # fmt: skip
    return p, stats


def _loss_fn(name: str):
    return nn.MSELoss() if name == "mse" else nn.L1Loss()


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def weights_sha256(weights: dict) -> str:
    """SHA-256 of a model's weights (names, shapes and float32 bytes, in name order)."""
    h = hashlib.sha256()
    for k in sorted(weights):
        a = np.ascontiguousarray(weights[k], np.float32)
        h.update(f"{k}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def code_revision() -> str | None:
    """``git rev-parse HEAD`` of the source tree (with ``+dirty``), or None."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("+dirty" if dirty.strip() else "")


def _mae(pred_pose: np.ndarray, pose: np.ndarray) -> np.ndarray:
    err = pred_pose - pose
    err[:, 3:] = (err[:, 3:] + 180.0) % 360.0 - 180.0
    return np.abs(err).mean(0)


@dataclass(frozen=True)
class EpochReport:
    """One finished epoch (for progress display)."""

    epoch: int
    epochs: int
    train_loss: float
    val_loss: float
    best: bool
    seconds: float
    lr: float


@dataclass
class TrainResult:
    model: DNNModel
    history: dict
    out: Path | None
    epochs_run: int


def _predict_norm(net: PoseNet, X: torch.Tensor, batch: int = 8192) -> torch.Tensor:
    with torch.inference_mode():
        return torch.cat([net(X[i : i + batch]) for i in range(0, len(X), batch)])


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def plot_history(history: dict, path, title: str = "Loss over epoch") -> Path:
    """Train and validation loss per epoch (Figs. 5.7b-5.11), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    e = np.arange(1, len(history["train"]) + 1)
    ax.plot(e, history["train"], label="train")
    ax.plot(e, history["val"], label="validation")
    if history.get("best_epoch"):
        ax.axvline(history["best_epoch"], color="grey", ls=":", label="best")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (z-scored outputs)")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def train(
    train_ds,
    val_ds,
    cfg: DNNConfig,
    out=None,
    *,
    resume: bool = False,
    threads: int | None = None,
    progress: Callable[[EpochReport], None] | None = None,
    provenance: dict | None = None,
    stop_after_epochs: int | None = None,
    init: DNNModel | None = None,
    time_limit_s: float | None = None,
) -> TrainResult:
    """Train a model (algorithm of 5.4) and, with ``out``, write it (module docstring).

    ``stop_after_epochs`` ends the run (like an interruption, checkpoint kept) after that many
    new epochs; ``threads`` sets torch's CPU threads (default: at most 2). ``init`` (a model of
    the same network and inputs) fine-tunes: training starts from its weights and keeps its
    normalization, and its path and weight hash go into the provenance. ``time_limit_s`` ends
    the run (the best model so far kept, ``metrics.stopped_early``) once this run's epochs have
    taken that long: a time budget that holds on a machine busier than planned.
    """
    torch.set_num_threads(int(threads or min(2, os.cpu_count() or 1)))
    out = None if out is None else Path(out)
    ckpt_path = None if out is None else out / "checkpoint.pt"
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if ckpt_path.exists() and not resume:
            raise InputError(f"{out} holds a training run; pass --resume or choose another --out")
    init_stats = None
    if init is not None:
        check_init(init, cfg)
        init_stats = (init.x_mean, init.x_std, init.y_mean, init.y_std)
    tr, stats = prepare(train_ds, cfg, init_stats)
    va, _ = prepare(val_ds, cfg, stats)
    Xt, Yt = torch.from_numpy(tr.X), torch.from_numpy(tr.Y)
    Xv, Yv = torch.from_numpy(va.X), torch.from_numpy(va.Y)
    net = build_net(cfg, cfg.seed)
    init_prov = None
    if init is not None:
        net.load_state_dict({k: torch.from_numpy(np.asarray(v, np.float32).copy())
                             for k, v in init.weights.items()})  # fmt: skip
        init_prov = {"path": init.path, "weights_sha256": weights_sha256(init.weights)}
    opt_cls = torch.optim.Adam if cfg.optimizer == "adam" else torch.optim.AdamW
    kw = {"weight_decay": cfg.weight_decay} if cfg.optimizer == "adamw" or cfg.weight_decay else {}
    opt = opt_cls(net.parameters(), lr=cfg.lr, **kw)
    loss_fn = _loss_fn(cfg.loss)
    history = {"train": [], "val": [], "lr": [], "best_epoch": 0, "best_val": math.inf}
    best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
    start = 0
    if init_prov is not None:  # the starting point is the first candidate for "best"
        net.eval()
        history["best_val"] = float(loss_fn(_predict_norm(net, Xv), Yv))
        history["init_val"] = history["best_val"]
    cfg_d = asdict(cfg)
    if init_prov is not None:
        cfg_d["init_weights_sha256"] = init_prov["weights_sha256"]
    cfg_json = json.dumps(cfg_d, sort_keys=True)
    if resume and ckpt_path is not None and ckpt_path.exists():
        try:
            ck = torch.load(ckpt_path, weights_only=True)
        except Exception as exc:
            raise InputError(f"{ckpt_path}: unreadable checkpoint ({exc})") from None
        if ck.get("config") != cfg_json:
            raise InputError(f"cannot resume {ckpt_path}: it was trained with other settings "
                             f"({ck.get('config')})")  # fmt: skip
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        best_state, history, start = ck["best_model"], ck["history"], int(ck["epoch"])
    n = len(Xt)
    new = 0
    stopped_early = False
    t_start = time.perf_counter()
    for epoch in range(start, cfg.epochs):
        t0 = time.perf_counter()
        lr = cfg.lr
        if cfg.schedule == "cosine":
            lr = cfg.lr * 0.5 * (1.0 + math.cos(math.pi * epoch / cfg.epochs))
        for g in opt.param_groups:
            g["lr"] = lr
        gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + epoch)
        perm = torch.randperm(n, generator=gen)
        net.train()
        total = 0.0
        for i in range(0, n, cfg.batch):
            idx = perm[i : i + cfg.batch]
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(net(Xt[idx]), Yt[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        net.eval()
        val = float(loss_fn(_predict_norm(net, Xv), Yv))
        history["train"].append(total / n)
        history["val"].append(val)
        history["lr"].append(lr)
        best = val < history["best_val"]
        if best:
            history["best_val"], history["best_epoch"] = val, epoch + 1
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        if ckpt_path is not None:
            _atomic_save({"model": net.state_dict(), "optimizer": opt.state_dict(),
                          "best_model": best_state, "history": history, "epoch": epoch + 1,
                          "config": cfg_json}, ckpt_path)  # fmt: skip
        if progress is not None:
            progress(EpochReport(epoch + 1, cfg.epochs, total / n, val, best,
                                 time.perf_counter() - t0, lr))  # fmt: skip
        new += 1
        if stop_after_epochs is not None and new >= stop_after_epochs and epoch + 1 < cfg.epochs:
            break
        if time_limit_s is not None and time.perf_counter() - t_start > time_limit_s:
            stopped_early = epoch + 1 < cfg.epochs
            break
    epochs_run = len(history["train"])
    init_meta = {}
    if init_prov is not None:  # the starting model's own provenance and metrics
        init_meta["init_model"] = {**init_prov, "provenance": init.meta.get("provenance"),
                                   "metrics": init.meta.get("metrics")}  # fmt: skip
    # the best model, as numpy arrays, and its validation metrics in mm / deg
    weights = {k: v.numpy().astype(np.float32) for k, v in best_state.items()}
    meta = {
        "camera": train_ds.meta.get("camera", ""),
        "target": train_ds.meta.get("target_name", ""),
        "intrinsics": [float(v) for v in train_ds["intrinsics"]],
        "outline": np.asarray(train_ds["outline"], float).tolist(),
        "setup": dataset_setup(train_ds),  # what servo/evaluate check the model against
        "provenance": {
            "momentvs_version": __version__,
            "torch_version": torch.__version__,
            "code_revision": code_revision(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "n_train": int(len(Xt)),
            "n_val": int(len(Xv)),
            **init_meta,
            **(provenance or {}),
        },
    }
    model = DNNModel(cfg, *stats, weights=weights, meta=meta,
                     path=str(out) if out else "<memory>")  # fmt: skip
    y = model.forward_normalized(va.X.astype(float)) * model.y_std + model.y_mean
    mae = _mae(pose_from_output(y, cfg.rotation), va.pose)
    model.meta["metrics"] = {
        "best_epoch": int(history["best_epoch"]),
        "best_val_loss": float(history["best_val"]),
        "epochs_run": epochs_run,
        "train_seconds_this_run": round(time.perf_counter() - t_start, 2),
        "stopped_early": bool(stopped_early),
        "val_mae": dict(zip(POSE_NAMES, (float(v) for v in mae), strict=True)),
        "val_average_scaled_mae": float(np.mean(mae / np.asarray(TABLE_5_4_RANGES))),
    }
    if out is not None:
        model.save(out)
        (out / "history.json").write_text(json.dumps(history) + "\n")
        plot_history(history, out / "loss.png")
    return TrainResult(model, history, out, epochs_run)


def train_files(train_path, val_path, cfg: DNNConfig, out, **kw) -> TrainResult:
    """:func:`train` on two data-set files, with their SHA-256 in the provenance.

    ``init`` may be a model folder (loaded) or a :class:`DNNModel`; it must fit the data's
    camera and target.
    """
    from momentvs.datasets.store import load_dataset

    tr, va = load_dataset(train_path), load_dataset(val_path)
    for a, b in ((tr, va),):
        if not np.allclose(a["intrinsics"], b["intrinsics"]):
            raise InputError(f"{train_path} and {val_path} come from different cameras")
    prov = {
        "train_data": {"path": str(train_path), "sha256": file_sha256(train_path), "n": tr.n},
        "val_data": {"path": str(val_path), "sha256": file_sha256(val_path), "n": va.n},
    }
    init = kw.get("init")
    if init is not None and isinstance(init, (str, os.PathLike)):
        from momentvs.learn.dnn.model import load_model

        kw["init"] = load_model(init)
    if kw.get("init") is not None:
        kw["init"].check_dataset(tr)
    return train(tr, va, cfg, out, provenance=prov, **kw)
