"""A trained DNN pose model (thesis 5.3, Fig. 5.5) for inference: numpy only, no torch.

A saved model is a folder with two files, neither of which can run code when read:

* ``model.json``: the :class:`DNNConfig` (architecture, inputs, output representation), the
  z-score statistics of inputs and outputs (eq. 5.5), the camera and target it was trained
  for, provenance (data hashes, code revision) and metrics;
* ``weights.npz``: the layer weights as plain float32 arrays named like the torch
  ``state_dict`` (``shared.0.weight`` ...), read with ``np.load(allow_pickle=False)``.

The forward pass (:meth:`DNNModel.predict_inputs`) is a few float64 matrix products, so the
servo loop needs neither torch nor a GPU; :mod:`momentvs.learn.dnn.train` trains the same network in
torch and writes this format. Architecture (thesis 5.5.3): shared layers, then a translation
branch and a rotation branch (each ending in a linear layer), activation after every hidden
layer; with no branches a single linear head (the models of Tables 5.5-5.7).

Output representations: ``euler`` (the thesis': x, y, z mm, rx in [0, 360), ry, rz deg) and
``r6d`` (x, y, z mm and the first two columns of R, Gram-Schmidt-orthonormalized on output; a
continuous representation [Z19]). Either way :meth:`predict_inputs` returns the thesis' pose.

[Z19] Zhou, Barnes, Lu, Yang, Li, "On the continuity of rotation representations in neural
networks", CVPR 2019.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from momentvs.errors import InputError
from momentvs.learn.dnn.files import read_json
from momentvs.learn.dnn.inputs import INPUT_SETS, POSE_NAMES, input_matrix, input_vector

__all__ = [
    "ACTIVATIONS",
    "DEFAULT_MODEL_DIR",
    "FORMAT",
    "PRESETS",
    "DNNConfig",
    "DNNModel",
    "load_model",
    "rotation_from_6d",
    "pose_from_output",
]

FORMAT = "momentvs-dnn"
VERSION = 1
ACTIVATIONS = ("relu", "leaky_relu", "tanh", "sigmoid", "silu")
ROTATIONS = ("euler", "r6d")
LOSSES = ("mse", "l1")
DEFAULT_MODEL_DIR = Path(__file__).resolve().parents[2] / "data" / "models" / "dnn"


@dataclass(frozen=True)
class DNNConfig:
    """Architecture and training settings (defaults: the thesis' final model, 5.3-5.5).

    Attributes
    ----------
    inputs : input-set name of :data:`~.dnn_inputs.INPUT_SETS` (15 inputs: ``thesis15``)
    shared, trans, rot : hidden units of the shared layers and of the translation and
        rotation branches (Fig. 5.5: (80, 224), (112, 64, 80, 176), (128, 80)); empty
        branches give one linear head on the shared layers (Tables 5.5-5.7)
    activation : one of :data:`ACTIVATIONS` (Table 5.1: relu)
    rotation : ``euler`` (thesis) or ``r6d``
    loss : ``mse`` (on z-scored outputs) or ``l1``
    epochs, batch, lr, optimizer, weight_decay : Adam(W) settings (Table 5.1: 512, 1e-3, adam)
    schedule : ``constant`` (thesis) or ``cosine`` decay of the learning rate to 0
    seed : initialization and shuffling
    """

    inputs: str = "thesis15"
    shared: tuple[int, ...] = (80, 224)
    trans: tuple[int, ...] = (112, 64, 80, 176)
    rot: tuple[int, ...] = (128, 80)
    activation: str = "relu"
    rotation: str = "euler"
    loss: str = "mse"
    epochs: int = 1000
    batch: int = 512
    lr: float = 1e-3
    optimizer: str = "adam"
    weight_decay: float = 0.0
    schedule: str = "constant"
    seed: int = 0

    def __post_init__(self):
        for name in ("shared", "trans", "rot"):
            v = tuple(int(u) for u in getattr(self, name))
            object.__setattr__(self, name, v)
            if any(u < 1 for u in v):
                raise InputError(f"{name} layer sizes must be >= 1, got {v}")
        if not self.shared:
            raise InputError("the network needs at least one shared layer")
        if bool(self.trans) != bool(self.rot):
            raise InputError("give both branches (trans and rot) or neither")
        checks = (("inputs", INPUT_SETS), ("activation", ACTIVATIONS), ("rotation", ROTATIONS),
                  ("loss", LOSSES), ("optimizer", ("adam", "adamw")),
                  ("schedule", ("constant", "cosine")))  # fmt: skip
        for name, allowed in checks:
            if getattr(self, name) not in allowed:
                raise InputError(f"{name} must be one of {', '.join(allowed)}, got "
                                 f"{getattr(self, name)!r}")  # fmt: skip
        if self.epochs < 1 or self.batch < 1 or not self.lr > 0 or self.weight_decay < 0:
            raise InputError("need epochs >= 1, batch >= 1, lr > 0 and weight_decay >= 0")

    @property
    def input_names(self) -> tuple[str, ...]:
        return INPUT_SETS[self.inputs]

    @property
    def n_trans(self) -> int:
        return 3

    @property
    def n_rot(self) -> int:
        return 3 if self.rotation == "euler" else 6

    @property
    def n_outputs(self) -> int:
        return self.n_trans + self.n_rot

    def replace(self, **kw) -> DNNConfig:
        d = asdict(self)
        d.update(kw)
        return DNNConfig(**d)

    def layer_shapes(self) -> dict[str, tuple[int, int]]:
        """(out, in) of every linear layer by its state-dict prefix."""
        shapes, n = {}, len(self.input_names)
        for i, u in enumerate(self.shared):
            shapes[f"shared.{i}"], n = (u, n), u
        if not self.trans:
            shapes["trans.0"] = (self.n_outputs, n)
            return shapes
        for branch, units, n_out in (("trans", self.trans, 3), ("rot", self.rot, self.n_rot)):
            m = n
            for i, u in enumerate((*units, n_out)):
                shapes[f"{branch}.{i}"], m = (u, m), u
        return shapes

    @classmethod
    def from_dict(cls, d: dict) -> DNNConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise InputError(f"unknown DNN config field(s): {', '.join(sorted(unknown))}")
        return cls(**d)


#: Models of thesis 5.5: Tables 5.5 and 5.6 (10 inputs, one head), 5.7 (15 inputs), 5.8/5.9
#: (parallel branches; 200 and 1000 epochs), and ours (see ``momentvs train dnn --help``): the
#: extended inputs, a cosine schedule and SiLU units (figures/dnn_activation.py: on exact
#: moments, about 3 times lower error than ReLU's at the same epochs).
PRESETS: dict[str, DNNConfig] = {
    "table5.5": DNNConfig("moments10", (80, 224, 112), (), (), epochs=200),
    "table5.6": DNNConfig("moments10", (176, 160, 64), (), (), epochs=200),
    "table5.7": DNNConfig("thesis15", (80, 224, 112), (), (), epochs=200),
    "table5.8": DNNConfig(epochs=200),
    "thesis": DNNConfig(),
    "ours": DNNConfig("extended", activation="silu", schedule="cosine", epochs=120),
}


def _act(name: str, x: np.ndarray) -> np.ndarray:
    if name == "relu":
        return np.maximum(x, 0.0)
    if name == "leaky_relu":
        return np.where(x > 0, x, 0.01 * x)
    if name == "tanh":
        return np.tanh(x)
    if name == "silu":  # x * sigmoid(x) [Elfwing 2018], smooth: a smooth map fits closer
        return x * (0.5 * (1.0 + np.tanh(0.5 * x)))
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # sigmoid, overflow-free


def rotation_from_6d(r6: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) from two column vectors (..., 6) by Gram-Schmidt [Z19]."""
    a, b = r6[..., :3], r6[..., 3:6]
    c0 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(c0 * b, axis=-1, keepdims=True) * c0
    c1 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.stack([c0, c1, np.cross(c0, c1)], axis=-1)


def pose_from_output(y: np.ndarray, rotation: str) -> np.ndarray:
    """The thesis pose (..., 6) (mm, deg, rx in [0, 360)) from de-normalized outputs."""
    if rotation == "euler":
        out = np.array(y, dtype=float, copy=True)
    else:
        from momentvs.geometry import matrix_to_euler

        R = rotation_from_6d(y[..., 3:9])
        out = np.concatenate([y[..., :3], np.degrees(matrix_to_euler(R))], axis=-1)
    out[..., 3] = np.mod(out[..., 3], 360.0)
    return out


@dataclass(eq=False)
class DNNModel:
    """A trained model: config, z-score statistics, weights (float32 arrays), metadata."""

    config: DNNConfig
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray
    weights: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    path: str = "<memory>"
    refiner: object = None  # a :class:`~.dnn_refine.Refiner` (``refine.json``) or None

    def __post_init__(self):
        cfg = self.config
        k, o = len(cfg.input_names), cfg.n_outputs
        for name, arr, n in (("x_mean", self.x_mean, k), ("x_std", self.x_std, k),
                             ("y_mean", self.y_mean, o), ("y_std", self.y_std, o)):  # fmt: skip
            a = np.asarray(arr, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise InputError(f"{self.path}: normalization {name} must be {n} finite numbers "
                                 f"for inputs {cfg.inputs!r}, got shape {a.shape}")  # fmt: skip
            setattr(self, name, a)
        for prefix, (n_out, n_in) in cfg.layer_shapes().items():
            for suffix, shape in (("weight", (n_out, n_in)), ("bias", (n_out,))):
                w = self.weights.get(f"{prefix}.{suffix}")
                if w is None or w.shape != shape:
                    got = None if w is None else w.shape
                    raise InputError(f"{self.path}: weights {prefix}.{suffix} are {got}, the "
                                     f"config needs {shape}")  # fmt: skip
        extra = set(self.weights) - {f"{p}.{s}" for p in cfg.layer_shapes()
                                     for s in ("weight", "bias")}  # fmt: skip
        if extra:
            raise InputError(f"{self.path}: weights not in the config: {sorted(extra)}")
        self._layers = {p: (np.asarray(self.weights[f"{p}.weight"], float).T.copy(),
                            np.asarray(self.weights[f"{p}.bias"], float))
                        for p in cfg.layer_shapes()}  # fmt: skip
        self._inv_x_std = 1.0 / self.x_std
        by = {b: [v for k, v in self._layers.items() if k.startswith(b + ".")]
              for b in ("shared", "trans", "rot")}  # fmt: skip
        self._shared, self._trans, self._rot = by["shared"], by["trans"], by["rot"]

    # -- inference -------------------------------------------------------------------------

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.config.input_names

    def _run(self, layers, h: np.ndarray) -> np.ndarray:
        act = self.config.activation
        for W, b in layers[:-1]:
            h = _act(act, h @ W + b)
        W, b = layers[-1]
        return h @ W + b

    def forward_normalized(self, xn: np.ndarray) -> np.ndarray:
        """Network outputs (z-scored) of z-scored inputs (N, k) or (k,)."""
        h, act = xn, self.config.activation
        for W, b in self._shared:
            h = _act(act, h @ W + b)
        if not self._rot:
            return self._run(self._trans, h)
        return np.concatenate([self._run(self._trans, h), self._run(self._rot, h)], axis=-1)

    def predict_inputs(self, X) -> np.ndarray:
        """Poses (N, 6) (x, y, z mm, rx, ry, rz deg; rx in [0, 360)) of inputs (N, k)."""
        X = np.asarray(X, dtype=float)
        k = len(self.input_names)
        if X.ndim != 2 or X.shape[1] != k:
            raise InputError(
                f"model {self.path} takes {k} inputs ({self.config.inputs}: "
                f"{', '.join(self.input_names)}), got an array of shape {X.shape}"
            )
        y = self.forward_normalized((X - self.x_mean) * self._inv_x_std)
        return pose_from_output(y * self.y_std + self.y_mean, self.config.rotation)

    def predict(self, m, mu, refine: bool = False) -> np.ndarray:
        """Poses (N, 6) from raw and central moments (N, n, n) (normalized image coords);
        ``refine``: then refined with the exact moment model (:mod:`.dnn_refine`), where the
        model has a refinement."""
        pose = self.predict_inputs(input_matrix(m, mu, self.input_names))
        if refine and self.refiner is not None:
            pose = self.refiner.refine(pose, m, mu)
        return pose

    def predict_moments(self, moments, refine: bool = False) -> np.ndarray:
        """Pose (6,) of one view's :class:`~momentvs.moments.Moments` (the servo loop's);
        ``refine``: then refined (:meth:`~.dnn_refine.Refiner.refine_one`) where the model has
        a refinement."""
        try:
            x = input_vector(moments, self.input_names)
        except ZeroDivisionError:
            raise InputError("degenerate moments (zero area or invariant denominator)") from None
        y = self.forward_normalized((x - self.x_mean) * self._inv_x_std)
        pose = pose_from_output(y * self.y_std + self.y_mean, self.config.rotation)
        if refine and self.refiner is not None:
            from momentvs.learn.dnn.refine import FEATURES

            names = self.input_names
            if all(f in names for f in FEATURES):  # the refinement's features are inputs too
                f = x[[names.index(f) for f in FEATURES]]
                pose = self.refiner.refine_one(pose, moments, features=f)
            else:
                pose = self.refiner.refine_one(pose, moments)
        return pose

    # -- compatibility -----------------------------------------------------------------------

    def check_dataset(self, ds) -> None:
        """Refuse a data set of another camera or target than the model's (InputError)."""
        from momentvs.learn.dnn.files import camera_served

        want = self.meta.get("intrinsics")
        cam = (self.meta.get("setup") or {}).get("camera") or {"intrinsics": want}
        if want is not None and not camera_served(cam, ds["intrinsics"]):
            raise InputError(
                f"model {self.path} was trained for intrinsics {want} (camera "
                f"{self.meta.get('camera', '?')}); data set {ds.path} has "
                f"{[float(v) for v in ds['intrinsics']]}"
            )
        outline = self.meta.get("outline")
        if outline is not None:
            o = np.asarray(outline, float)
            d = np.asarray(ds["outline"], float)
            if o.shape != d.shape or not np.allclose(o, d, atol=1e-9):
                raise InputError(
                    f"model {self.path} was trained for target {self.meta.get('target', '?')!r}; "
                    f"data set {ds.path} has another target outline"
                )

    # -- files ---------------------------------------------------------------------------------

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "config": asdict(self.config),
            "inputs": list(self.input_names),
            "outputs": list(POSE_NAMES),
            "normalization": {
                k: [float(v) for v in getattr(self, k)]
                for k in ("x_mean", "x_std", "y_mean", "y_std")
            },  # fmt: skip
            **self.meta,
        }

    def save(self, folder) -> Path:
        """Write ``model.json`` and ``weights.npz`` into ``folder`` (created)."""
        import os

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / "weights.tmp.npz"
        np.savez(tmp, **{k: np.asarray(v, np.float32) for k, v in self.weights.items()})
        os.replace(tmp, folder / "weights.npz")
        tmpj = folder / "model.json.tmp"
        tmpj.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        os.replace(tmpj, folder / "model.json")
        return folder


_META_SKIP = ("format", "version", "config", "inputs", "outputs", "normalization")


def load_model(path=None) -> DNNModel:
    """Load a model folder (or its ``model.json``); default: the shipped model.

    Raises
    ------
    InputError
        For a missing or foreign file, a newer format version, a config whose inputs, layer
        sizes or normalization do not match the weights.
    """
    p = DEFAULT_MODEL_DIR if path is None else Path(path)
    folder = p.parent if p.name == "model.json" else p
    cfg_path, w_path = folder / "model.json", folder / "weights.npz"
    if not cfg_path.is_file() or not w_path.is_file():
        what = "the shipped model" if path is None else str(folder)
        raise InputError(f"{what}: no model here (needs model.json and weights.npz)")
    doc = read_json(cfg_path, FORMAT, VERSION, "model")
    cfg = DNNConfig.from_dict(dict(doc.get("config", {})))
    if list(doc.get("inputs", [])) != list(cfg.input_names):
        raise InputError(
            f"{cfg_path}: inputs {doc.get('inputs')} do not match input set {cfg.inputs!r} "
            f"({list(cfg.input_names)})"
        )
    try:
        with np.load(w_path, allow_pickle=False) as z:
            weights = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InputError(f"{w_path}: unreadable weights ({exc})") from None
    for k, w in weights.items():
        if w.dtype.kind != "f" or not np.all(np.isfinite(w)):
            raise InputError(f"{w_path}: weight {k!r} is not all finite numbers (a corrupt model)")
    norm = doc.get("normalization", {})
    try:
        stats = {k: np.asarray(norm[k], float) for k in ("x_mean", "x_std", "y_mean", "y_std")}
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{cfg_path}: missing or bad normalization") from None
    for k, v in stats.items():
        if not np.all(np.isfinite(v)) or (k.endswith("std") and not np.all(v > 0)):
            raise InputError(f"{cfg_path}: normalization {k!r} must be finite (std > 0)")
    meta = {k: v for k, v in doc.items() if k not in _META_SKIP}
    from momentvs.learn.dnn.refine import load_refiner

    return DNNModel(cfg, **stats, weights=weights, meta=meta, path=str(folder),
                    refiner=load_refiner(folder))  # fmt: skip
