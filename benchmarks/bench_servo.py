"""Servo loop timings: a simulated 100 s run at 30 Hz (target: at most 5 s of wall time).

Run: ``python benchmarks/bench_servo.py [--quick] [--out FILE]``. Method ``liu`` from pose A
(Table 5.10), both frame paths, ``exact`` (exact moments, no pixels) and ``render`` (RGB
frames through the image pipeline, coverage moments), with the free camera and the simulated
Denso. Baseline, in the same run: the same run with the compiled kernels off (the numpy paths
of the interaction matrices, the renderer and the pipeline's moments: their kernel caches set
to ``[None]``). Each pair runs 0.5 s once first (kernels, models, scene loaded). The
thesis' runs took their 100 s in real time. ``--quick``: 3 s runs.
"""

from __future__ import annotations

import time
from dataclasses import replace

import momentvs.features as features_module
import momentvs.sim.render as render_module
import momentvs.vision.pipeline as pipeline_module
from _figures import numpy_path, standalone
from momentvs.experiments.runs import SimConfig, run_sim
from momentvs.setup.lab import POSES_MM_DEG

README = (
    "servo loop, 100 s at 30 Hz: exact free / exact Denso / rendered free / rendered "
    "Denso (coverage moments)"
)


def _caches() -> tuple[list, ...]:
    return (
        features_module._KERNEL,
        render_module._KERNELS,
        pipeline_module._KERNEL,
        pipeline_module._COVERAGE,
    )


def _wall(cfg: SimConfig) -> tuple[float, int]:
    t0 = time.perf_counter()
    res = run_sim(cfg)
    return time.perf_counter() - t0, int(res.summary["iterations"])


def run(report, quick: bool = False, method: str = "liu") -> None:
    """Add the wall time of one run per (frames, robot) pair to ``report``."""
    duration_s = 3.0 if quick else 100.0
    for frames in ("exact", "render"):
        for robot in ("free", "denso"):
            cfg = SimConfig(
                method=method,
                initial=POSES_MM_DEG["A"],
                duration_s=duration_s,
                robot=robot,
                frames=frames,
            )
            _wall(replace(cfg, duration_s=0.5))  # kernels, models and the scene loaded once
            wall, n = _wall(cfg)
            with numpy_path(*_caches()):
                wall_np, n_np = _wall(cfg)
            same = "" if n == n_np else f"; numpy path ran {n_np} steps"
            report.add(
                f"servo_{frames}_{robot}",
                wall,
                "s",
                "the same run on the numpy paths (compiled kernels off)",
                wall_np,
                target=5.0 * duration_s / 100.0,
                thesis=duration_s,
                readme=README,
                note=f"{duration_s:g} s at 30 Hz, {n} steps, "
                f"{wall / max(n, 1) * 1e3:.2f} ms/step{same}",
            )


def main(argv: list[str] | None = None):
    return standalone("bench_servo", run, argv)


if __name__ == "__main__":
    main()
