"""Servo experiments of thesis 5.6: one simulated run, the A-E comparison, Monte-Carlo, tuning.

* :func:`run_sim` builds the loop of :mod:`.loop` from CLI-level options (:class:`SimConfig`)
  and returns the log and the summary printed by ``momentvs servo sim --json``;
* :func:`write_run_outputs`: figures (Figs. 5.13-5.20), the step log as CSV, a JSON summary;
* :func:`compare`: methods x initial poses (Table 5.10), the tables of Tables 5.12-5.14 with
  the thesis' Liu figures beside ours, and a Markdown report;
* :func:`monte_carlo`: random initial poses of the data-set distribution (Table 3.2), the
  success rate with a Wilson 95 % interval, median time to converge and final error;
* :func:`tune_gains`: Optuna search of per-feature gains on training poses, scored on held-out
  ones.

Units: SI inside. Reported pose errors are mm and deg (desired - current, as the thesis
plots them); reported velocities are the commanded camera screw in mm/s and rad/s, the units
that match the magnitudes of Table 5.12 (its Liu rz velocity peaks at 0.100, which is 0.3 1/s
times the 16 deg = 0.28 rad initial alpha error).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis, pose_to_thesis
from momentvs.servo.feature_sets import (
    FEATURE_SETS,
    DNNFeatureSet,
    DNNPlaneEstimator,
    FunctionFeatureSet,
    PBVSFeatureSet,
    get_feature_set,
)
from momentvs.servo.law import IBVSLaw
from momentvs.servo.loop import (
    ExactFrameSource,
    FreeCameraAdapter,
    RenderFrameSource,
    ServoLog,
    ServoLoop,
    SimDensoAdapter,
)
from momentvs.servo.metrics import (
    DOF_NAMES,
    converged,
    dof_metrics,
    path_length_ratio,
    time_to_converge,
)
from momentvs.setup.lab import DESIRED_MM_DEG, POSES_MM_DEG, TOL_DEG, TOL_MM
from momentvs.vision.pipeline import MOMENT_MODES

__all__ = [
    "DESIRED_MM_DEG",
    "PLANES",
    "POSES_MM_DEG",
    "RunResult",
    "SimConfig",
    "compare",
    "load_tuned",
    "save_tuned",
    "with_tuned",
    "monte_carlo",
    "run_sim",
    "summarize",
    "tune_gains",
    "wilson_interval",
    "write_run_outputs",
]

ROBOTS = ("denso", "free")
FRAMES = ("render", "exact")
#: Where the plane (A, B, C) of the interaction matrices comes from: the desired pose for
#: every view, the DNN's pose estimate of each view (what a real camera allows), or the
#: simulator's exact plane (an oracle, to judge a feature set apart from its plane estimate).
PLANES = ("desired", "dnn", "true")
_ERR_KEYS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
#: Rendered frames of the desired view whose DNN poses are averaged into s* (1 s at 30 Hz).
DNN_REFERENCE_FRAMES = 30


#: Gains (and interaction, plane) found by ``momentvs tune gains`` for each method, shipped.
TUNED_PATH = Path(__file__).resolve().parents[1] / "data" / "tuned_gains.json"


def load_tuned(path=None) -> dict:
    """``{method: {"gains", "interaction", "plane", ...}}`` of a tuned-gains file."""
    p = TUNED_PATH if path is None else Path(path)
    try:
        data = json.loads(p.read_text())
        methods = data["methods"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"cannot read tuned gains {p}: {exc!r}") from None
    return methods


def with_tuned(cfg: SimConfig, path=None) -> SimConfig:
    """``cfg`` with the tuned gains, interaction and plane of its method where it leaves them
    None (``tuned=False`` in the result)."""
    methods = load_tuned(path)
    if cfg.method not in methods:
        known = ", ".join(methods) or "none"
        raise InputError(f"no tuned gains for method {cfg.method!r} (tuned: {known})")
    e = methods[cfg.method]
    return replace(
        cfg,
        gains=cfg.gains if cfg.gains is not None else tuple(e["gains"]),
        interaction=cfg.interaction or e.get("interaction"),
        plane=cfg.plane or e.get("plane"),
        tuned=False,
    )


def save_tuned(result: dict, path) -> Path:
    """Merge a :func:`tune_gains` result into the tuned-gains file ``path`` (kept if present)."""
    p = Path(path)
    data = {"about": "gains found by `momentvs tune gains`, per method", "methods": {}}
    if p.is_file():
        data = json.loads(p.read_text())
    cfg = result["config"]
    fs = get_feature_set(result["method"])
    data["methods"][result["method"]] = {
        "gains": [round(float(g), 4) for g in result["best_gains"]],
        "interaction": cfg["interaction"] or get_feature_set(result["method"]).interaction,
        "plane": None
        if isinstance(fs, PBVSFeatureSet | DNNFeatureSet)  # pose-based sets
        else cfg["plane"] or plane_mode(fs, None),
        "features": result["features"],
        "held_out": result["held_out"]["best"],
        "held_out_default_gains": result["held_out"]["default"],
        "search": {k: result[k] for k in ("trials", "n_train", "n_test", "seed")}
        | {"robot": cfg["robot"], "frames": cfg["frames"], "duration_s": cfg["duration_s"]},
    }
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=1) + "\n")
    return p


# ---------------------------------------------------------------------------------------------
# One run


@dataclass(frozen=True)
class SimConfig:
    """Options of one simulated run (the CLI's, SI except the pose arguments).

    ``initial`` and ``desired`` are (x, y, z mm, rx, ry, rz deg) camera poses in the world
    frame (target on the table at (307.5 mm, 0, 0)); ``gains`` None takes the set's defaults;
    ``frames`` "render" (RGB frames through the image pipeline) or "exact" (exact moments).
    """

    method: str = "liu"
    initial: tuple[float, ...] = POSES_MM_DEG["A"]
    desired: tuple[float, ...] = DESIRED_MM_DEG
    duration_s: float = 100.0
    rate_hz: float = 30.0
    camera: str = "d415-640x480"
    target: str = "pin"
    profile: str = "clean"
    robot: str = "denso"
    frames: str = "render"
    gains: tuple[float, ...] | None = None
    seed: int = 0
    max_linear: float = 0.1
    max_angular: float = 0.5
    label: str = ""
    interaction: str | None = None  # None: the set's default ("current", "desired", "mean")
    plane: str | None = None  # None: the set's default; "desired", "dnn" or "true" (PLANES)
    tuned: bool = False  # take gains, interaction, plane left None from TUNED_PATH's entry
    moments: str = "coverage"  # rendered frames: the pipeline's step 6, "coverage" or "binary"
    dnn_model: str | None = None  # method "dnn": a model folder (None: the shipped model)
    function_models: tuple[str, str] | None = None  # method "function": rx, ry model folders

    def check(self) -> None:
        """Raise InputError for an option out of range."""
        if self.method not in FEATURE_SETS:
            raise InputError(f"unknown method {self.method!r}; known: {', '.join(FEATURE_SETS)}")
        if self.robot not in ROBOTS:
            raise InputError(f"unknown robot {self.robot!r}; known: {', '.join(ROBOTS)}")
        if self.frames not in FRAMES:
            raise InputError(f"unknown frames {self.frames!r}; known: {', '.join(FRAMES)}")
        for name in ("initial", "desired"):
            v = getattr(self, name)
            if len(v) != 6 or not all(math.isfinite(x) for x in v):
                raise InputError(f"{name} must be six finite numbers (mm, deg)")
        if self.moments not in MOMENT_MODES:
            raise InputError(f"moments must be binary or coverage, got {self.moments!r}")
        if self.plane is not None and self.plane not in PLANES:
            raise InputError(f"unknown plane {self.plane!r}; known: {', '.join(PLANES)}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise InputError(f"duration must be > 0 s, got {self.duration_s}")
        if not (0 < self.rate_hz <= 1000):
            raise InputError(f"rate must be in (0, 1000] Hz, got {self.rate_hz}")
        k = len(FEATURE_SETS[self.method].features)
        if self.gains is not None:
            if len(self.gains) not in (1, k) or not all(
                math.isfinite(g) and g >= 0 for g in self.gains
            ):
                raise InputError(f"gains must be 1 or {k} non-negative numbers for {self.method}")
        if self.interaction not in (None, "current", "desired", "mean"):
            raise InputError(
                f"interaction must be current, desired or mean, got {self.interaction!r}"
            )
        if not (self.max_linear > 0 and self.max_angular > 0):
            raise InputError("velocity limits must be positive")


@dataclass(eq=False)
class RunResult:
    """A run: its configuration, log and summary (the ``servo sim --json`` object)."""

    config: SimConfig
    log: ServoLog
    summary: dict
    extra: dict = field(default_factory=dict)


def plane_mode(fs, plane: str | None) -> str:
    """The plane mode (PLANES) of a run: ``plane``, or the set's default ("estimated" sets
    estimate it with the DNN, as they must on hardware)."""
    if plane is not None:
        return plane
    return "dnn" if getattr(fs, "plane_source", "desired") == "estimated" else "desired"


def _reference(fs, cfg: SimConfig, T_desired, intrinsics, target):
    """s*, L* from the desired view, measured the way the run measures (render or exact).

    The desired view is rendered in the run's scene: the renderer's seed fixes the scene (the
    realistic profile's lighting direction, noise tiles), so the reference uses the run's seed.
    With another seed the desired view was lit from another side than the run, a systematic
    feature offset: the DNN then settled 0.6 mm and 0.12 deg from the goal (0.004 mm, 0.01 deg
    with one scene).
    """
    from momentvs.sim.render import Renderer
    from momentvs.sim.truth import camera_from_target, exact_moments
    from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

    T_ct = camera_from_target(T_desired)
    if isinstance(fs, PBVSFeatureSet):
        return fs.reference(T_ct), None
    view = exact_moments(T_ct, target)
    if cfg.frames == "exact":
        return fs.reference(view.moments, view.plane), None
    renderer = Renderer(target, intrinsics, cfg.profile, seed=cfg.seed)
    pipe = ImagePipeline(PipelineConfig.for_target(target, moments=cfg.moments), intrinsics)
    frames = DNN_REFERENCE_FRAMES if isinstance(fs, DNNFeatureSet) else 1
    views = []
    for _ in range(frames):
        res = pipe.process(renderer.render(T_ct))
        if not res.valid:
            raise InputError(f"the desired view is not a valid frame ({res.reason.value})")
        views.append(res.moments)
    return fs.reference(views if frames > 1 else views[0], view.plane), pipe


def build_loop(cfg: SimConfig) -> tuple[ServoLoop, dict]:
    """The :class:`ServoLoop` of a configuration, and what it was built from."""
    from momentvs.robot import solve_ik, vp6242
    from momentvs.sim.render import Renderer
    from momentvs.sim.targets import load_target
    from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

    cfg.check()
    if cfg.tuned:
        cfg = with_tuned(cfg)
    target = load_target(cfg.target)
    from momentvs.camera import camera_preset

    intrinsics = camera_preset(cfg.camera)
    T0 = pose_from_thesis(*cfg.initial)
    Td = pose_from_thesis(*cfg.desired)
    plane = plane_mode(get_feature_set(cfg.method), cfg.plane)
    fs = get_feature_set(cfg.method, "desired" if plane == "desired" else "estimated")
    if isinstance(fs, DNNFeatureSet) and cfg.dnn_model is not None:
        fs = replace(fs, model_path=str(cfg.dnn_model))
    if isinstance(fs, FunctionFeatureSet) and cfg.function_models is not None:
        fs = replace(fs, models=tuple(str(p) for p in cfg.function_models))
    ref, _ = _reference(fs, cfg, Td, intrinsics, target)
    gains = fs.gains if cfg.gains is None else cfg.gains
    if len(gains) == 1:
        gains = gains * len(fs.features)
    law = IBVSLaw(
        gains, cfg.interaction or fs.interaction, angles=fs.angles, max_linear=cfg.max_linear,
        max_angular=cfg.max_angular,
    )  # fmt: skip
    if cfg.robot == "free":
        robot = FreeCameraAdapter(T0)
    else:
        model = vp6242()
        ik = solve_ik(model, T0)
        if not ik.reachable:
            raise InputError(
                f"initial pose {tuple(round(v, 2) for v in cfg.initial)} (mm, deg) is "
                f"unreachable by the Denso within its joint limits "
                f"(best residual {ik.error_m * 1e3:.3g} mm); try --robot free"
            )
        robot = SimDensoAdapter(model, ik.q, seed=cfg.seed)
    pipeline = None
    if cfg.frames == "exact":
        source = ExactFrameSource(robot, target, intrinsics)
    else:
        renderer = Renderer(target, intrinsics, cfg.profile, seed=cfg.seed)
        source = RenderFrameSource(robot, renderer)
        pipeline = ImagePipeline(PipelineConfig.for_target(target, moments=cfg.moments), intrinsics)
    loop = ServoLoop(
        source, fs, ref, law, robot, pipeline, rate_hz=cfg.rate_hz, T_desired=Td,
        object_points=target.outline_points(),
        plane_estimator=DNNPlaneEstimator() if plane == "dnn" else None,
    )  # fmt: skip
    settings = {
        "gains": [float(g) for g in gains],
        "interaction": law.interaction,
        "plane": "pose" if isinstance(fs, PBVSFeatureSet | DNNFeatureSet) else plane,
    }
    return loop, {"intrinsics": intrinsics, "reference": ref, "target": target,
                  "settings": settings}  # fmt: skip


def _metric_dict(series) -> dict:
    m = dof_metrics(series)
    return {
        d: {"rms": float(m["rms"][i]), "max": float(m["max"][i]), "std": float(m["std"][i])}
        for i, d in enumerate(DOF_NAMES)
    }


def velocity_mm_rad(log: ServoLog) -> np.ndarray:
    """Commanded camera screw in mm/s (linear) and rad/s (angular), (T, 6)."""
    v = log.velocity.copy()
    v[:, :3] *= 1000.0
    return v


def summarize(log: ServoLog, cfg: SimConfig) -> dict:
    """The ``servo sim --json`` object of a run (thesis 5.6's criterion and metrics)."""
    pe = log.pose_error_mm_deg
    final = pe[-1]
    ttc = time_to_converge(log.t, pe, TOL_MM, TOL_DEG)
    goal = pose_from_thesis(*cfg.desired)[:3, 3]
    return {
        "method": cfg.method,
        "converged": bool(converged(final, TOL_MM, TOL_DEG)),
        "time_to_converge_s": ttc,
        "final_error": {k: float(x) for k, x in zip(_ERR_KEYS, final, strict=True)},
        "metrics": {"pose_error": _metric_dict(pe), "velocity": _metric_dict(velocity_mm_rad(log))},
        "path_length_ratio": float(path_length_ratio(log.positions, goal)),
        "iterations": int(log.iterations),
        "stop_reason": log.stop_reason.value,
        "stop_detail": log.stop_detail,
        "duration_s": float(log.t[-1] - log.t[0]),
        "wall_time_s": float(log.wall_time_s),
        "robot": cfg.robot,
        "frames": cfg.frames,
        "profile": cfg.profile,
        "initial": {k: float(x) for k, x in zip(_ERR_KEYS, cfg.initial, strict=True)},
        "label": cfg.label,
    }


def run_sim(cfg: SimConfig, progress: Callable[[float], None] | None = None) -> RunResult:
    """Build and run one simulation; see :class:`SimConfig`."""
    loop, ctx = build_loop(cfg)
    log = loop.run(cfg.duration_s, progress)
    summary = summarize(log, cfg)
    summary.update(ctx["settings"])
    return RunResult(cfg, log, summary, ctx)


def write_run_outputs(res: RunResult, out, prefix: str = "") -> list[Path]:
    """PNGs (trajectory, pose error, normalized velocity, centroid path), CSV log, JSON."""
    from momentvs.viz import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log, cfg = res.log, res.config
    name = cfg.label or cfg.method
    goal = pose_from_thesis(*cfg.desired)[:3, 3]
    files = [
        plots.plot_trajectory(
            out / f"{prefix}trajectory.png", {name: log.positions}, goal, f"Trajectory: {name}"
        ),
        plots.plot_pose_error(
            out / f"{prefix}pose_error.png", log.t, log.pose_error_mm_deg, f"Pose error: {name}"
        ),
        plots.plot_normalized_velocity(
            out / f"{prefix}normalized_velocity.png", log.t, velocity_mm_rad(log),
            f"Normalized velocity: {name}",
        ),
    ]  # fmt: skip
    c = log.centroid[np.all(np.isfinite(log.centroid), axis=1)]
    if len(c):
        ref = res.extra.get("reference")
        desired = None
        if ref is not None and "xg" in log.feature_names:
            desired = ref.s[list(log.feature_names).index("xg") :][:2]
        files.append(
            plots.plot_centroid_path(
                out / f"{prefix}centroid.png", c, desired, res.extra.get("intrinsics"),
                f"Centroid: {name}",
            )
        )  # fmt: skip
    files.append(log.to_csv(out / f"{prefix}log.csv"))
    p = out / f"{prefix}summary.json"
    p.write_text(json.dumps(res.summary, indent=1) + "\n")
    files.append(p)
    return files


# ---------------------------------------------------------------------------------------------
# Comparison (Tables 5.12-5.14, Figs. 5.13-5.20)


def compare(
    methods,
    poses,
    base: SimConfig,
    out=None,
    tables=None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run every method from every initial pose; tables, figures and a Markdown report.

    Returns ``{"runs": {pose: {method: summary}}, "tables": {pose: rows}, "report": path}``;
    a run that cannot start (unreachable pose) has ``{"error": ...}`` as its summary.
    """
    methods = list(methods)
    poses = list(poses)
    for m in methods:
        if m not in FEATURE_SETS:
            raise InputError(f"unknown method {m!r}; known: {', '.join(FEATURE_SETS)}")
    for p in poses:
        if p not in POSES_MM_DEG:
            raise InputError(f"unknown pose {p!r}; known: {', '.join(POSES_MM_DEG)}")
    runs: dict[str, dict] = {}
    logs: dict[str, dict[str, RunResult]] = {}
    for p in poses:
        runs[p], logs[p] = {}, {}
        for m in methods:
            cfg = replace(base, method=m, initial=POSES_MM_DEG[p], label=f"{m} {p}")
            try:
                res = run_sim(cfg)
            except InputError as exc:
                runs[p][m] = {"method": m, "error": str(exc)}
            else:
                runs[p][m], logs[p][m] = res.summary, res
                if out is not None:
                    write_run_outputs(res, Path(out) / f"{p}_{m}", prefix="")
            if progress is not None:
                progress(f"{m} {p}")
    result = {"runs": runs, "tables": comparison_tables(runs, tables), "config": asdict(base)}
    if out is not None:
        out = Path(out)
        for p in poses:
            pos = {m: r.log.positions for m, r in logs[p].items()}
            if pos:
                from momentvs.viz import plots

                goal = pose_from_thesis(*base.desired)[:3, 3]
                plots.plot_trajectory(out / f"trajectory_{p}.png", pos, goal, f"Initial pose {p}")
        report = out / "report.md"
        report.write_text(markdown_report(result, methods, poses))
        (out / "compare.json").write_text(json.dumps(result, indent=1) + "\n")
        result["report"] = str(report)
    return result


def comparison_tables(runs: dict, tables: dict | None) -> dict:
    """Rows ``(data, dof, stat, {method: value}, thesis Liu value or None)`` per pose."""
    out = {}
    for p, by_method in runs.items():
        rows = []
        for data in ("pose_error", "velocity"):
            for dof in DOF_NAMES:
                for j, stat in enumerate(("rms", "max", "std")):
                    vals = {
                        m: s["metrics"][data][dof][stat]
                        for m, s in by_method.items()
                        if "metrics" in s
                    }
                    thesis = None
                    if tables is not None and p in tables:
                        thesis = tables[p].get(data, {}).get(dof, {}).get("Liu", [None] * 3)[j]
                    rows.append(
                        {"data": data, "dof": dof, "stat": stat, "ours": vals, "thesis_liu": thesis}
                    )
        out[p] = rows
    return out


def _fmt(x) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.3f}" if abs(x) >= 0.01 or x == 0 else f"{x:.2e}"


def markdown_report(result: dict, methods, poses) -> str:
    """The comparison as Markdown: convergence, then one Table 5.12-5.14-shaped table a pose."""
    base = result["config"]
    lines = [
        "# Servo comparison (thesis 5.6, Tables 5.12-5.14)",
        "",
        f"Robot `{base['robot']}`, frames `{base['frames']}`, profile `{base['profile']}`, "
        f"{base['duration_s']:g} s at {base['rate_hz']:g} Hz, camera `{base['camera']}`, "
        f"target `{base['target']}`. Pose error = desired - current (mm, deg); velocity = "
        "commanded camera screw (mm/s, rad/s). *Thesis Liu* is the thesis' measured Liu "
        "figure (its Denso, its frames); ours are simulated.",
        "",
        "## Convergence (within 1 cm and 3 deg at the end)",
        "",
        "| pose | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for p in poses:
        cells = []
        for m in methods:
            s = result["runs"][p][m]
            if "error" in s:
                cells.append("not run: " + s["error"].split(";")[0])
                continue
            ttc = s["time_to_converge_s"]
            fe = s["final_error"]
            et = max(abs(fe[k]) for k in _ERR_KEYS[:3])
            er = max(abs(fe[k]) for k in _ERR_KEYS[3:])
            state = f"yes, {ttc:.1f} s" if s["converged"] else "no"
            stop = "" if s["stop_reason"] == "duration" else f", stopped: {s['stop_reason']}"
            cells.append(f"{state} (final {et:.1f} mm, {er:.2f} deg{stop})")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    lines.append("")
    for p in poses:
        lines += [
            f"## Initial pose {p} {POSES_MM_DEG[p]}",
            "",
            f"![trajectory](trajectory_{p}.png)",
            "",
        ]
        head = "| data | dof | stat | " + " | ".join(methods) + " | thesis Liu |"
        lines += [head, "|---|---|---|" + "---|" * (len(methods) + 1)]
        for r in result["tables"][p]:
            vals = " | ".join(_fmt(r["ours"].get(m)) for m in methods)
            lines.append(
                f"| {r['data']} | {r['dof']} | {r['stat']} | {vals} | {_fmt(r['thesis_liu'])} |"
            )
        lines.append("")
        for m in methods:
            if "error" not in result["runs"][p][m]:
                d = f"{p}_{m}"
                lines.append(
                    f"{m}: ![pose error]({d}/pose_error.png) "
                    f"![normalized velocity]({d}/normalized_velocity.png)"
                )
        lines.append("")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Monte-Carlo


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for the default z)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def random_initial_poses(
    n: int, seed: int, target: str = "pin", camera: str = "d415-640x480"
) -> list[tuple[float, ...]]:
    """``n`` initial poses (mm, deg) of the data-set distribution (Table 3.2, thesis 3.4:
    :class:`momentvs.datasets.sampler.PoseSampler`, the target fully in view)."""
    from momentvs.datasets.sampler import PoseSampler

    if n < 1:
        raise InputError(f"--random needs N >= 1, got {n}")
    T, _ = PoseSampler(target, camera).sample(n, np.random.default_rng(seed))
    return [tuple(float(x) for x in pose_to_thesis(Ti)) for Ti in T]


def monte_carlo(
    methods,
    n: int,
    seed: int,
    base: SimConfig,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Success rate (Wilson 95 %), median time to converge and final error per method.

    Runs that cannot start (a pose the Denso cannot reach) are counted apart, not as failures.
    """
    poses = random_initial_poses(n, seed, base.target, base.camera)
    out = {"n": n, "seed": seed, "config": asdict(base), "methods": {}}
    for m in methods:
        if m not in FEATURE_SETS:
            raise InputError(f"unknown method {m!r}; known: {', '.join(FEATURE_SETS)}")
        ok, ttcs, ft, fr, stops, unreachable = 0, [], [], [], {}, 0
        for k, pose in enumerate(poses):
            cfg = replace(base, method=m, initial=pose, seed=base.seed + k, label=f"{m} #{k}")
            try:
                s = run_sim(cfg).summary
            except InputError:
                unreachable += 1
            else:
                ok += s["converged"]
                if s["converged"]:
                    ttcs.append(s["time_to_converge_s"])
                fe = s["final_error"]
                ft.append(math.sqrt(sum(fe[key] ** 2 for key in _ERR_KEYS[:3])))
                fr.append(max(abs(fe[key]) for key in _ERR_KEYS[3:]))
                stops[s["stop_reason"]] = stops.get(s["stop_reason"], 0) + 1
            if progress is not None:
                progress(f"{m} #{k}")
        runs = n - unreachable
        lo, hi = wilson_interval(ok, runs)
        out["methods"][m] = {
            "runs": runs,
            "unreachable": unreachable,
            "converged": ok,
            "success_rate": ok / runs if runs else None,
            "success_ci95": [lo, hi],
            "median_time_to_converge_s": float(np.median(ttcs)) if ttcs else None,
            "median_final_error_mm": float(np.median(ft)) if ft else None,
            "median_final_error_deg": float(np.median(fr)) if fr else None,
            "stop_reasons": stops,
        }
    return out


# ---------------------------------------------------------------------------------------------
# Gain tuning


def _score(summary: dict, duration_s: float) -> float:
    """Lower is better: time to converge, or the duration plus the scaled final error."""
    if summary["converged"]:
        return float(summary["time_to_converge_s"])
    fe = summary["final_error"]
    err = max(max(abs(fe[k]) for k in _ERR_KEYS[:3]) / TOL_MM,
              max(abs(fe[k]) for k in _ERR_KEYS[3:]) / TOL_DEG)  # fmt: skip
    return duration_s * (1.0 + min(err, 100.0))


def evaluate_gains(gains, poses, base: SimConfig) -> dict:
    """Runs of ``base`` with ``gains`` from each pose: mean score, success, median ttc."""
    scores, ok, ttcs = [], 0, []
    for k, pose in enumerate(poses):
        cfg = replace(base, initial=pose, gains=tuple(gains), seed=base.seed + k)
        try:
            s = run_sim(cfg).summary
        except InputError:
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
) -> dict:
    """Search per-feature gains (log-uniform in ``gain_range``, 1/s) with Optuna's TPE.

    Training and held-out poses are disjoint draws of the Table 3.2 distribution. The
    objective is the mean :func:`_score` over the training poses; the best gains and the
    defaults are then evaluated on the held-out poses.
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
    fs = get_feature_set(base.method)
    poses = random_initial_poses(n_train + n_test, seed, base.target, base.camera)
    train, test = poses[:n_train], poses[n_train:]
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial(
        {f"g_{f}": float(np.clip(g, lo, hi)) for f, g in zip(fs.features, fs.gains, strict=True)}
    )

    def objective(trial):
        g = [trial.suggest_float(f"g_{f}", lo, hi, log=True) for f in fs.features]
        r = evaluate_gains(g, train, base)
        if progress is not None:
            progress(f"trial {trial.number}")
        return r["score"]

    study.optimize(objective, n_trials=trials)
    best = [study.best_params[f"g_{f}"] for f in fs.features]
    return {
        "method": base.method,
        "features": list(fs.features),
        "best_gains": best,
        "default_gains": list(fs.gains),
        "train_score": float(study.best_value),
        "held_out": {
            "best": evaluate_gains(best, test, base),
            "default": evaluate_gains(fs.gains, test, base),
        },  # fmt: skip
        "trials": trials,
        "n_train": n_train,
        "n_test": n_test,
        "seed": seed,
        "config": asdict(base),
    }
