"""``momentvs train pipeline``: the DNN pose features of a set-up in one resumable command
under a time budget (issue 16; thesis 3.4 and 5.4).

Stages, each recorded in ``OUT/pipeline.json`` when it ends (``resume=True`` skips what is
done and continues what was interrupted: the data sets from their chunks, the training from
its checkpoint):

1. ``data``: data sets of the set-up's camera and marker (``WORK/data/``): exact outline
   moments (pose coverage at no pixel cost), and rendered frames read with coverage moments
   under domain-randomized lighting (:mod:`momentvs.sim.randomize`, one lighting per chunk)
   for training, validation and the refinement's statistics, each from its own seed; and the
   held-out tests: frames of the set-up's profile under ``test_lightings`` single lightings
   (each a seed's, as ``dataset generate`` makes them) and one randomized set. Rows whose
   moments disagree with the exact outline at their pose (a segmentation the lighting broke:
   ``misread_rows``) are left out of training, validation and refinement, not out of the
   tests.
2. ``train``: the ``ours`` network (:data:`~.model.PRESETS`) on the exact and rendered rows,
   cosine schedule, best by validation loss; 3. ``finetune``: the same on the rendered rows
   only (lower rate), from stage 2's model (the shipped recipe's two steps, docs/dnn_results).
4. ``refine``: :func:`~.refine.fit_refiner` on the refinement set.
5. ``evaluate``: every test set, the network alone and refined (:func:`~.evaluate.
   evaluate_model`); 6. ``cameras``: the first test lighting's poses seen by cameras whose
   focal length is scaled by :data:`FOCAL_SCALES` (same image size and principal point): the
   model serves the contiguous range of scales around 1 where the network's error stays
   within :data:`SERVE_FACTOR` of its own camera's, recorded in ``model.json``
   (``setup.camera.serves_focal_scale``, which the set-up check accepts); 7. ``card``:
   ``card.md`` and plots (:mod:`.card`).

The budget (minutes of wall time on the machine it runs on) sets the data sizes
(:func:`plan_for`) and the epochs: after the data the training throughput is measured and the
training stages get what is left less a reserve for the last stages (60 % / 40 %). A small
budget trades rendered rows first (fewer lightings and poses), then epochs; the card states
what the run had. The model, its ``refine.json``, the card and its plots are written to
``OUT``; data sets and stage models stay in ``WORK`` (default ``OUT/work``).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from momentvs.errors import InputError

__all__ = ["STAGES", "Plan", "misread_rows", "plan_for", "run_pipeline"]

STAGES = ("data", "train", "finetune", "refine", "evaluate", "cameras", "card")
#: Focal-length scales of the other cameras the model is tried on (``cameras`` stage).
FOCAL_SCALES = (0.7, 0.85, 1.2, 1.4)
#: A camera is served while the network's error stays within this factor of its own camera's.
SERVE_FACTOR = 1.25
STATE_FILE = "pipeline.json"
MODEL_FILES = ("model.json", "weights.npz", "refine.json", "loss.png")
CHUNK = 2048  # rendered rows a chunk: one lighting of the randomized sets
RENDER_RATE = 2000.0  # rendered samples/s assumed for planning (2 workers; measured ~2,700)


@dataclass(frozen=True)
class Plan:
    """What a pipeline run makes (stored in its state; a resumed run must match it)."""

    setup: str
    seed: int
    budget_min: float
    model: str
    n_exact: int
    n_train: int
    n_val: int
    n_refine: int
    n_test: int
    test_lightings: int
    workers: int

    def as_dict(self) -> dict:
        return asdict(self)

    def data_sets(self) -> dict[str, dict]:
        """name -> generate() settings of every data set of the run: seeds from 1,000,000 up,
        away from the small seeds of hand-made data sets (whose poses would be the same)."""
        s = 1_000_000 + self.seed * 1000
        sets = {
            "exact": dict(n=self.n_exact, seed=s + 1, mode="exact"),
            "train": dict(n=self.n_train, seed=s + 2, lighting="random"),
            "val": dict(n=self.n_val, seed=s + 3, lighting="random"),
            "refine": dict(n=self.n_refine, seed=s + 4, lighting="random"),
            "test_random": dict(n=self.n_test, seed=s + 5, lighting="random"),
        }
        for i in range(self.test_lightings):
            sets[f"test_lighting_{i + 1}"] = dict(n=self.n_test, seed=s + 11 + i)
        return sets


def _chunks(n: float, lo: int) -> int:
    """``n`` rounded to whole chunks, at least ``lo``."""
    return max(lo, int(round(n / CHUNK)) * CHUNK)


def plan_for(setup: str, budget_min: float, seed: int = 0, model: str = "mlp",
             workers: int = 2) -> Plan:  # fmt: skip
    """The data sizes of a run of ``budget_min`` minutes: about a fifth of the budget renders
    frames (at :data:`RENDER_RATE`), half of that for training, up to 512k rows (the network's
    error on rendered frames is mostly their pixel noise, which more rows average); tests of 4
    lightings from 16 minutes, 2 below."""
    if not (isinstance(budget_min, int | float) and math.isfinite(budget_min)):
        raise InputError(f"--budget-min must be a number of minutes, got {budget_min!r}")
    if budget_min < 3:
        raise InputError(f"--budget-min must be >= 3 (data, training and evaluation), got "
                         f"{budget_min:g}")  # fmt: skip
    if model not in ("mlp", "cnn"):
        raise InputError(f"--model must be mlp or cnn, got {model!r}")
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    rendered = 0.2 * budget_min * 60.0 * RENDER_RATE
    n_train = min(_chunks(0.5 * rendered, 4 * CHUNK), 256 * CHUNK)
    n_val = min(_chunks(0.08 * rendered, 2 * CHUNK), 8 * CHUNK)
    n_refine = min(_chunks(0.12 * rendered, 3 * CHUNK), 15 * CHUNK)
    lightings = 4 if budget_min >= 16 else 2
    n_test = min(_chunks(0.3 * rendered / (lightings + 1), 2 * CHUNK), 4 * CHUNK)
    return Plan(str(setup), int(seed), float(budget_min), model, 409600, n_train, n_val,
                n_refine, n_test, lightings, int(workers))  # fmt: skip


def misread_rows(ds, setup, tol_area: float = 0.03, tol_px: float = 1.0) -> np.ndarray:
    """Valid rows of a rendered data set whose moments disagree with the exact moments of the
    outline at their (commanded) pose: area off by more than ``tol_area`` (relative) or
    centroid by more than ``tol_px`` pixels - a segmentation the lighting broke (the marker's
    colour pushed out of its RGB range), not the pixel noise the network must learn."""
    from momentvs.datasets.generate import exact_samples
    from momentvs.datasets.sampler import PoseSampler

    valid = np.asarray(ds["valid"], bool)
    bad = np.zeros(ds.n, bool)
    if not valid.any():
        return bad
    box, rz = setup.workspace("a pipeline")
    sampler = PoseSampler(setup.target, setup.camera, setup.target_pose, box, rz)
    rows = np.flatnonzero(valid)
    ex = exact_samples(sampler, np.asarray(ds["camera_pose"], float)[rows])
    m, e = np.asarray(ds["m"], float)[rows], ex["m"]
    area = np.abs(m[:, 0, 0] / e[:, 0, 0] - 1.0)
    K = setup.camera
    du = (m[:, 1, 0] / m[:, 0, 0] - e[:, 1, 0] / e[:, 0, 0]) * K.fx
    dv = (m[:, 0, 1] / m[:, 0, 0] - e[:, 0, 1] / e[:, 0, 0]) * K.fy
    off = (area > tol_area) | (np.hypot(du, dv) > tol_px) | ~np.isfinite(area)
    bad[rows[off]] = True
    return bad


class _Run:
    """One pipeline run: its folders, state, log and clock."""

    def __init__(self, out: Path, work: Path, plan: Plan, resume: bool, say):
        self.out, self.work, self.plan = out, work, plan
        self.state_path = out / STATE_FILE
        self._say = say
        out.mkdir(parents=True, exist_ok=True)
        work.mkdir(parents=True, exist_ok=True)
        (work / "data").mkdir(exist_ok=True)
        if self.state_path.exists():
            if not resume:
                raise InputError(f"{out} holds a pipeline run; pass --resume or choose another "
                                 "--out")  # fmt: skip
            try:
                self.state = json.loads(self.state_path.read_text())
            except (OSError, ValueError):
                raise InputError(
                    f"{self.state_path}: unreadable; delete it to start over"
                ) from None
            old = self.state.get("plan")
            if old != plan.as_dict():
                diff = ", ".join(f"{k} {old.get(k)!r} -> {v!r}" for k, v in plan.as_dict().items()
                                 if (old or {}).get(k) != v)  # fmt: skip
                raise InputError(f"cannot resume {out}: settings differ ({diff})")
        else:
            self.state = {"format": "momentvs-pipeline", "version": 1, "plan": plan.as_dict(),
                          "done": {}, "spent_s": 0.0}  # fmt: skip
            self.save()
        self.t0 = time.perf_counter()
        self.spent0 = float(self.state.get("spent_s", 0.0))

    @property
    def spent_s(self) -> float:
        return self.spent0 + time.perf_counter() - self.t0

    def left_s(self) -> float:
        return self.plan.budget_min * 60.0 - self.spent_s

    def save(self) -> None:
        if hasattr(self, "t0"):
            self.state["spent_s"] = round(self.spent_s, 1)
        tmp = self.state_path.with_name(STATE_FILE + ".tmp")
        tmp.write_text(json.dumps(self.state, indent=1) + "\n")
        os.replace(tmp, self.state_path)

    def say(self, msg: str) -> None:
        spent = self.spent_s if hasattr(self, "t0") else 0.0
        line = f"[{int(spent // 60):3d}:{int(spent % 60):02d}] {msg}"
        with (self.out / "pipeline.log").open("a") as fh:
            fh.write(line + "\n")
        if self._say is not None:
            self._say(line)

    def done(self, stage: str) -> dict | None:
        return self.state["done"].get(stage)

    def finish(self, stage: str, info: dict) -> None:
        self.state["done"][stage] = info
        self.save()

    def data(self, name: str) -> Path:
        return self.work / "data" / f"{name}.npz"

    def progress(self, name: str, n: int, unit: str = "") -> Callable[[int], None]:
        """A progress callback for making ``n`` rows of ``name``: a line at each quarter."""
        step = max(n // 4, 1)
        seen = {"n": 0, "next": step}

        def advance(k: int) -> None:
            seen["n"] += k
            if seen["next"] <= seen["n"] < n:
                self.say(f"data: {name} {seen['n']}/{n}{unit}")
                seen["next"] += step

        return advance

    def stage(self, name: str, compute: Callable[[], dict], stop_after: str | None = None):
        """Stage ``name``: ``compute()`` gives its record, unless it is done; then a stop
        (KeyboardInterrupt, state saved) when ``stop_after`` names it."""
        if not self.done(name):
            self.finish(name, compute())
        if name == stop_after:
            self.save()
            raise KeyboardInterrupt(f"stopped after {name}")

    def publish(self, folder: Path, names, write_card, setup) -> dict:
        """The ``card`` stage's work: the model files ``names`` copied from ``folder`` to OUT,
        then ``write_card(out, state, setup)`` (its path recorded)."""
        for name in names:
            src = folder / name
            if src.exists():
                shutil.copy2(src, self.out / name)
        self.save()
        path = write_card(self.out, self.state, setup)
        self.say(f"card: {path}")
        return {"path": str(path)}


def _stage_data(run: _Run) -> dict:
    from momentvs.datasets.generate import generate
    from momentvs.datasets.store import load_dataset
    from momentvs.setup.files import load_setup

    su = load_setup(run.plan.setup)
    info = {}
    for name, kw in run.plan.data_sets().items():
        path = run.data(name)
        t = time.perf_counter()
        if not path.exists():
            parts = path.with_name(path.name + ".parts")
            n = kw["n"]
            mode = kw.get("mode", "render")
            generate(path, n, seed=kw["seed"], mode=mode, setup=run.plan.setup,
                     workers=run.plan.workers, resume=parts.exists(),
                     progress=run.progress(name, n),
                     lighting=kw.get("lighting", "fixed"),
                     chunk_size=CHUNK if mode == "render" else None)  # fmt: skip
        ds = load_dataset(path)
        valid = np.asarray(ds["valid"], bool)
        rec = {"path": str(path), "n": int(ds.n), "valid": int(valid.sum()), "seed": kw["seed"],
               "source": ds.meta.get("source"),
               "lighting": ds.meta.get("lighting") or ("fixed" if ds.meta.get("source") == "render"
                                                      else "none"),
               "seconds": round(time.perf_counter() - t, 1)}  # fmt: skip
        if ds.meta.get("source") == "render" and not name.startswith("test"):
            rec["misread"] = int(misread_rows(ds, su).sum())
        info[name] = rec
        run.say(
            f"data: {name} {rec['n']} rows, {rec['valid']} valid"
            + (f", {rec['misread']} misread (left out)" if "misread" in rec else "")
        )
    return info


def _clean(ds, su):
    """The valid rows of ``ds`` that are not misread (:func:`misread_rows`)."""
    keep = np.asarray(ds["valid"], bool) & ~misread_rows(ds, su)
    return ds.take(np.flatnonzero(keep))


def _throughput(cfg, X: np.ndarray, threads: int, batches: int = 60) -> float:
    """Training rows per second of network ``cfg`` on rows ``X`` (already z-scored or not:
    the cost is the same): the best of three timed runs of ``batches`` mini-batches, so that a
    moment of load from another process does not set the schedule."""
    import torch

    from momentvs.learn.dnn.train import build_net

    torch.set_num_threads(threads)
    net = build_net(cfg, 0)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    rows = np.random.default_rng(0).integers(0, len(X), (batches, cfg.batch))
    Xt = torch.from_numpy(np.ascontiguousarray(X, np.float32))
    y = torch.zeros((cfg.batch, 6 if cfg.rotation == "euler" else 9))
    best = 0.0
    for rep in range(4):  # the first is a warm-up
        t = time.perf_counter()
        for idx in rows:
            opt.zero_grad(set_to_none=True)
            torch.nn.functional.mse_loss(net(Xt[torch.from_numpy(idx)]), y).backward()
            opt.step()
        if rep:
            best = max(best, batches * cfg.batch / (time.perf_counter() - t))
    return best


def _train_stage(run: _Run, stage: str, train_ds, val_ds, cfg, seconds: float, init=None,
                 threads: int = 2) -> dict:  # fmt: skip
    from momentvs.learn.dnn.train import train

    folder = run.work / stage
    known = run.state.setdefault("epochs", {})
    if stage not in known:  # chosen once, so that a resumed run keeps its schedule
        from momentvs.learn.dnn.inputs import input_matrix

        X = input_matrix(train_ds["m"][:20000], train_ds["mu"][:20000], cfg.input_names)
        rate = _throughput(cfg, np.nan_to_num(X), threads)
        rows = int(np.asarray(train_ds["valid"], bool).sum())
        # a full epoch also validates and checkpoints: about 10 % on top of the batches
        known[stage] = max(2, min(400, int(seconds * rate / (1.1 * rows))))
        run.state.setdefault("throughput", {})[stage] = round(rate)
        run.save()
    cfg = replace(cfg, epochs=int(known[stage]))
    run.say(f"{stage}: {train_ds.n} rows, {cfg.epochs} epochs (about {seconds / 60:.1f} min)")
    step = max(cfg.epochs // 10, 1)

    def show(r):
        run.save()  # the time spent, kept across an interruption
        if r.epoch % step == 0 or r.epoch == r.epochs:
            run.say(f"{stage}: epoch {r.epoch}/{r.epochs}  train {r.train_loss:.5f}  val "
                    f"{r.val_loss:.5f}{' *' if r.best else ''}")  # fmt: skip

    resume = (folder / "checkpoint.pt").exists()
    # the deadline: this stage's share plus a quarter, whatever the machine's load does
    limit = max(1.25 * seconds, 10.0)
    res = train(train_ds, val_ds, cfg, folder, resume=resume, threads=threads, progress=show,
                init=init, provenance={"pipeline": {"stage": stage, "out": str(run.out)}},
                time_limit_s=limit)  # fmt: skip
    m = res.model.meta["metrics"]
    return {"folder": str(folder), "epochs": cfg.epochs, "best_epoch": m["best_epoch"],
            "best_val_loss": m["best_val_loss"], "lr": cfg.lr,
            "val_average_scaled_mae": m["val_average_scaled_mae"],
            "seconds": m["train_seconds_this_run"], "epochs_run": m["epochs_run"],
            "stopped_early": m["stopped_early"],
            "rows": int(res.model.meta["provenance"]["n_train"])}  # fmt: skip


def _training(run: _Run, su, threads: int, stop_after: str | None) -> None:
    """Stages ``train`` and ``finetune`` (module docstring); ``threads``: torch's, 1 by default
    (measured: a second thread on a 2-core machine another process keeps busy makes an epoch
    several times slower, and the small network gains little from it on an idle one)."""
    from momentvs.datasets.store import concat, load_dataset
    from momentvs.learn.dnn.model import PRESETS, load_model

    if run.done("train") and run.done("finetune"):
        return  # nothing to load
    rendered = _clean(load_dataset(run.data("train")), su)
    val = _clean(load_dataset(run.data("val")), su)
    reserve = max(45.0, 0.06 * run.plan.budget_min * 60.0)  # refine, evaluate, card
    cfg = replace(PRESETS["ours"], seed=run.plan.seed)

    def first_stage():
        exact = load_dataset(run.data("exact"))
        exact = exact.take(np.flatnonzero(np.asarray(exact["valid"], bool)))
        both = concat([exact, rendered])
        return _train_stage(run, "train", both, val, replace(cfg, lr=1e-3),
                            max(0.6 * (run.left_s() - reserve), 0.0), threads=threads)  # fmt: skip

    def second_stage():
        first = load_model(run.work / "train")
        return _train_stage(run, "finetune", rendered, val, replace(cfg, lr=3e-4),
                            max(run.left_s() - reserve, 0.0), init=first,
                            threads=threads)  # fmt: skip

    run.stage("train", first_stage, stop_after)
    run.stage("finetune", second_stage, stop_after)


def _stage_refine(run: _Run, su) -> dict:
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.model import load_model
    from momentvs.learn.dnn.refine import fit_refiner

    model = load_model(run.work / "finetune")
    ds = _clean(load_dataset(run.data("refine")), su)
    ds.path = str(run.data("refine"))
    ref = fit_refiner(model, ds, n=30000, seed=run.plan.seed)
    ref.save(run.work / "finetune")
    run.say(f"refine: statistics of {ref.meta['data']['n']} rows")
    return {"n": ref.meta["data"]["n"]}


def _stage_evaluate(run: _Run) -> dict:
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.evaluate import evaluate_model, plot_actual_vs_predicted
    from momentvs.learn.dnn.model import load_model

    model = load_model(run.work / "finetune")
    rows = {}
    for name in run.plan.data_sets():
        if not name.startswith("test"):
            continue
        res = evaluate_model(model, load_dataset(run.data(name)), refine=True)
        net = res.get("network", res)
        rows[name] = {"n": res["n"], "dropped": res["n_dropped"],
                      "network": net["average_scaled_mae"],
                      "refined": res["average_scaled_mae"],
                      "network_mae": net["mae"], "refined_mae": res["mae"]}  # fmt: skip
        if name == "test_lighting_1":
            plot_actual_vs_predicted(res["_actual"], res["_pred"],
                                     run.work / "actual_vs_predicted.png")  # fmt: skip
        run.say(f"evaluate: {name}: network {net['average_scaled_mae']:.2e}, refined "
                f"{res['average_scaled_mae']:.2e} average scaled MAE")  # fmt: skip
    return rows


def _stage_cameras(run: _Run, su) -> dict:
    from momentvs.camera import Intrinsics
    from momentvs.camera_files import write_camera
    from momentvs.datasets.generate import generate
    from momentvs.datasets.store import load_dataset
    from momentvs.learn.dnn.evaluate import evaluate_model
    from momentvs.learn.dnn.model import load_model

    model = load_model(run.work / "finetune")
    K = su.camera
    folder = run.work / "cameras"
    folder.mkdir(exist_ok=True)
    test = run.plan.data_sets()["test_lighting_1"]
    own = run.state["done"]["evaluate"]["test_lighting_1"]
    rows = {"1": {"network": own["network"], "refined": own["refined"], "n": own["n"]}}
    for scale in FOCAL_SCALES:
        cam = Intrinsics(K.fx * scale, K.fy * scale, K.cx, K.cy, K.width, K.height,
                         distortion=K.distortion)  # fmt: skip
        cam_file = write_camera(folder / f"focal_{scale:g}.json", cam, f"focal x{scale:g}")
        path = folder / f"test_focal_{scale:g}.npz"
        if not path.exists():
            parts = path.with_name(path.name + ".parts")
            generate(path, test["n"], seed=test["seed"], setup=run.plan.setup,
                     camera=str(cam_file), workers=run.plan.workers,
                     resume=parts.exists(), chunk_size=CHUNK)  # fmt: skip
        with warnings.catch_warnings():  # the other camera is the point here
            warnings.simplefilter("ignore")
            # scored on purpose on another camera: the camera checks are off for this copy
            model.meta.pop("intrinsics", None)
            model.meta["setup"] = None
            res = evaluate_model(model, load_dataset(path), refine=True)
        rows[f"{scale:g}"] = {"network": res["network"]["average_scaled_mae"],
                              "refined": res["average_scaled_mae"], "n": res["n"]}  # fmt: skip
        run.say(f"cameras: focal x{scale:g}: network {rows[f'{scale:g}']['network']:.2e}, "
                f"refined {rows[f'{scale:g}']['refined']:.2e}")  # fmt: skip
    limit = SERVE_FACTOR * own["network"]
    lo = hi = 1.0
    for scale in sorted((s for s in FOCAL_SCALES if s < 1), reverse=True):
        if rows[f"{scale:g}"]["network"] > limit:
            break
        lo = scale
    for scale in sorted(s for s in FOCAL_SCALES if s > 1):
        if rows[f"{scale:g}"]["network"] > limit:
            break
        hi = scale
    serves = [lo, hi]
    meta_path = run.work / "finetune" / "model.json"
    doc = json.loads(meta_path.read_text())
    doc["setup"]["camera"]["serves_focal_scale"] = serves
    tmp = meta_path.with_name("model.json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, meta_path)
    run.say(f"cameras: serves focal lengths x{lo:g} to x{hi:g} of its own")
    return {"rows": rows, "serves_focal_scale": serves, "limit": limit}


def run_pipeline(setup: str, out, *, budget_min: float = 60.0, seed: int = 0,
                 model: str = "mlp", work=None, resume: bool = False, workers: int = 2,
                 threads: int = 1, say: Callable[[str], None] | None = None,
                 plan: Plan | None = None, stop_after: str | None = None) -> dict:  # fmt: skip
    """Run (or resume) the pipeline of the module docstring; returns its state.

    ``plan`` replaces :func:`plan_for`'s (its own sizes and budget: small runs in tests);
    ``stop_after`` (a stage name) ends the run there like an interruption (KeyboardInterrupt).
    """
    from momentvs.setup.files import load_setup

    if model != "mlp":
        raise InputError(f"run_pipeline trains the moment MLP; --model {model!r} runs "
                         "momentvs.learn.cnn.pipeline_cnn.run_cnn_pipeline")  # fmt: skip
    if stop_after is not None and stop_after not in STAGES:
        raise InputError(f"stop_after must be one of {', '.join(STAGES)}, got {stop_after!r}")
    su = load_setup(setup)
    su.workspace("train pipeline (random camera poses)")
    spec = setup if setup in _builtin_setups() else str(Path(setup).resolve())
    if plan is None:
        plan = plan_for(spec, budget_min, seed, model, workers)
    else:
        plan = replace(plan, setup=spec)
    out = Path(out)
    work = out / "work" if work is None else Path(work)
    run = _Run(out, work, plan, resume, say)
    run.say(f"pipeline: set-up {su.name}, budget {plan.budget_min:g} min, out {out}")

    from momentvs.learn.dnn.card import write_card

    run.stage("data", lambda: _stage_data(run), stop_after)
    _training(run, su, threads, stop_after)
    run.stage("refine", lambda: _stage_refine(run, su), stop_after)
    run.stage("evaluate", lambda: _stage_evaluate(run), stop_after)
    run.stage("cameras", lambda: _stage_cameras(run, su), stop_after)
    run.stage("card", lambda: run.publish(run.work / "finetune", MODEL_FILES, write_card, su))
    return run.state


def _builtin_setups() -> tuple[str, ...]:
    from momentvs.setup.files import BUILTIN_SETUPS

    return tuple(BUILTIN_SETUPS)
