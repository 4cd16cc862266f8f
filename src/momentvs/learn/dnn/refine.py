"""Model-based refinement of the DNN's pose (beyond the thesis): the network's estimate fused
with the exact moment model of the known target.

The network maps moments to a pose in one pass; its error is mostly systematic (a fit error
that averaging frames does not remove), while the moments themselves determine the pose far
better. The refinement is the maximum a posteriori pose of the measured features ``f`` (m00,
xg, yg and the 18 scale-normalized ``eta_pq``, 2 <= p + q <= 5, of :mod:`.dnn_inputs`) under

* the measurement model ``f = F(p) + b + e``: ``F`` the features of the outline's exact
  (Green's theorem) moments seen from pose ``p`` (:func:`~.exact_kernel.exact_fields`), ``b``
  and ``cov(e) = C`` the mean and covariance of rendered-minus-exact features, and
* the prior ``p ~ N(p_dnn, S)``: ``S`` the covariance of the network's error,

both measured on realistic data the network was not trained on (:func:`fit_refiner`). Each
Gauss-Newton step (Jacobian by forward differences) solves

    (J^T C^-1 J + S^-1) dp = J^T C^-1 (f - b - F(p)) - S^-1 (p - p_dnn).

The statistics live in ``refine.json`` next to the model's ``model.json`` (plain JSON).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from momentvs.camera import camera_preset
from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.learn.dnn.inputs import INPUT_SETS, input_matrix, input_vector

__all__ = ["FEATURES", "REFINE_FILE", "Refiner", "fit_refiner", "load_refiner"]

FORMAT = "momentvs-dnn-refine"
VERSION = 1
REFINE_FILE = "refine.json"
#: The measured features: m00, centroid, the scale-normalized central moments of order 2-5.
FEATURES = ("m00", "xg", "yg") + tuple(n for n in INPUT_SETS["extended"] if n.startswith("eta"))
_PQ = np.array([(int(n[3]), int(n[4])) for n in FEATURES[3:]], dtype=np.int64)  # eta's p, q
#: Forward-difference steps of the Jacobian (mm, deg).
STEPS = (0.01, 0.01, 0.01, 0.001, 0.001, 0.001)
_ARRAYS = {"bias": (len(FEATURES),), "weight": (len(FEATURES), len(FEATURES)), "prior": (6, 6),
           "target_pose": (4, 4)}  # fmt: skip


@dataclass(eq=False)
class Refiner:
    """Statistics of the refinement (module docstring) and the scene they describe.

    ``weight`` is ``W`` with ``W^T W = C^-1``; ``prior`` is ``S^-1``; ``camera`` and ``target``
    name the camera preset and target of the exact model, ``target_pose`` the target in the
    base frame; ``outline`` (V, 2) and ``intrinsics`` (fx, fy, cx, cy, width, height), when
    given, are the exact model's own (any marker and camera, not only the shipped ones).
    """

    bias: np.ndarray
    weight: np.ndarray
    prior: np.ndarray
    camera: str
    target: str
    target_pose: np.ndarray
    iterations: int = 2
    meta: dict = field(default_factory=dict)
    outline: np.ndarray | None = None
    intrinsics: tuple | None = None

    def __post_init__(self):
        for name, shape in _ARRAYS.items():
            a = np.ascontiguousarray(getattr(self, name), dtype=float)  # layout-free results
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise InputError(f"refinement {name} must be finite with shape {shape}, got "
                                 f"{a.shape}")  # fmt: skip
            setattr(self, name, a)
        if int(self.iterations) < 1:
            raise InputError(f"refinement iterations must be >= 1, got {self.iterations}")
        from momentvs.datasets.sampler import PoseSampler

        target, camera = self.target, None
        if self.outline is not None:
            from momentvs.sim.targets import Target

            self.outline = np.asarray(self.outline, dtype=float)
            if self.outline.ndim != 2 or self.outline.shape[1] != 2 or len(self.outline) < 3:
                raise InputError(f"refinement outline must have shape (V >= 3, 2), got "
                                 f"{self.outline.shape}")  # fmt: skip
            (x0, y0), (x1, y1) = self.outline.min(0) - 0.01, self.outline.max(0) + 0.01
            plate = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])  # unused here
            target = Target(str(self.target), self.outline, (0, 0, 0), plate, (255, 255, 255),
                            (0, 0, 0), (0, 0, 0))  # fmt: skip
        if self.intrinsics is not None:
            from momentvs.camera import Intrinsics

            try:
                fx, fy, cx, cy, w, h = (float(v) for v in self.intrinsics)
            except (TypeError, ValueError):
                raise InputError("refinement intrinsics must be fx, fy, cx, cy, width, "
                                 "height") from None  # fmt: skip
            self.intrinsics = (fx, fy, cx, cy, int(w), int(h))
            camera = Intrinsics(fx, fy, cx, cy, int(w), int(h))
        else:
            camera = camera_preset(self.camera)
        self._view = PoseSampler(target, camera, self.target_pose)
        self._outline = np.ascontiguousarray(self._view.target.outline, dtype=float)

    def exact_features(self, poses: np.ndarray) -> np.ndarray:
        """Features (N, 21) of the exact moments seen from poses (N, 6) (mm, deg)."""
        from momentvs.datasets.exact_kernel import exact_fields

        T = pose_from_thesis(*np.asarray(poses, float).T)
        f = exact_fields(self._view, T, 0.0)
        return input_matrix(f["m"], f["mu"], FEATURES)

    def refine(self, p_dnn, m, mu) -> np.ndarray:
        """Refined poses (N, 6) (mm, deg, rx in [0, 360)) of the network's ``p_dnn`` (N, 6)
        and the measured moments ``m``, ``mu`` (N, n, n)."""
        p0 = np.asarray(p_dnn, dtype=float)
        if p0.ndim != 2 or p0.shape[1] != 6:
            raise InputError(f"poses to refine must have shape (N, 6), got {p0.shape}")
        f = input_matrix(m, mu, FEATURES)
        if len(f) != len(p0):
            raise InputError(f"{len(p0)} poses but {len(f)} sets of moments to refine them")
        return self.refine_features(p0, f)

    def refine_features(self, p_dnn, f) -> np.ndarray:
        """:meth:`refine` from the measured :data:`FEATURES` ``f`` (N, 21) instead of the
        moments."""
        p0 = np.asarray(p_dnn, dtype=float)
        f = np.asarray(f, dtype=float)
        if p0.ndim != 2 or p0.shape[1] != 6 or f.shape != (len(p0), len(FEATURES)):
            raise InputError(f"need poses (N, 6) and features (N, {len(FEATURES)}), got "
                             f"{p0.shape} and {f.shape}")  # fmt: skip
        n, W, P = len(p0), self.weight, self.prior
        steps = np.asarray(STEPS)
        p = p0.copy()
        for _ in range(int(self.iterations)):
            probe = np.concatenate([p] + [p + steps[k] * np.eye(6)[k] for k in range(6)])
            F = self.exact_features(probe).reshape(7, n, -1) + self.bias
            r = (f - F[0]) @ W.T
            J = np.einsum("gf,knf->ngk", W, (F[1:] - F[0]) / steps[:, None, None])
            H = np.einsum("nfi,nfj->nij", J, J) + P
            g = np.einsum("nfi,nf->ni", J, r) - (p - p0) @ P
            p = p + np.linalg.solve(H, g[..., None])[..., 0]
        p[:, 3] = np.mod(p[:, 3], 360.0)
        return p

    def refine_one(self, p_dnn, moments, features=None) -> np.ndarray:
        """The refined pose (6,) of one view: the network's ``p_dnn`` (6,) and the view's
        :class:`~momentvs.moments.Moments`, in one compiled call (:mod:`.refine_kernel`; equal
        to :meth:`refine` to rounding, about 25 times faster for a single view); ``features``:
        the view's :data:`FEATURES` when the caller has them (the network's inputs hold them)."""
        from momentvs.learn.dnn.refine_kernel import refine_one

        p0 = np.asarray(p_dnn, dtype=float)
        if p0.shape != (6,):
            raise InputError(f"the pose to refine must have shape (6,), got {p0.shape}")
        f = input_vector(moments, FEATURES) if features is None else np.asarray(features, float)
        args = (self.bias, self.weight, self.prior, self._outline, self.target_pose, _PQ)
        return refine_one(p0, f, *args, np.asarray(STEPS), int(self.iterations))

    def to_json(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "features": list(FEATURES),
                "steps": list(STEPS), "iterations": int(self.iterations), "camera": self.camera,
                "target": self.target, "target_pose": self.target_pose.tolist(),
                "bias": self.bias.tolist(), "weight": self.weight.tolist(),
                "prior": self.prior.tolist(), **self.meta, **self._own()}  # fmt: skip

    def _own(self) -> dict:
        """The exact model's own outline and intrinsics, where given."""
        own = {} if self.outline is None else {"outline": self.outline.tolist()}
        if self.intrinsics is not None:
            own["intrinsics"] = list(self.intrinsics)
        return own

    def save(self, folder) -> Path:
        """Write ``refine.json`` into the model folder ``folder`` (atomically)."""
        path = Path(folder) / REFINE_FILE
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        os.replace(tmp, path)
        return path


def load_refiner(folder) -> Refiner | None:
    """The refinement stored in a model folder, or None when it has none."""
    path = Path(folder) / REFINE_FILE
    if not path.is_file():
        return None
    from momentvs.learn.dnn.files import read_json

    doc = read_json(path, FORMAT, VERSION, "refinement")
    if doc.get("features") != list(FEATURES) or doc.get("steps") != list(STEPS):
        raise InputError(f"{path}: features or steps differ from this version's {FEATURES}")
    try:
        known = ("bias", "weight", "prior", "camera", "target", "target_pose", "iterations")
        own = ("outline", "intrinsics")
        skip = known + own + ("format", "version", "features", "steps")
        meta = {k: v for k, v in doc.items() if k not in skip}
        return Refiner(**{k: doc[k] for k in known}, meta=meta,
                       **{k: doc[k] for k in own if k in doc})  # fmt: skip
    except KeyError as exc:
        raise InputError(f"{path}: missing field {exc}") from None
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def fit_refiner(model, ds, n: int = 30000, iterations: int = 2, seed: int = 0) -> Refiner:
    """The refinement statistics of ``model`` from the data set ``ds`` (rendered, realistic,
    and not used to train the model): bias and covariance of its features against those of
    the exact moments of its poses, and the covariance of the network's error; up to ``n``
    valid samples drawn with ``seed``."""
    from momentvs.learn.dnn.evaluate import _wrapped_error

    model.check_dataset(ds)
    if ds.meta.get("source") == "exact":
        raise InputError(f"{ds.path}: exact moments have no measurement error to learn; give "
                         "rendered (realistic-profile) data")  # fmt: skip
    ok = np.flatnonzero(np.asarray(ds["valid"], bool))
    if len(ok) < 200:
        raise InputError(f"{ds.path}: {len(ok)} valid samples; the statistics need >= 200")
    rows = np.sort(np.random.default_rng(seed).permutation(ok)[:n])
    Tt = ds.target_poses()[rows]
    if not np.allclose(Tt, Tt[0]):
        raise InputError(f"{ds.path}: the target moves between samples; need one target pose")
    camera = str(model.meta.get("camera", ds.meta.get("camera", "")))
    target = str(model.meta.get("target", ds.meta.get("target_name", "")))
    size = ds.arrays.get("image_size") if hasattr(ds, "arrays") else None
    own = {"outline": np.asarray(ds["outline"], float)}
    if size is not None:
        own["intrinsics"] = (*(float(v) for v in ds["intrinsics"]), int(size[0]), int(size[1]))
    draft = Refiner(np.zeros(len(FEATURES)), np.eye(len(FEATURES)), np.eye(6), camera, target,
                    Tt[0], iterations, outline=own["outline"],
                    intrinsics=own.get("intrinsics"))  # fmt: skip
    m, mu, pose = ds["m"][rows], ds["mu"][rows], np.asarray(ds["pose"], float)[rows]
    resid = input_matrix(m, mu, FEATURES) - draft.exact_features(pose)
    bias = resid.mean(axis=0)
    weight = np.linalg.cholesky(np.linalg.inv(np.cov((resid - bias).T))).T
    err = _wrapped_error(model.predict(m, mu), pose)
    prior = np.linalg.inv(np.cov(err.T))
    meta = {"data": {"path": str(ds.path), "sha256": _sha256(ds.path), "n": int(len(rows)),
                     "seed": int(seed)}}  # fmt: skip
    return Refiner(bias, weight, prior, camera, target, Tt[0], iterations, meta,
                   outline=own["outline"], intrinsics=own.get("intrinsics"))  # fmt: skip


def _sha256(path) -> str | None:
    p = Path(path)
    if not p.is_file():
        return None
    h = hashlib.sha256()
    with p.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
