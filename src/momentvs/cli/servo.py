"""``momentvs servo sim``/``live``, ``momentvs compare`` and ``momentvs tune gains`` (5.6, 3.3).

Poses are the camera's in the world frame as the thesis prints them (x, y, z mm; rx, ry, rz
deg, R = Rx Ry Rz), the target on the table at (307.5 mm, 0, 0). Bad input exits 2 with one
line ``error: ...``. Progress bars go to stderr, so ``--json`` output on stdout stays clean.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import typer

from momentvs.cli.common import fail as _fail
from momentvs.cli.common import sub_app
from momentvs.errors import InputError
from momentvs.setup.lab import DESIRED_MM_DEG, POSES_MM_DEG

__all__ = ["LiveOptions", "compare_command", "run_live", "servo_app", "tune_app"]

servo_app = sub_app("Servo the simulated arm or free camera with a feature set (thesis 5.6).")
tune_app = sub_app("Tune controller gains on simulated runs.")


def _numbers(text: str, what: str, counts=None) -> tuple[float, ...]:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{what} must be comma-separated numbers, got {text!r}") from None
    if counts is not None and len(vals) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise InputError(f"{what} needs {want} comma-separated numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"{what} must be finite numbers, got {text!r}")
    return vals


def _names(text: str, what: str) -> list[str]:
    names = [p.strip() for p in str(text).split(",") if p.strip()]
    if not names:
        raise InputError(f"{what} is empty")
    return names


def _model_dirs(text: str | None):
    """``--function-models DIR_X,DIR_Y`` -> (DIR_X, DIR_Y), or None."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise InputError(f"--function-models needs DIR_X,DIR_Y, got {text!r}")
    return tuple(parts)


def _gains(text: str | None) -> dict:
    """``--gains``: None (the set's defaults), ``tuned`` (the shipped tuned gains, with their
    interaction and plane unless given) or numbers -> SimConfig fields."""
    if text is None:
        return {"gains": None}
    if text.strip().lower() == "tuned":
        return {"gains": None, "tuned": True}
    return {"gains": _numbers(text, "--gains")}


_DESIRED_TEXT = ",".join(f"{v:g}" for v in DESIRED_MM_DEG)  # 307.5,0,300,180,0,0
_GAINS_HELP = "one gain or one per feature (1/s), or 'tuned' (momentvs tune gains, shipped)"
_PLANE_HELP = "plane of L: desired, dnn (estimated from the moments) or true (simulator)"
_MOMENTS_HELP = "image moments: coverage (sub-pixel, from edge colours) or binary (thesis mask)"


def _base_config(**kw):
    from momentvs.experiments.runs import SimConfig

    if isinstance(kw.get("gains"), str) or kw.get("gains") is None:
        kw.update(_gains(kw.get("gains")))
    cfg = SimConfig(**kw)
    cfg.check()
    return cfg


def _progress(total: int, label: str, quiet: bool = False):
    """A rich progress bar on stderr: returns (context manager, advance callback)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    prog = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[item]}"),
        console=Console(stderr=True),
        disable=quiet,
        transient=False,
    )
    task = prog.add_task(label, total=total, item="")

    def advance(item: str) -> None:
        prog.update(task, advance=1, item=item)

    return prog, advance


_METHOD_HELP = "liu, tahri, chaumette, pbvs, dnn or function"
_FRAMES_HELP = "render: RGB frames through the image pipeline; exact: exact moments, no pixels"


@servo_app.command("sim")
def sim_command(
    method: str = typer.Option("liu", "--method", help=_METHOD_HELP),
    initial: str = typer.Option(None, "--initial", help="x,y,z,rx,ry,rz (mm, deg)"),
    pose: str = typer.Option(None, "--pose", help="Table 5.10 initial pose A..E"),
    desired: str = typer.Option(
        _DESIRED_TEXT, "--desired", help="desired pose x,y,z,rx,ry,rz (mm, deg)"
    ),
    duration: float = typer.Option(100.0, "--duration", help="seconds"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    camera: str = typer.Option("d415-640x480", "--camera", help="camera preset"),
    target: str = typer.Option("pin", "--target", help="target name or JSON file"),
    profile: str = typer.Option("clean", "--profile", help="clean or realistic frames"),
    robot: str = typer.Option("denso", "--robot", help="denso (simulated arm) or free camera"),
    frames: str = typer.Option("render", "--frames", help=_FRAMES_HELP),
    exact: bool = typer.Option(False, "--exact", help="same as --frames exact"),
    gains: str = typer.Option(None, "--gains", help=_GAINS_HELP),
    seed: int = typer.Option(0, "--seed", help="seed of the realistic profile"),
    interaction: str = typer.Option(
        None, "--interaction", help="current, desired or mean L (default: the set's)"
    ),
    plane: str = typer.Option(None, "--plane", help=_PLANE_HELP),
    moments: str = typer.Option("coverage", "--moments", help=_MOMENTS_HELP),
    function_models: str = typer.Option(
        None, "--function-models", help="method function: DIR_X,DIR_Y of `train function`"
    ),
    out: Path = typer.Option(None, "--out", help="folder for PNGs, the CSV log and JSON"),
    as_json: bool = typer.Option(False, "--json", help="print the summary as one JSON object"),
) -> None:
    """Simulate one servo run and print its summary.

    --json prints {"method", "converged", "time_to_converge_s", "final_error": {"x_mm", ...},
    "metrics": {"pose_error": {dof: {"rms", "max", "std"}}, "velocity": {...}},
    "path_length_ratio", "iterations", "stop_reason", ...}. Velocity metrics are the camera
    screw in mm/s and rad/s; pose errors desired - current in mm and deg.
    """
    from momentvs.experiments.runs import run_sim, write_run_outputs

    try:
        if (initial is None) == (pose is None):
            raise InputError("give exactly one of --initial x,y,z,rx,ry,rz or --pose A..E")
        if pose is not None:
            key = pose.strip().upper()
            if key not in POSES_MM_DEG:
                raise InputError(f"unknown --pose {pose!r}; known: {', '.join(POSES_MM_DEG)}")
            init, label = POSES_MM_DEG[key], f"{method} {key}"
        else:
            init, label = _numbers(initial, "--initial", (6,)), method
        cfg = _base_config(
            method=method, initial=tuple(init), desired=_numbers(desired, "--desired", (6,)),
            duration_s=duration, rate_hz=rate, camera=camera, target=target, profile=profile,
            robot=robot, frames="exact" if exact else frames,
            gains=gains, seed=seed, label=label, interaction=interaction, plane=plane,
            moments=moments, function_models=_model_dirs(function_models),
        )  # fmt: skip
        res = run_sim(cfg)
        files = write_run_outputs(res, out) if out is not None else []
    except InputError as exc:
        _fail(exc)
    s = res.summary
    if as_json:
        sys.stdout.write(json.dumps(s) + "\n")
        return
    fe = s["final_error"]
    typer.echo(
        f"{s['method']} from {tuple(round(v, 2) for v in cfg.initial)} ({cfg.robot}, "
        f"{cfg.frames}, {cfg.profile}): "
        + ("converged" if s["converged"] else "did not converge")
        + (f" at {s['time_to_converge_s']:.2f} s" if s["time_to_converge_s"] is not None else "")
    )
    typer.echo("final error: " + ", ".join(f"{k} {v:+.3f}" for k, v in fe.items()))
    typer.echo(
        f"stop: {s['stop_reason']} ({s['stop_detail']}); {s['iterations']} iterations, "
        f"path length ratio {s['path_length_ratio']:.3f}, wall {s['wall_time_s']:.2f} s"
    )
    for f in files:
        typer.echo(f"wrote {f}")


def _print_compare(result: dict, methods, poses) -> None:
    from rich.console import Console
    from rich.table import Table

    from momentvs.experiments.runs import _fmt

    console = Console(width=max(Console().width, 60 + 12 * len(methods)))
    for p in poses:
        t = Table(title=f"Initial pose {p} (Tables 5.12-5.14 layout)", title_justify="left")
        for c in ("data", "dof", "stat", *methods, "thesis Liu"):
            t.add_column(c, justify="right" if c not in ("data", "dof", "stat") else "left")
        for r in result["tables"][p]:
            t.add_row(
                r["data"] if r["stat"] == "rms" else "",
                r["dof"] if r["stat"] == "rms" else "",
                r["stat"],
                *(_fmt(r["ours"].get(m)) for m in methods),
                _fmt(r["thesis_liu"]),
            )
        console.print(t)
        for m in methods:
            s = result["runs"][p][m]
            if "error" in s:
                console.print(f"  {m}: not run: {s['error']}")
            else:
                ttc = s["time_to_converge_s"]
                console.print(
                    f"  {m}: converged={s['converged']}"
                    + (f" at {ttc:.1f} s" if ttc is not None else "")
                    + f", stop {s['stop_reason']}, path ratio {s['path_length_ratio']:.2f}"
                )


def compare_command(
    methods: str = typer.Option("liu,tahri,chaumette,pbvs", "--methods", help=_METHOD_HELP),
    poses: str = typer.Option("A,B,C,D,E", "--poses", help="Table 5.10 poses"),
    out: Path = typer.Option(None, "--out", help="folder for figures and report.md"),
    random: int = typer.Option(0, "--random", help="Monte-Carlo: N random initial poses"),
    seed: int = typer.Option(0, "--seed", help="seed of the random poses"),
    duration: float = typer.Option(100.0, "--duration", help="seconds per run"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    camera: str = typer.Option("d415-640x480", "--camera", help="camera preset"),
    target: str = typer.Option("pin", "--target", help="target name or JSON file"),
    profile: str = typer.Option("clean", "--profile", help="clean or realistic frames"),
    robot: str = typer.Option("denso", "--robot", help="denso or free"),
    frames: str = typer.Option("render", "--frames", help=_FRAMES_HELP),
    exact: bool = typer.Option(False, "--exact", help="same as --frames exact"),
    interaction: str = typer.Option(
        None, "--interaction", help="current, desired or mean L (default: each set's)"
    ),
    plane: str = typer.Option(None, "--plane", help=_PLANE_HELP + " (default: each set's)"),
    moments: str = typer.Option("coverage", "--moments", help=_MOMENTS_HELP),
    gains: str = typer.Option(
        "default", "--gains", help="default (each set's) or tuned (momentvs tune gains, shipped)"
    ),
    tables: Path = typer.Option(
        None, "--thesis-tables", help="thesis_tables.json (default: the shipped copy)"
    ),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Run methods from the Table 5.10 poses (or N random ones) and compare them.

    Prints Tables 5.12-5.14-shaped tables with the thesis' Liu figures beside ours; with --out
    writes every run's figures, CSV and JSON, trajectory comparisons and report.md. With
    --random N: the success rate (Wilson 95 % interval), median time to converge and final
    error per method over N poses of the Table 3.2 distribution.
    """
    from momentvs.experiments.runs import compare, monte_carlo
    from momentvs.setup.reference import servo_metrics

    try:
        ms = _names(methods, "--methods")
        ps = [p.upper() for p in _names(poses, "--poses")]
        if random < 0:
            raise InputError(f"--random must be >= 0, got {random}")
        if gains not in ("default", "tuned"):
            raise InputError(f"--gains must be default or tuned, got {gains!r}")
        base = _base_config(
            method=ms[0], duration_s=duration, rate_hz=rate, camera=camera, target=target,
            profile=profile, robot=robot, frames="exact" if exact else frames,
            interaction=interaction, plane=plane, tuned=gains == "tuned", moments=moments,
        )  # fmt: skip
        from momentvs.servo.feature_sets import FEATURE_SETS

        for m in ms:
            if m not in FEATURE_SETS:
                raise InputError(f"unknown method {m!r}; known: {', '.join(FEATURE_SETS)}")
        for p in ps:
            if p not in POSES_MM_DEG:
                raise InputError(f"unknown pose {p!r}; known: {', '.join(POSES_MM_DEG)}")
        th = servo_metrics(tables)
        total = len(ms) * (random if random else len(ps))
        prog, advance = _progress(total, "monte-carlo" if random else "compare")
        with prog:
            if random:
                result = monte_carlo(ms, random, seed, base, progress=advance)
            else:
                result = compare(ms, ps, base, out, th, progress=advance)
        if random and out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "monte_carlo.json").write_text(json.dumps(result, indent=1) + "\n")
            (out / "report.md").write_text(_monte_carlo_markdown(result))
    except InputError as exc:
        _fail(exc)
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
        return
    if random:
        typer.echo(_monte_carlo_markdown(result))
    else:
        _print_compare(result, ms, ps)
        if out is not None:
            typer.echo(f"wrote {result['report']}")


def _monte_carlo_markdown(result: dict) -> str:
    c = result["config"]
    lines = [
        f"# Monte-Carlo: {result['n']} random initial poses (Table 3.2), seed {result['seed']}",
        "",
        f"Robot `{c['robot']}`, frames `{c['frames']}`, profile `{c['profile']}`, "
        f"{c['duration_s']:g} s at {c['rate_hz']:g} Hz. Success: within 1 cm and 3 deg at the end.",
        "",
        "| method | runs | converged | success (95 % Wilson) | median t_conv (s) | "
        "median final error (mm, deg) | stops |",
        "|---|---|---|---|---|---|---|",
    ]
    for m, r in result["methods"].items():
        rate = "n/a" if r["success_rate"] is None else f"{100 * r['success_rate']:.0f} %"
        lo, hi = r["success_ci95"]
        ttc = r["median_time_to_converge_s"]
        fe = (
            "n/a"
            if r["median_final_error_mm"] is None
            else f"{r['median_final_error_mm']:.2f}, {r['median_final_error_deg']:.2f}"
        )
        unr = f" (+{r['unreachable']} unreachable)" if r["unreachable"] else ""
        stops = ", ".join(f"{k} {v}" for k, v in r["stop_reasons"].items())
        lines.append(
            f"| {m} | {r['runs']}{unr} | {r['converged']} | {rate} [{100 * lo:.0f}, "
            f"{100 * hi:.0f}] % | {'n/a' if ttc is None else f'{ttc:.1f}'} | {fe} | {stops} |"
        )
    return "\n".join(lines) + "\n"


@tune_app.command("gains")
def tune_gains_command(
    method: str = typer.Option("liu", "--method", help=_METHOD_HELP),
    trials: int = typer.Option(30, "--trials", help="Optuna trials"),
    train: int = typer.Option(8, "--train", help="training poses (random, Table 3.2)"),
    test: int = typer.Option(8, "--test", help="held-out poses"),
    seed: int = typer.Option(0, "--seed", help="seed of poses and sampler"),
    duration: float = typer.Option(30.0, "--duration", help="seconds per run"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    robot: str = typer.Option("free", "--robot", help="denso or free"),
    frames: str = typer.Option("exact", "--frames", help=_FRAMES_HELP),
    profile: str = typer.Option("clean", "--profile", help="clean or realistic frames"),
    low: float = typer.Option(0.05, "--low", help="lowest gain (1/s)"),
    high: float = typer.Option(2.0, "--high", help="highest gain (1/s)"),
    interaction: str = typer.Option(
        None, "--interaction", help="current, desired or mean L (default: the set's)"
    ),
    plane: str = typer.Option(None, "--plane", help=_PLANE_HELP),
    out: Path = typer.Option(None, "--out", help="write tune.json here"),
    save_tuned: Path = typer.Option(
        None, "--save-tuned", help="merge the best gains into this tuned-gains JSON file"
    ),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Search per-feature gains on training poses (Optuna TPE); report on held-out poses.

    --save-tuned FILE merges the result (gains, interaction, plane, held-out figures) into a
    tuned-gains file; the package's own (``momentvs/data/tuned_gains.json``) is what
    ``--gains tuned`` of ``servo sim`` and ``compare`` reads.
    """
    from momentvs.experiments.runs import save_tuned as write_tuned
    from momentvs.experiments.runs import tune_gains

    try:
        base = _base_config(
            method=method, duration_s=duration, rate_hz=rate, robot=robot, frames=frames,
            profile=profile, interaction=interaction, plane=plane,
        )  # fmt: skip
        prog, advance = _progress(trials, f"tune {method}")
        with prog:
            res = tune_gains(base, trials, train, test, seed, (low, high), progress=advance)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "tune.json").write_text(json.dumps(res, indent=1) + "\n")
        if save_tuned is not None:
            write_tuned(res, save_tuned)
    except InputError as exc:
        _fail(exc)
    if as_json:
        sys.stdout.write(json.dumps(res) + "\n")
        return
    typer.echo(f"best gains ({', '.join(res['features'])}): "
               + ", ".join(f"{g:.4g}" for g in res["best_gains"]))  # fmt: skip
    for k in ("best", "default"):
        h = res["held_out"][k]
        ttc = h["median_time_to_converge_s"]
        lo, hi = h["success_ci95"]
        typer.echo(
            f"held-out ({k} gains): {h['converged']}/{h['runs']} converged "
            f"[{100 * lo:.0f}, {100 * hi:.0f}] %, median t_conv "
            + ("n/a" if ttc is None else f"{ttc:.2f} s")
            + f", score {h['score']:.2f}"
        )


# ---------------------------------------------------------------------------------------------
# servo live (thesis 3.3): camera frames in, commands out, in real time


@dataclass
class LiveOptions:
    """Options of ``momentvs servo live`` (SI except the mm/deg pose arguments).

    ``camera``: realsense, opencv:N, frames:PATH or sim; ``robot``: udp://HOST:PORT, sim or
    robodk; ``initial`` (mm, deg) None starts where the robot is (sim: pose A); ``speed`` runs
    the loop clock K times faster than real time.
    """

    camera: str = "sim"
    robot: str = "sim"
    method: str = "liu"
    initial: tuple[float, ...] | None = None
    desired: tuple[float, ...] = DESIRED_MM_DEG
    duration_s: float = 30.0
    rate_hz: float = 30.0
    speed: float = 1.0
    dry_run: bool = False
    intrinsics: str = "d415-640x480"
    target: str = "pin"
    profile: str = "clean"
    seed: int = 0
    gains: tuple[float, ...] | None = None
    tuned: bool = False  # gains, interaction, plane from the shipped tuned-gains file
    interaction: str | None = None
    plane: str | None = None  # desired or dnn (None: the set's default)
    moments: str = "coverage"  # the pipeline's step 6: coverage or binary (thesis)
    max_linear: float = 0.1
    max_angular: float = 0.5
    command: str = "joint"
    framed: bool = False
    state: str = "q,qd"
    local: str = "127.0.0.1:0"
    stall_timeout_s: float = 0.5
    max_invalid_frames: int = 0
    connect_timeout_s: float = 2.0
    state_timeout_s: float = 0.5
    stop_converged_s: float | None = None
    preview: bool = False
    status: bool = True
    fps: int = 30
    exposure: int = 156
    white_balance: float = 4600.0
    label: str = ""


_STAGES = ("capture", "features", "control", "send", "frame_to_datagram")


class _Timing:
    """Per-tick wall times [s] of the live loop's stages (thesis 3.3.3: PC 2's budget)."""

    def __init__(self):
        self.rows: list[list[float]] = []  # wall, capture, features, control, send, f2d, |e|
        self.frame_at = self.law_at = self.law_done = math.nan
        self.e_norm = math.nan

    def tick(self, wall: float, capture: float, frame_at: float) -> None:
        self.rows.append([wall, capture, math.nan, math.nan, math.nan, math.nan, math.nan])
        self.frame_at, self.law_at, self.law_done = frame_at, math.nan, math.nan

    def law(self, t0: float, t1: float, e) -> None:
        if self.rows:
            r = self.rows[-1]
            r[2], r[3] = t0 - self.frame_at, t1 - t0
            r[6] = float(np.linalg.norm(e))
            self.law_done, self.e_norm = t1, r[6]

    def sent(self, t_sent: float) -> None:
        if self.rows and math.isfinite(self.law_done):
            r = self.rows[-1]
            r[4], r[5] = t_sent - self.law_done, t_sent - self.frame_at
            self.law_done = math.nan

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float).reshape(-1, 7)

    def medians_ms(self, last: int | None = None) -> dict:
        a = self.array()
        if last:
            a = a[-last:]
        out = {}
        for i, name in enumerate(_STAGES, start=1):
            col = a[:, i][np.isfinite(a[:, i])] if len(a) else np.empty(0)
            out[name] = float(np.median(col) * 1e3) if col.size else None
        return out

    def summary(self) -> dict:
        a = self.array()
        out = {}
        for i, name in enumerate(_STAGES, start=1):
            col = a[:, i][np.isfinite(a[:, i])] if len(a) else np.empty(0)
            out[name] = (
                {"median": float(np.median(col) * 1e3), "p95": float(np.percentile(col, 95) * 1e3),
                 "max": float(col.max() * 1e3), "n": int(col.size)}
                if col.size else None
            )  # fmt: skip
        return out

    def to_csv(self, path: Path) -> Path:
        import csv

        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["tick", "wall_s", *(f"{s}_ms" for s in _STAGES), "feature_error_norm"])
            a = self.array()
            w0 = a[0, 0] if len(a) else 0.0
            for k, r in enumerate(a):
                w.writerow([k, f"{r[0] - w0:.6f}", *(f"{x * 1e3:.4f}" for x in r[1:6]),
                            f"{r[6]:.6g}"])  # fmt: skip
        return path


class _TimedLaw:
    """The control law, timing its call and keeping the feature error for the status line."""

    def __init__(self, law, timing: _Timing):
        self._law, self._timing = law, timing

    def velocity(self, e, L, L_star):
        import time

        t0 = time.perf_counter()
        v = self._law.velocity(e, L, L_star)
        self._timing.law(t0, time.perf_counter(), e)
        return v

    def __getattr__(self, name):
        return getattr(self._law, name)


class _TimedRobot:
    """A robot adapter, noting when each command went out (``last_sent_at`` or step's end)."""

    def __init__(self, robot, timing: _Timing):
        self.robot, self._timing = robot, timing

    def state(self):
        return self.robot.state()

    def step(self, v_cam, dt):
        import time

        st = self.robot.step(v_cam, dt)
        sent = getattr(self.robot, "last_sent_at", None)
        self._timing.sent(sent if sent is not None else time.perf_counter())
        return st

    def stop(self):
        return self.robot.stop()


class _DryRobot:
    """A dry run of an in-process robot: commands computed, nothing moves (t from the clock)."""

    def __init__(self, robot, clock):
        self.robot, self.clock = robot, clock
        self.last_sent_at = None
        self.model = getattr(robot, "robot", None) or getattr(robot, "model", None)

    def state(self):
        from dataclasses import replace

        return replace(self.robot.state(), t=self.clock())

    def step(self, v_cam, dt):
        import time

        st = self.state()
        if self.model is not None and st.q is not None:
            from momentvs.robot import camera_to_joint_velocity

            camera_to_joint_velocity(self.model, st.q, v_cam)  # computed, not sent
        self.last_sent_at = time.perf_counter()
        return st

    def stop(self):
        return self.state()


class _Pacer:
    """The frame source of the live loop: paces ticks on the (``--speed``) clock, times the
    capture, checks the stop flag (Ctrl-C, preview 'q'), draws the status line and preview."""

    def __init__(self, source, clock, period, timing, *, status=True, preview=False, link=None):
        self.source, self.clock, self.period, self.timing = source, clock, period, timing
        self.status, self.preview, self.link = status, preview, link
        self.stop_cause: str | None = None
        self._k = 0
        self._t0: float | None = None
        self._last_status = -math.inf
        self._tty = sys.stderr.isatty()
        self._wall_hist: list[float] = []

    def request_stop(self, cause: str) -> None:
        self.stop_cause = cause

    def __call__(self):
        import time

        if self._t0 is None:
            self._t0 = self.clock()
        due = self._t0 + self._k * self.period
        if self.clock() > due + self.period:  # behind: do not try to catch up
            self._t0 += self.clock() - due
            due = self.clock()
        self.clock.sleep_until(due)
        self._k += 1
        if self.stop_cause is not None:
            raise StopIteration
        w0 = time.perf_counter()
        frame = self.source()
        w1 = time.perf_counter()
        self.timing.tick(w0, w1 - w0, w1)
        self._wall_hist.append(w0)
        if self.preview and frame is not None and frame.image is not None:
            self._show(frame.image)
        if self.status and w1 - self._last_status >= (0.25 if self._tty else 1.0):
            self._last_status = w1
            self._print_status()
        return frame

    def _show(self, rgb) -> None:
        import cv2

        try:
            cv2.imshow("momentvs servo live", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            key = cv2.waitKey(1) & 0xFF
        except cv2.error as exc:
            typer.echo(f"warning: preview disabled ({str(exc).splitlines()[0]})", err=True)
            self.preview = False
            return
        if key in (ord("q"), 27):
            self.request_stop("preview closed")

    def status_line(self) -> str:
        h = self._wall_hist[-31:]
        rate = (len(h) - 1) / (h[-1] - h[0]) if len(h) > 1 and h[-1] > h[0] else float("nan")
        m = self.timing.medians_ms(last=30)
        lat = " ".join(
            f"{k.replace('frame_to_datagram', 'f2d')} {'-' if v is None else f'{v:.2f}'}"
            for k, v in m.items()
        )
        line = (f"t {self.clock():7.2f} s | {rate:6.1f} Hz | ms: {lat} | "
                f"|e| {self.timing.e_norm:.4g}")  # fmt: skip
        if self.link is not None:
            s = self.link.stats
            line += f" | tx {s.sent} rx {s.accepted} bad {sum(s.rejected.values())}"
            if self.link.framed:
                line += f" lost {s.lost}"
        return line

    def _print_status(self) -> None:
        line = self.status_line()
        sys.stderr.write(("\r" + line + "\x1b[K") if self._tty else line + "\n")
        sys.stderr.flush()

    def finish(self) -> None:
        if self.status and self._tty:
            sys.stderr.write("\n")
        if self.preview:
            import cv2

            try:
                cv2.destroyAllWindows()
            except cv2.error:
                pass


def _display_available() -> bool:
    import os

    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _make_robot(opts: LiveOptions, clock, model):
    """(adapter, link or None, q_start or None) of ``opts.robot``."""
    from momentvs.geometry import pose_from_thesis
    from momentvs.robot import solve_ik
    from momentvs.servo.loop import SimDensoAdapter

    spec = opts.robot.strip()
    q_start = None
    if opts.initial is not None or spec == "sim":
        init = opts.initial if opts.initial is not None else POSES_MM_DEG["A"]
        ik = solve_ik(model, pose_from_thesis(*init))
        if not ik.reachable:
            raise InputError(
                f"initial pose {tuple(round(v, 2) for v in init)} (mm, deg) is unreachable by "
                f"the Denso within its joint limits (best residual {ik.error_m * 1e3:.3g} mm)"
            )
        q_start = ik.q
    if spec == "sim":
        robot = SimDensoAdapter(model, q_start)
        return (_DryRobot(robot, clock) if opts.dry_run else robot), None, None
    if spec == "robodk":
        from momentvs.io.robodk import RoboDKRobot

        robot = RoboDKRobot(model=model)
        if q_start is not None:
            raise InputError("--pose/--initial with --robot robodk: place the robot in RoboDK")
        return (_DryRobot(robot, clock) if opts.dry_run else robot), None, None
    if spec.startswith("udp://"):
        from momentvs.io.udp_robot import UDPRobot

        robot = UDPRobot(spec, local=opts.local, model=model, command=opts.command,
                         framed=opts.framed, state=opts.state, clock=clock,
                         state_timeout_s=opts.state_timeout_s, dry_run=opts.dry_run)  # fmt: skip
        return robot, robot.link, q_start
    raise InputError(f"unknown --robot {spec!r}; known: udp://HOST:PORT, sim, robodk")


def run_live(opts: LiveOptions, source_factory=None, on_ready=None) -> dict:
    """Run ``servo live``; returns ``{"summary", "log", "timing", "link"}``.

    ``source_factory(robot, intrinsics, clock)`` replaces the ``--camera`` source (tests);
    ``on_ready(pacer)`` is called before the loop starts. The loop stops safely (zero
    velocity) on Ctrl-C, target loss, a stalled or failing camera, a robot fault, or the end.
    """
    import signal
    import threading
    from dataclasses import replace

    from momentvs.camera import camera_preset
    from momentvs.experiments.runs import SimConfig, _reference, plane_mode, summarize, with_tuned
    from momentvs.geometry import pose_from_thesis, pose_to_thesis
    from momentvs.io.cameras import GuardedSource, open_camera
    from momentvs.io.udp import SimClock
    from momentvs.robot import vp6242
    from momentvs.servo.feature_sets import DNNPlaneEstimator, PBVSFeatureSet, get_feature_set
    from momentvs.servo.law import IBVSLaw
    from momentvs.servo.loop import ServoLoop, StopReason
    from momentvs.sim.targets import load_target
    from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

    init = opts.initial or POSES_MM_DEG["A"]
    cfg = SimConfig(method=opts.method, initial=init, desired=opts.desired,
                    duration_s=opts.duration_s, rate_hz=opts.rate_hz, camera=opts.intrinsics,
                    target=opts.target, profile=opts.profile, frames="render",
                    gains=opts.gains, seed=opts.seed, max_linear=opts.max_linear,
                    max_angular=opts.max_angular, interaction=opts.interaction,
                    plane=opts.plane, tuned=opts.tuned, moments=opts.moments)  # fmt: skip
    cfg.check()
    if cfg.tuned:
        cfg = with_tuned(cfg)
    if not (opts.speed > 0 and math.isfinite(opts.speed)):
        raise InputError(f"--speed must be a positive number, got {opts.speed}")
    plane = plane_mode(get_feature_set(opts.method), cfg.plane)
    if plane == "true":
        raise InputError("--plane true needs the simulator's exact plane; live runs take "
                         "desired or dnn")  # fmt: skip
    fs = get_feature_set(opts.method, "desired" if plane == "desired" else "estimated")
    if isinstance(fs, PBVSFeatureSet) and opts.camera != "sim" and source_factory is None:
        raise InputError("pbvs needs the target's outline points, which only --camera sim gives")
    clock = SimClock(opts.speed)
    model = vp6242()
    target = load_target(opts.target)
    K0 = camera_preset(opts.intrinsics)
    timing = _Timing()
    robot, link, q_start = _make_robot(opts, clock, model)
    source = pacer = None
    old_handler = None
    try:
        if link is not None:
            robot.connect(opts.connect_timeout_s)
            if q_start is not None:
                if opts.dry_run:
                    raise InputError("a dry run sends nothing, so it cannot move the robot to "
                                     "--pose/--initial; leave them out")  # fmt: skip
                typer.echo("moving the robot to the initial pose ...", err=True)
                robot.move_to(q_start, rate_hz=opts.rate_hz)
        if source_factory is not None:
            raw = source_factory(robot, K0, clock)
        else:
            raw = open_camera(opts.camera, robot=robot, intrinsics=K0, clock=clock,
                              target=target, profile=opts.profile, seed=opts.seed, fps=opts.fps,
                              exposure=opts.exposure, white_balance=opts.white_balance)  # fmt: skip
        K = getattr(raw, "intrinsics", None) or K0
        source = GuardedSource(raw, K)
        Td = pose_from_thesis(*opts.desired)
        ref, _ = _reference(fs, replace(cfg, frames="render"), Td, K, target)
        gains = fs.gains if cfg.gains is None else cfg.gains
        if len(gains) == 1:
            gains = gains * len(fs.features)
        law = IBVSLaw(gains, cfg.interaction or fs.interaction, angles=fs.angles,
                      max_linear=opts.max_linear, max_angular=opts.max_angular)  # fmt: skip
        preview = opts.preview and _display_available()
        if opts.preview and not preview:
            typer.echo("warning: no display; running without the preview window", err=True)
        period = 1.0 / opts.rate_hz
        pacer = _Pacer(source, clock, period, timing, status=opts.status, preview=preview,
                       link=link)  # fmt: skip
        loop = ServoLoop(
            pacer, fs, ref, _TimedLaw(law, timing), _TimedRobot(robot, timing),
            ImagePipeline(PipelineConfig.for_target(target, moments=cfg.moments), K),
            rate_hz=opts.rate_hz,
            stall_timeout_s=opts.stall_timeout_s, max_invalid_frames=opts.max_invalid_frames,
            T_desired=Td, object_points=target.outline_points(),
            stop_on_converged=None if opts.stop_converged_s is None
            else (10.0, 3.0, opts.stop_converged_s),
            plane_estimator=DNNPlaneEstimator() if plane == "dnn" else None,
        )  # fmt: skip
        if threading.current_thread() is threading.main_thread():

            def on_sigint(signum, frame):
                if pacer.stop_cause is not None:  # second Ctrl-C: give up at once
                    raise KeyboardInterrupt
                pacer.request_stop("interrupted (Ctrl-C)")

            old_handler = signal.signal(signal.SIGINT, on_sigint)
        if link is not None:  # fresh state after the set-up (its age would read as a fault)
            robot.connect(opts.connect_timeout_s)
        if on_ready is not None:
            on_ready(pacer)
        log = loop.run(opts.duration_s)
    except BaseException:
        try:  # whatever happened, the robot gets zero velocity
            robot.stop()
        except Exception:
            pass
        raise
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
        if pacer is not None:
            pacer.finish()
        if source is not None:
            source.close()
        if link is not None:
            robot.close()
    initial = opts.initial or tuple(float(x) for x in pose_to_thesis(log.T_world_cam[0]))
    summary = summarize(log, replace(cfg, initial=initial, robot=opts.robot,
                                     frames=opts.camera, label=opts.label))  # fmt: skip
    if source.fault is not None:
        summary["stop_reason"] = StopReason.BAD_FRAME.value
        summary["stop_detail"] = source.fault
    elif pacer.stop_cause is not None:
        summary["stop_reason"] = StopReason.INTERRUPTED.value
        summary["stop_detail"] = pacer.stop_cause
    a = timing.array()
    wall = a[-1, 0] - a[0, 0] if len(a) > 1 else math.nan
    summary["live"] = {
        "camera": opts.camera,
        "speed": opts.speed,
        "dry_run": opts.dry_run,
        "rate_hz_wall": float((len(a) - 1) / wall) if wall and wall > 0 else None,
        "latency_ms": timing.summary(),
        "link": None if link is None else link.stats.as_dict(),
        "frames_without_target": int(np.sum(log.verdict != "ok")) - 1,
    }
    return {"summary": summary, "log": log, "timing": timing, "link": link}


def _write_live(res: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = [res["log"].to_csv(out / "log.csv"), res["timing"].to_csv(out / "timing.csv")]
    p = out / "summary.json"
    p.write_text(json.dumps(res["summary"], indent=1) + "\n")
    return files + [p]


@servo_app.command("live")
def live_command(
    camera: str = typer.Option("sim", "--camera", help="realsense, opencv:N, frames:PATH or sim"),
    robot: str = typer.Option("sim", "--robot", help="udp://HOST:PORT, sim or robodk"),
    method: str = typer.Option("liu", "--method", help=_METHOD_HELP),
    pose: str = typer.Option(None, "--pose", help="start at Table 5.10 pose A..E"),
    initial: str = typer.Option(None, "--initial", help="start at x,y,z,rx,ry,rz (mm, deg)"),
    desired: str = typer.Option(
        _DESIRED_TEXT, "--desired", help="desired pose x,y,z,rx,ry,rz (mm, deg)"
    ),
    duration: float = typer.Option(30.0, "--duration", help="seconds (loop clock)"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    speed: float = typer.Option(1.0, "--speed", help="loop clock, K times real time"),
    dry_run: bool = typer.Option(False, "--dry-run", help="compute commands, send nothing"),
    intrinsics: str = typer.Option("d415-640x480", "--intrinsics", help="camera preset"),
    target: str = typer.Option("pin", "--target", help="target name or JSON file"),
    profile: str = typer.Option("clean", "--profile", help="sim camera: clean or realistic"),
    gains: str = typer.Option(None, "--gains", help=_GAINS_HELP),
    interaction: str = typer.Option(None, "--interaction", help="current, desired or mean L"),
    plane: str = typer.Option(None, "--plane", help="plane of L: desired or dnn (estimated)"),
    moments: str = typer.Option("coverage", "--moments", help=_MOMENTS_HELP),
    command: str = typer.Option("joint", "--command", help="UDP: joint, cartesian or pose"),
    framed: bool = typer.Option(False, "--framed", help="UDP: framed datagrams (seq, CRC32)"),
    state: str = typer.Option("q,qd", "--state", help="UDP state layout: q, q,qd or t,q,qd"),
    local: str = typer.Option("127.0.0.1:0", "--local", help="UDP: HOST:PORT states arrive on"),
    state_timeout: float = typer.Option(0.5, "--state-timeout", help="UDP: s without a state"),
    connect_timeout: float = typer.Option(2.0, "--connect-timeout", help="UDP: first state (s)"),
    stall_timeout: float = typer.Option(0.5, "--stall-timeout", help="s without a new frame"),
    max_invalid: int = typer.Option(0, "--max-invalid", help="invalid frames tolerated"),
    stop_converged: float = typer.Option(
        None, "--stop-converged", help="stop once within 1 cm, 3 deg for this many s"
    ),
    preview: bool = typer.Option(False, "--preview", help="show frames (needs a display)"),
    quiet: bool = typer.Option(False, "--quiet", help="no status line"),
    fps: int = typer.Option(30, "--fps", help="camera frame rate (Hz)"),
    exposure: int = typer.Option(156, "--exposure", help="RealSense exposure (100 us units)"),
    white_balance: float = typer.Option(4600.0, "--white-balance", help="RealSense WB (K)"),
    out: Path = typer.Option(None, "--out", help="folder for log.csv, timing.csv, summary.json"),
    as_json: bool = typer.Option(False, "--json", help="print the summary as one JSON object"),
) -> None:
    """Servo live: camera frames in, robot commands out, in real time (thesis 3.3).

    A status line on stderr shows the loop rate, the median latency of each stage (capture,
    features, control, send, frame to datagram, ms) and the feature error. Ctrl-C, target
    loss, a stalled or failing camera or a robot fault stop the robot (zero velocity sent).
    --json prints the `servo sim` summary object, plus "live": rate, latencies, link counters.
    """

    try:
        if pose is not None and initial is not None:
            raise InputError("give at most one of --initial and --pose")
        init = None
        if pose is not None:
            key = pose.strip().upper()
            if key not in POSES_MM_DEG:
                raise InputError(f"unknown --pose {pose!r}; known: {', '.join(POSES_MM_DEG)}")
            init = POSES_MM_DEG[key]
        elif initial is not None:
            init = _numbers(initial, "--initial", (6,))
        if max_invalid < 0 or not stall_timeout > 0:
            raise InputError("need --stall-timeout > 0 and --max-invalid >= 0")
        opts = LiveOptions(
            camera=camera, robot=robot, method=method, initial=init,
            desired=_numbers(desired, "--desired", (6,)), duration_s=duration, rate_hz=rate,
            speed=speed, dry_run=dry_run, intrinsics=intrinsics, target=target, profile=profile,
            **_gains(gains), plane=plane, moments=moments,
            interaction=interaction, command=command, framed=framed, state=state, local=local,
            stall_timeout_s=stall_timeout, max_invalid_frames=max_invalid,
            state_timeout_s=state_timeout, connect_timeout_s=connect_timeout,
            stop_converged_s=stop_converged, preview=preview, status=not quiet, fps=fps,
            exposure=exposure, white_balance=white_balance, label=method,
        )  # fmt: skip
        res = run_live(opts)
        files = _write_live(res, out) if out is not None else []
    except InputError as exc:
        _fail(exc)
    s = res["summary"]
    if as_json:
        sys.stdout.write(json.dumps(s) + "\n")
        return
    lat = s["live"]["latency_ms"]["frame_to_datagram"]
    typer.echo(
        f"{s['method']} live ({camera} -> {robot}{', dry run' if dry_run else ''}): "
        + ("converged" if s["converged"] else "did not converge")
        + f"; stop: {s['stop_reason']} ({s['stop_detail']}); {s['iterations']} iterations"
        + ("" if lat is None else f"; frame->datagram median {lat['median']:.2f} ms")
    )
    typer.echo("final error: " + ", ".join(f"{k} {v:+.3f}" for k, v in s["final_error"].items()))
    for f in files:
        typer.echo(f"wrote {f}")
