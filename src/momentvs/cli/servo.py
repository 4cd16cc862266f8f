"""``momentvs servo sim``, ``momentvs compare`` and ``momentvs tune gains`` (thesis 5.6).

Poses are the camera's in the world frame as the thesis prints them (x, y, z mm; rx, ry, rz
deg, R = Rx Ry Rz), the target on the table at (307.5 mm, 0, 0). Bad input exits 2 with one
line ``error: ...``. Progress bars go to stderr, so ``--json`` output on stdout stays clean.
``servo live`` is :mod:`.live`; the experiments themselves are :mod:`momentvs.experiments`.
"""

from __future__ import annotations

import inspect
import json
import sys
from dataclasses import replace
from pathlib import Path

import typer

from momentvs.cli.common import (
    EXIT_STATUS_HELP,
    METHODS_HELP,
    camera_option,
    check_output_dir,
    check_output_file,
    check_viz_outputs,
    desired_option,
    fence_box_option,
    fence_fields,
    force_option,
    gains_fields,
    gains_option,
    initial_option,
    interaction_option,
    intrinsics_option,
    method_option,
    moments_option,
    name_list,
    numbers,
    plane_option,
    pose_key,
    profile_option,
    rerun_serve_option,
    robot_option,
    scene_of,
    seed_option,
    setup_option,
    standoff_option,
    sub_app,
    target_motion_option,
    target_option,
    tracking_estimator_option,
    tracking_option,
)
from momentvs.errors import InputError, check_number

__all__ = ["compare_command", "print_compare", "servo_app", "tune_app"]

servo_app = sub_app("Servo the simulated arm or free camera with a feature set (thesis 5.6).")
tune_app = sub_app("Tune controller gains on simulated runs.")


def _names(text: str, what: str) -> list[str]:
    names = list(name_list(text) or ())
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


def _base_config(**kw):
    from momentvs.experiments.runs import SimConfig

    if isinstance(kw.get("gains"), str) or kw.get("gains") is None:
        kw.update(gains_fields(kw.get("gains")))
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


_FRAMES_HELP = "render: RGB frames through the image pipeline; exact: exact moments, no pixels"


@servo_app.command("sim")
def sim_command(
    method: str = method_option(),
    initial: str = initial_option(),
    pose: str = typer.Option(
        None, "--pose", help="the set-up's named initial pose (thesis-lab: Table 5.10's A..E)"
    ),
    desired: str = desired_option(),
    duration: float = typer.Option(100.0, "--duration", help="seconds"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    setup: str = setup_option(),
    camera: str = camera_option(),
    intrinsics: str = intrinsics_option(),
    target: str = target_option(),
    profile: str = profile_option(),
    robot: str = robot_option(),
    frames: str = typer.Option("render", "--frames", help=_FRAMES_HELP),
    exact: bool = typer.Option(False, "--exact", help="same as --frames exact"),
    gains: str = gains_option(),
    seed: int = seed_option(0, "seed of the realistic profile (>= 0)"),
    interaction: str = interaction_option(),
    plane: str = plane_option(),
    moments: str = moments_option(),
    force: bool = force_option(),
    function_models: str = typer.Option(
        None, "--function-models", help="method function: DIR_X,DIR_Y of `train function`"
    ),
    offset: str = typer.Option(
        None,
        "--offset",
        parser=numbers("--offset", 6),
        help="start at the desired pose plus dx,dy,dz (mm, added),drx,dry,drz (deg, added)",
    ),
    target_motion: str = target_motion_option(),
    tracking: str = tracking_option(),
    tracking_estimator: str = tracking_estimator_option(),
    max_invalid: int = typer.Option(
        0, "--max-invalid", min=0, help="consecutive unreadable frames ridden out (zero velocity)"
    ),
    standoff: float = standoff_option(),
    fence_box: str = fence_box_option(),
    no_fence: bool = typer.Option(False, "--no-fence", help="no workspace fence"),
    out: Path = typer.Option(None, "--out", help="folder for PNGs, the CSV log and JSON"),
    rerun: Path = typer.Option(
        None, "--rerun", help="write a Rerun recording FILE.rrd (needs the viz extra)"
    ),
    rerun_serve: str = rerun_serve_option(),
    video: Path = typer.Option(
        None, "--video", help="write FILE.mp4: camera view with overlays beside the path"
    ),
    as_json: bool = typer.Option(False, "--json", help="print the summary as one JSON object"),
) -> None:
    """Simulate one servo run and print its summary.

    --json prints {"method", "converged", "time_to_converge_s", "final_error": {"x_mm", ...},
    "metrics": {"pose_error": {dof: {"rms", "max", "std"}}, "velocity": {...}},
    "path_length_ratio", "iterations", "stop_reason", ...}, and with a moving target
    (--target-motion, or the set-up's) "tracking": {"mode", "estimator", "motion",
    "steady_rms_mm", "steady_rms_deg", "captured", "time_to_capture_s"} (steady: the pose
    error to the moving desired pose over the run's second half; captured: the set-up's
    capture criterion held). Velocity metrics are the camera
    screw in mm/s and rad/s; pose errors desired - current in mm and deg. The run stops (stop
    reason fence) before a command would take the camera closer than --standoff to the
    target's plane or out of --fence-box. --video writes one frame per control step (the
    re-rendered camera view, W x H, beside an H x H trajectory panel); --rerun a recording
    to open with ``rerun FILE.rrd`` (camera views at 300 steps at most); --rerun-serve URL
    streams the same to a running viewer (``rerun``, then URL rerun+http://127.0.0.1:9876/proxy).
    """
    from momentvs.experiments.runs import run_sim, write_run_outputs
    from momentvs.servo.loop import exit_code

    if sum(x is not None for x in (initial, pose, offset)) != 1:
        raise InputError("give exactly one of --initial x,y,z,rx,ry,rz, --pose NAME (the "
                         "set-up's initial poses; thesis-lab: A..E) or --offset")  # fmt: skip
    if pose is not None:
        init, label = pose_key(pose, setup), f"{method} {pose.strip().upper()}"
    else:
        init, label = initial, method
    check_output_dir(out)
    check_viz_outputs(rerun, video, rerun_serve)
    cfg = _base_config(
        method=method, initial=None if init is None else tuple(init),
        offset=None if offset is None else tuple(offset),
        desired=None if desired is None else tuple(desired), target_motion=target_motion,
        tracking=tracking, tracking_estimator=tracking_estimator, max_invalid_frames=max_invalid,
        duration_s=duration, rate_hz=rate, setup=setup, camera=camera, intrinsics=intrinsics,
        target=target, profile=profile, robot=robot, frames="exact" if exact else frames,
        gains=gains, seed=seed, label=label, interaction=interaction, plane=plane,
        moments=moments, function_models=_model_dirs(function_models), force_model=force,
        **fence_fields(standoff, fence_box, not no_fence),
    )  # fmt: skip
    res = run_sim(cfg)
    files = write_run_outputs(res, out, rerun=rerun, video=video)
    if rerun_serve is not None:
        from momentvs.viz.rerun_log import write_rerun

        write_rerun(res, rerun_serve)
    s = res.summary
    code = exit_code(s["stop_reason"])
    if as_json:
        sys.stdout.write(json.dumps(s) + "\n")
        raise typer.Exit(code)
    fe = s["final_error"]
    typer.echo(
        f"{s['method']} from {tuple(round(v, 2) for v in cfg.initial)} ({cfg.robot_name}, "
        f"{cfg.frames}, {cfg.profile}): "
        + ("converged" if s["converged"] else "did not converge")
        + (f" at {s['time_to_converge_s']:.2f} s" if s["time_to_converge_s"] is not None else "")
    )
    typer.echo("final error: " + ", ".join(f"{k} {v:+.3f}" for k, v in fe.items()))
    if "tracking" in s:
        tr = s["tracking"]
        cap = (f"captured at {tr['time_to_capture_s']:.2f} s" if tr["captured"]
               else "not captured")  # fmt: skip
        typer.echo(f"tracking {tr['mode']} ({tr['estimator']}): steady error "
                   f"{tr['steady_rms_mm']:.3g} mm, {tr['steady_rms_deg']:.3g} deg RMS; "
                   f"{cap}")  # fmt: skip
    typer.echo(
        f"stop: {s['stop_reason']} ({s['stop_detail']}); {s['iterations']} iterations, "
        f"path length ratio {s['path_length_ratio']:.3f}, wall {s['wall_time_s']:.2f} s"
    )
    for f in files:
        typer.echo(f"wrote {f}")
    if rerun_serve is not None:
        typer.echo(f"streamed the recording to {rerun_serve}")
    raise typer.Exit(code)


sim_command.__doc__ = inspect.cleandoc(sim_command.__doc__) + "\n\n" + EXIT_STATUS_HELP


def print_compare(result: dict, methods, poses, console=None) -> None:
    """Tables 5.12-5.14-shaped tables (units, ours, the thesis' Liu and DNN) and one line a
    run: its convergence, final error and stop reason in words."""
    from rich.console import Console
    from rich.table import Table

    from momentvs.viz.cells import UNITS, run_sentence
    from momentvs.viz.cells import fmt_number as _fmt

    if console is None:
        console = Console(width=max(Console().width, 80 + 12 * len(methods)))
    for p in poses:
        t = Table(title=f"Initial pose {p} (Tables 5.12-5.14 layout)", title_justify="left")
        for c in ("data", "dof", "unit", "stat", *methods, "thesis Liu", "thesis DNN"):
            left = c in ("data", "dof", "unit", "stat")
            t.add_column(c, justify="left" if left else "right")
        for r in result["tables"][p]:
            first = r["stat"] == "rms"
            t.add_row(
                r["data"] if first else "",
                r["dof"] if first else "",
                UNITS[(r["data"], r["dof"])] if first else "",
                r["stat"],
                *(_fmt(r["ours"].get(m)) for m in methods),
                _fmt(r.get("thesis_liu")),
                _fmt(r.get("thesis_dnn")),
            )
        console.print(t)
        for m in methods:
            s = result["runs"][p][m]
            line = run_sentence(f"{m} from {p}", s)
            if "error" not in s:
                line += f", path ratio {s['path_length_ratio']:.2f}"
            console.print("  " + line, highlight=False)


def compare_command(
    methods: str = typer.Option("liu,tahri,chaumette,pbvs", "--methods", help=METHODS_HELP),
    poses: str = typer.Option(
        None, "--poses", help="the set-up's named initial poses (default all; thesis-lab: A..E)"
    ),
    out: Path = typer.Option(None, "--out", help="folder for figures and report.md"),
    random: int = typer.Option(0, "--random", help="Monte-Carlo: N random initial poses"),
    seed: int = seed_option(0, "seed of the random poses (>= 0)"),
    duration: float = typer.Option(100.0, "--duration", help="seconds per run"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    setup: str = setup_option(),
    camera: str = camera_option(),
    intrinsics: str = intrinsics_option(),
    target: str = target_option(),
    profile: str = profile_option(),
    robot: str = robot_option(),
    frames: str = typer.Option("render", "--frames", help=_FRAMES_HELP),
    exact: bool = typer.Option(False, "--exact", help="same as --frames exact"),
    interaction: str = interaction_option(),
    plane: str = plane_option(),
    moments: str = moments_option(),
    gains: str = typer.Option(
        "default", "--gains", help="default (each set's) or tuned (momentvs tune gains, shipped)"
    ),
    force: bool = force_option(),
    tables: Path = typer.Option(
        None, "--thesis-tables", help="thesis_tables.json (default: the shipped copy)"
    ),
    rerun: Path = typer.Option(
        None, "--rerun", help="write every run to one Rerun recording FILE.rrd (viz extra)"
    ),
    rerun_serve: str = rerun_serve_option(),
    workers: int = typer.Option(1, "--workers", help="run on K local processes (same results)"),
    dask: str = typer.Option(
        None, "--dask", help="run on the Dask cluster at tcp://HOST:PORT, or local (a local "
        "one of --workers processes); pip install 'momentvs[cluster]'",
    ),  # fmt: skip
    tracking: str = typer.Option(
        "none,feedforward",
        "--tracking",
        help="--random with a moving target: the tracking modes to compare (none, feedforward)",
    ),
    tracking_estimator: str = tracking_estimator_option(),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Run methods from the Table 5.10 poses (or N random ones) and compare them.

    Prints Tables 5.12-5.14-shaped tables (units, ours, the thesis' Liu and DNN figures) and
    each run's final error and stop reason; with --out writes every run's figures, CSV and
    JSON, trajectory comparisons, report.md and report.html (one self-contained file, figures
    embedded). --rerun FILE.rrd writes one recording holding every run, each under its own
    entity prefix <pose>_<method>/ (e.g. A_liu/world/camera; camera views at 100 steps a run
    at most); not with --random. With
    --random N: the success rate (Wilson 95 % interval), median time to converge and final
    error per method over N poses of the Table 3.2 distribution (the set-up's workspace); for
    a set-up with a motion envelope (canadarm2-capture) the capture success rate per method and
    tracking mode over N random target motions and starts (experiments.capture). --workers K
    and --dask ADDRESS run them in parallel with the same figures.
    """
    from momentvs.experiments.compare import compare
    from momentvs.experiments.methods import check_method
    from momentvs.experiments.montecarlo import monte_carlo, monte_carlo_markdown
    from momentvs.setup.reference import servo_metrics

    ms = _names(methods, "--methods")
    su = scene_of(setup, camera, intrinsics, target, robot)
    ps = list(su.initial_poses) if poses is None else _names(poses, "--poses")
    named = {k.upper(): k for k in su.initial_poses}
    for p in ps:
        if p.upper() not in named:
            raise InputError(f"unknown pose {p!r} in set-up {su.name!r}; known: "
                             f"{', '.join(su.initial_poses)}")  # fmt: skip
    ps = [named[p.upper()] for p in ps]
    if random < 0:
        raise InputError(f"--random must be >= 0, got {random}")
    if gains not in ("default", "tuned"):
        raise InputError(f"--gains must be default or tuned, got {gains!r}")
    check_output_dir(out)
    check_viz_outputs(rerun, None, rerun_serve)
    if (rerun is not None or rerun_serve is not None) and random:
        raise InputError("--rerun records the Table 5.10 poses' runs, not --random")
    base = _base_config(
        method=ms[0], duration_s=duration, rate_hz=rate, setup=setup, camera=camera,
        intrinsics=intrinsics, target=target, profile=profile, robot=robot,
        frames="exact" if exact else frames, interaction=interaction, plane=plane,
        tuned=gains == "tuned", moments=moments, force_model=force,
    )  # fmt: skip
    for m in ms:
        check_method(m)
    th = servo_metrics(tables) if su.builtin and su.target.name == "pin" else None
    total = len(ms) * (random if random else len(ps))
    capture = bool(random) and bool(su.motion_envelope)
    if capture:
        from momentvs.experiments.capture import capture_markdown, capture_monte_carlo

        modes = _names(tracking, "--tracking")
        base = replace(base, tracking_estimator=tracking_estimator)
        total *= len(modes)
    prog, advance = _progress(total, "monte-carlo" if random else "compare")
    with prog:
        if capture:
            result = capture_monte_carlo(ms, random, seed, base, modes, advance,
                                         workers=workers, dask=dask)  # fmt: skip
        elif random:
            result = monte_carlo(ms, random, seed, base, advance, workers=workers, dask=dask)
        else:
            kept: dict = {}
            recorded = rerun is not None or rerun_serve is not None
            keep = (lambda p, m, res: kept.__setitem__(f"{p}_{m}", res)) if recorded else None
            result = compare(ms, ps, base, out, th, progress=advance, on_run=keep,
                             workers=workers, dask=dask)  # fmt: skip
    if rerun is not None:
        from momentvs.viz.rerun_log import write_rerun_runs

        result["rerun"] = str(write_rerun_runs(kept, rerun, max_images=100))
    if rerun_serve is not None:
        from momentvs.viz.rerun_log import write_rerun_runs

        write_rerun_runs(kept, rerun_serve, max_images=100)
        result["rerun_serve"] = rerun_serve
    markdown = capture_markdown if capture else monte_carlo_markdown
    if random and out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "monte_carlo.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "report.md").write_text(markdown(result))
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
        return
    if random:
        typer.echo(markdown(result))
    else:
        print_compare(result, ms, ps)
        if out is not None:
            typer.echo(f"wrote {result['report']}")
            typer.echo(f"wrote {result['report_html']}")
        if rerun is not None:
            typer.echo(f"wrote {result['rerun']}")


@tune_app.command("gains")
def tune_gains_command(
    method: str = method_option(),
    trials: int = typer.Option(30, "--trials", help="Optuna trials"),
    train: int = typer.Option(8, "--train", help="training poses (random, Table 3.2)"),
    test: int = typer.Option(8, "--test", help="held-out poses"),
    seed: int = seed_option(0, "seed of poses and sampler (>= 0)"),
    duration: float = typer.Option(30.0, "--duration", help="seconds per run"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    setup: str = setup_option(),
    camera: str = camera_option(),
    target: str = target_option(),
    robot: str = typer.Option(
        "free", "--robot", help="free (default), denso, ur5e, a robot file, or setup (its arm)"
    ),
    frames: str = typer.Option("exact", "--frames", help=_FRAMES_HELP),
    profile: str = profile_option(),
    low: float = typer.Option(0.05, "--low", help="lowest gain (1/s)"),
    high: float = typer.Option(2.0, "--high", help="highest gain (1/s)"),
    interaction: str = interaction_option(),
    plane: str = plane_option(),
    out: Path = typer.Option(None, "--out", help="write tune.json here"),
    save_tuned: Path = typer.Option(
        None, "--save-tuned", help="merge the best gains into this tuned-gains JSON file"
    ),
    named: bool = typer.Option(
        False, "--named-poses", help="also train on the set-up's named initial poses "
        "(thesis-lab: Table 5.10's A-E); held-out poses stay random"
    ),  # fmt: skip
    workers: int = typer.Option(1, "--workers", help="run on K local processes (same results)"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Search per-feature gains on training poses (Optuna TPE); report on held-out poses.

    --save-tuned FILE merges the result (gains, interaction, plane, held-out figures) into a
    tuned-gains file; the package's own (``momentvs/data/tuned_gains.json``) is what
    ``--gains tuned`` of ``servo sim`` and ``compare`` reads.
    """
    from momentvs.experiments.tuned import save_tuned as write_tuned
    from momentvs.experiments.tuning import tune_gains

    check_output_dir(out)
    check_output_file(save_tuned, "--save-tuned", (".json",))
    base = _base_config(
        method=method, duration_s=duration, rate_hz=rate, setup=setup, camera=camera,
        target=target, robot=None if robot == "setup" else robot, frames=frames,
        profile=profile, interaction=interaction, plane=plane,
    )  # fmt: skip
    if min(trials, train, test) < 1:
        raise InputError("need --trials, --train and --test >= 1")
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    check_number(high, "--high", 0.0, 100.0, unit="1/s")
    check_number(low, "--low", 0.0, high, hi_open=True, unit="1/s")
    prog, advance = _progress(trials, f"tune {method}")
    with prog:
        res = tune_gains(base, trials, train, test, seed, (low, high), progress=advance,
                         named=named, workers=workers)  # fmt: skip
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "tune.json").write_text(json.dumps(res, indent=1) + "\n")
    if save_tuned is not None:
        write_tuned(res, save_tuned)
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
