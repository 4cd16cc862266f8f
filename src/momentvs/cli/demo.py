"""`momentvs demo`: the main job on built-in defaults.

1. The D415 (640x480) looks at the targeting pin from the thesis' initial pose A (Table 5.10);
   the demo prints every feature with its interaction matrix for the tilted plane, and the worst
   relative disagreement between L v and a central finite difference of the feature under a
   small camera motion (eq. 2.10).
2. A comparison as in thesis 5.6: Liu's features against the DNN pose features (the shipped
   model) from poses A-C, the simulated Denso, realistic rendered frames through the image
   pipeline, 100 s at 30 Hz as in the thesis, printed as Tables 5.12-5.14 (with units) with
   the thesis' measured Liu and DNN figures beside ours, and one line a run: convergence,
   final error and stop reason in words.
3. A video of the DNN run from pose A (:func:`momentvs.viz.video.write_video`, one frame
   every 4 control steps, 7.5 fps: the run's pace; about 8 s more): ``demo_dnn_A.mp4`` in the
   current folder by default, ``--video FILE.mp4`` elsewhere, ``--no-video`` none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from momentvs.features import EQUATIONS, FEATURE_NAMES, compute_features, wrap_angle
from momentvs.geometry import pose_from_thesis, se3_exp
from momentvs.setup.lab import POSES_MM_DEG
from momentvs.sim.truth import camera_from_target, exact_moments

# Table 5.10 (mm, deg): initial pose A
VIEWS = {f"pose A {POSES_MM_DEG['A']}": POSES_MM_DEG["A"]}


def _features_at(T_base_cam, target):
    view = exact_moments(camera_from_target(T_base_cam), target)
    return view, compute_features(view.moments, view.plane)


def finite_difference_check(T_base_cam, target="pin", step=1e-6, seed=0) -> float:
    """Worst relative error |L v - (f(+h) - f(-h)) / 2h| / (|L| |v|) over all features."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 0.3, 0.3, 0.3])
    _, F = _features_at(T_base_cam, target)
    _, Fp = _features_at(T_base_cam @ se3_exp(step * v), target)
    _, Fm = _features_at(T_base_cam @ se3_exp(-step * v), target)
    worst = 0.0
    for name in FEATURE_NAMES:
        delta = Fp[name].value - Fm[name].value
        if name == "alpha":
            delta = wrap_angle(delta)
        scale = np.linalg.norm(F[name].L) * np.linalg.norm(v)
        worst = max(worst, float(abs(delta / (2 * step) - F[name].L @ v) / scale))
    return worst


DEMO_METHODS = ("liu", "dnn")
DEMO_POSES = ("A", "B", "C")
DEMO_DURATION_S = 100.0
#: The run the demo writes as a video, and the default file (current folder).
DEMO_VIDEO_RUN = ("dnn", "A")
DEMO_VIDEO = Path("demo_dnn_A.mp4")
#: One video frame every this many control steps (30 Hz -> 7.5 fps, the run's pace).
DEMO_VIDEO_EVERY = 4

VIDEO_HELP = (
    "video of the dnn run from pose A (camera view with overlays beside the path, 7.5 fps); "
    f"default {DEMO_VIDEO} in the current folder"
)


def demo_command(
    video: Path = typer.Option(DEMO_VIDEO, "--video", help=VIDEO_HELP),
    no_video: bool = typer.Option(False, "--no-video", help="write no video"),
) -> None:
    """The main job on built-in defaults: features of the built-in target seen by the D415,
    then Liu against the DNN from poses A-C (simulated Denso, rendered frames, 100 s each)
    beside the thesis' Liu and DNN figures, and a video of the dnn run from A."""
    from momentvs.cli.common import check_output_file

    path = None if no_video else video
    check_output_file(path, "--video", (".mp4",))
    run_demo(video=path)


def run_demo(target: str = "pin", servo: bool = True, video=DEMO_VIDEO) -> None:
    """The demo; ``video``: where the DNN-from-A video goes (None: none)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(width=max(Console().width, 150))
    console.print(
        f"[bold]momentvs demo[/bold]: target {target!r}, D415 640x480, exact outline moments"
    )
    for label, pose in VIEWS.items():
        T_base_cam = pose_from_thesis(*pose)
        view, F = _features_at(T_base_cam, target)
        A, B, C = view.plane
        table = Table(title=f"camera at {label}; plane A={A:.4f} B={B:.4f} C={C:.4f}")
        table.add_column("feature")
        table.add_column("eq.")
        table.add_column("value", justify="right")
        for axis in ("vx", "vy", "vz", "wx", "wy", "wz"):
            table.add_column(f"L {axis}", justify="right")
        for name in FEATURE_NAMES:
            f = F[name]
            table.add_row(
                name, EQUATIONS[name], f"{float(f.value): .5g}", *(f"{x: .3g}" for x in f.L)
            )
        console.print(table)
        err = finite_difference_check(T_base_cam, target)
        depth = camera_from_target(T_base_cam)[2, 3]  # target origin along the optical axis
        console.print(
            f"  target {depth * 1e3:.0f} mm in front of the camera; every interaction matrix "
            f"agrees with finite differences of camera motion to {err:.1e} (relative)\n"
        )
    if servo:
        _servo_comparison(console, target, video)


def _servo_comparison(console, target: str, video=None) -> None:
    from momentvs.cli.servo import print_compare
    from momentvs.experiments.compare import compare
    from momentvs.experiments.runs import SimConfig
    from momentvs.setup.reference import servo_metrics

    console.print(
        f"[bold]Servoing[/bold] {' vs '.join(DEMO_METHODS)} from poses {', '.join(DEMO_POSES)}: "
        f"simulated Denso, realistic rendered frames, {DEMO_DURATION_S:.0f} s at 30 Hz"
    )
    base = SimConfig(
        robot="denso",
        frames="render",
        profile="realistic",
        duration_s=DEMO_DURATION_S,
        target=target,
    )
    done = []

    def progress(label):
        done.append(label)
        console.print(f"  run {len(done)}/{len(DEMO_METHODS) * len(DEMO_POSES)}: {label}")

    kept = {}

    def keep(pose, method, res):
        if video is not None and (method, pose) == DEMO_VIDEO_RUN:
            kept["run"] = res

    result = compare(DEMO_METHODS, DEMO_POSES, base, None, servo_metrics(), progress, keep)
    print_compare(result, DEMO_METHODS, DEMO_POSES, console)
    if "run" in kept:
        from momentvs.viz.video import write_video

        path = write_video(kept["run"], video, every=DEMO_VIDEO_EVERY)
        console.print(f"wrote {path} (dnn from pose A, one frame every {DEMO_VIDEO_EVERY} "
                      "control steps)", highlight=False)  # fmt: skip
