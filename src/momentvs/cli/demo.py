"""`momentvs demo`: the main job on built-in defaults.

1. The D415 (640x480) looks at the targeting pin from the thesis' initial pose A (Table 5.10);
   the demo prints every feature with its interaction matrix for the tilted plane, and the worst
   relative disagreement between L v and a central finite difference of the feature under a
   small camera motion (eq. 2.10).
2. A comparison as in thesis 5.6: Liu's features against the DNN pose features (the shipped
   model) from poses A-C, the simulated Denso, realistic rendered frames through the image
   pipeline, 100 s at 30 Hz as in the thesis, printed as Tables 5.12-5.14 with the thesis'
   Liu figures beside ours.
"""

from __future__ import annotations

import numpy as np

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


def run_demo(target: str = "pin", servo: bool = True) -> None:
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
        _servo_comparison(console, target)


def _servo_comparison(console, target: str) -> None:
    from momentvs.cli.servo import _print_compare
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

    result = compare(DEMO_METHODS, DEMO_POSES, base, None, servo_metrics(), progress)
    _print_compare(result, DEMO_METHODS, DEMO_POSES)
