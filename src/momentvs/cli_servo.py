"""``momentvs servo sim``, ``momentvs compare`` and ``momentvs tune gains`` (thesis 5.6).

Poses are the camera's in the world frame as the thesis prints them (x, y, z mm; rx, ry, rz
deg, R = Rx Ry Rz), the target on the table at (307.5 mm, 0, 0). Bad input exits 2 with one
line ``error: ...``. Progress bars go to stderr, so ``--json`` output on stdout stays clean.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import typer

from .errors import InputError

__all__ = ["compare_command", "servo_app", "tune_app"]

servo_app = typer.Typer(
    help="Servo the simulated arm or free camera with a feature set (thesis 5.6).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
tune_app = typer.Typer(
    help="Tune controller gains on simulated runs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(code=2)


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


def _base_config(**kw):
    from .control.experiments import SimConfig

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


_METHOD_HELP = "liu, tahri, chaumette or pbvs"
_FRAMES_HELP = "render: RGB frames through the image pipeline; exact: exact moments, no pixels"


@servo_app.command("sim")
def sim_command(
    method: str = typer.Option("liu", "--method", help=_METHOD_HELP),
    initial: str = typer.Option(None, "--initial", help="x,y,z,rx,ry,rz (mm, deg)"),
    pose: str = typer.Option(None, "--pose", help="Table 5.10 initial pose A..E"),
    desired: str = typer.Option(
        "307.5,0,300,180,0,0", "--desired", help="desired pose x,y,z,rx,ry,rz (mm, deg)"
    ),
    duration: float = typer.Option(100.0, "--duration", help="seconds"),
    rate: float = typer.Option(30.0, "--rate", help="control rate (Hz)"),
    camera: str = typer.Option("d415-640x480", "--camera", help="camera preset"),
    target: str = typer.Option("pin", "--target", help="target name or JSON file"),
    profile: str = typer.Option("clean", "--profile", help="clean or realistic frames"),
    robot: str = typer.Option("denso", "--robot", help="denso (simulated arm) or free camera"),
    frames: str = typer.Option("render", "--frames", help=_FRAMES_HELP),
    exact: bool = typer.Option(False, "--exact", help="same as --frames exact"),
    gains: str = typer.Option(None, "--gains", help="one gain or one per feature (1/s)"),
    seed: int = typer.Option(0, "--seed", help="seed of the realistic profile"),
    interaction: str = typer.Option(
        None, "--interaction", help="current, desired or mean L (default: the set's)"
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
    from .control.experiments import POSES_MM_DEG, run_sim, write_run_outputs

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
            gains=None if gains is None else _numbers(gains, "--gains"), seed=seed, label=label,
            interaction=interaction,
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

    from .control.experiments import _fmt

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
    tables: Path = typer.Option(
        None, "--thesis-tables", help="thesis_tables.json (default ../shared/reference/)"
    ),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Run methods from the Table 5.10 poses (or N random ones) and compare them.

    Prints Tables 5.12-5.14-shaped tables with the thesis' Liu figures beside ours; with --out
    writes every run's figures, CSV and JSON, trajectory comparisons and report.md. With
    --random N: the success rate (Wilson 95 % interval), median time to converge and final
    error per method over N poses of the Table 3.2 distribution.
    """
    from .control.experiments import compare, load_thesis_tables, monte_carlo

    try:
        ms = _names(methods, "--methods")
        ps = [p.upper() for p in _names(poses, "--poses")]
        if random < 0:
            raise InputError(f"--random must be >= 0, got {random}")
        base = _base_config(
            method=ms[0], duration_s=duration, rate_hz=rate, camera=camera, target=target,
            profile=profile, robot=robot, frames="exact" if exact else frames,
            interaction=interaction,
        )  # fmt: skip
        from .control.experiments import POSES_MM_DEG
        from .control.feature_sets import FEATURE_SETS

        for m in ms:
            if m not in FEATURE_SETS:
                raise InputError(f"unknown method {m!r}; known: {', '.join(FEATURE_SETS)}")
        for p in ps:
            if p not in POSES_MM_DEG:
                raise InputError(f"unknown pose {p!r}; known: {', '.join(POSES_MM_DEG)}")
        th = load_thesis_tables(tables)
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
    out: Path = typer.Option(None, "--out", help="write tune.json here"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Search per-feature gains on training poses (Optuna TPE); report on held-out poses."""
    from .control.experiments import tune_gains

    try:
        base = _base_config(
            method=method, duration_s=duration, rate_hz=rate, robot=robot, frames=frames,
            profile=profile,
        )  # fmt: skip
        prog, advance = _progress(trials, f"tune {method}")
        with prog:
            res = tune_gains(base, trials, train, test, seed, (low, high), progress=advance)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "tune.json").write_text(json.dumps(res, indent=1) + "\n")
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
