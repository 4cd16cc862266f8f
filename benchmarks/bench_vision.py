"""Benchmark of the image pipeline (thesis 3.1.5) and the renderer, on one core.

Run: ``python benchmarks/bench_vision.py``. Prints medians of:

* the pipeline on a 1280x720 frame while tracking and on the full frame (targets 0.5 ms, 2 ms),
  with the share of its moments (step 6, compiled) and :func:`momentvs.moments.mask_moments`;
* the same steps written with scikit-image, as the thesis did (baseline, same run);
* render + pipeline at 640x480 in frames/s (target 2,500/s), clean and realistic, with the
  share of the exact-coverage rasterization (compiled kernel and numpy reference) and of the
  3-channel segmentation (cv2.inRange), and the renderer's numpy path in the same run;
* a frame copy, the floor of any frame-producing step.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

import momentvs.sim.render as render_module
from momentvs.camera import camera_preset
from momentvs.geometry import pose_from_thesis
from momentvs.moments import mask_moments
from momentvs.setup.lab import desired_pose
from momentvs.sim.render import Renderer, _bounds, _box, _coverage8
from momentvs.sim.truth import camera_from_target, project_outline
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig


def _median_us(fn, n: int = 300, warmup: int = 10) -> float:
    for _ in range(warmup):
        fn()
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts) * 1e6)


def skimage_pipeline(rgb, lower, upper, threshold=0, order=5):
    """The thesis' steps with scikit-image and numpy (the baseline): mask, validity, moments."""
    from skimage import measure, morphology

    seg = np.all((rgb >= lower) & (rgb <= upper), axis=2)
    fp = np.ones((3, 3), bool)
    opened = morphology.binary_dilation(morphology.binary_erosion(seg, fp), fp)
    segmented = rgb * opened[:, :, None]
    gray = segmented.mean(axis=2)  # thesis 3.1.3: mean of R, G, B
    binary = gray > threshold
    labels = measure.label(binary, connectivity=2)
    regions = [r for r in measure.regionprops(labels) if r.area > 500]
    if len(regions) != 1:
        return None
    m = measure.moments(binary.astype(float), order=order)
    mu = measure.moments_central(binary.astype(float), order=order)
    return regions[0].bbox, m, mu


def _print_shares(renderer, pipe, pose, target, K, lower, upper) -> None:
    """Time of the exact-coverage rasterization and of the segmentation of the tracking ROI."""
    from momentvs.sim import raster

    T = camera_from_target(pose)
    uv = K.to_pixels(project_outline(T, target))
    bounds = _bounds(uv)
    box = _box(bounds, K.width, K.height, 1)
    t_cov = _median_us(lambda: _coverage8(uv, box, bounds))
    frame = renderer.render(T)
    lut = renderer._lut(renderer.target.plate_colour, renderer.target.colour)[:, 0]
    bufs, views = renderer._raster_buffers(), renderer._views(frame)
    t_draw = _median_us(lambda: raster.draw(uv, *box, *bufs, lut, *views))
    pipe.reset()
    pipe.process(frame)
    u0, v0, u1, v1 = pipe.process(frame).roi
    roi = frame[v0:v1, u0:u1]
    t_seg = _median_us(lambda: cv2.inRange(roi, lower, upper))
    print(
        f"  of which: exact coverage + blend {t_draw:.1f} us compiled "
        f"(numpy reference, coverage only: {t_cov:.1f} us; {box[2] - box[0]}x{box[3] - box[1]} "
        f"px), cv2.inRange on the {u1 - u0}x{v1 - v0} ROI {t_seg:.1f} us"
    )


def main() -> None:
    cv2.setNumThreads(1)
    print("momentvs vision benchmark (one core, medians)")
    K720 = camera_preset("d415-1280x720")
    target = "pin"
    cfg = PipelineConfig.for_target(target)
    frame720 = Renderer(target, K720).render(camera_from_target(desired_pose()))
    pipe = ImagePipeline(cfg, K720)
    res = pipe.process(frame720)
    assert res.valid, res.reason
    t_track = _median_us(lambda: pipe.process(frame720))
    assert pipe.process(frame720).tracked
    t_full = _median_us(lambda: pipe.process(frame720, full_frame=True))
    blk, (ou, ov) = res._mask, res._mask_origin
    t_mom = _median_us(lambda: pipe._moments(blk, ou, ov, (ou + 100.0, ov + 100.0)))
    t_ref = _median_us(lambda: mask_moments(blk, K720))
    bbox = res.bbox
    print(f"1280x720, target at 300 mm (bbox {bbox[2]}x{bbox[3]} px):")
    print(f"  pipeline, tracking ROI      {t_track:8.1f} us   (target <= 500 us)")
    print(f"  pipeline, full frame        {t_full:8.1f} us   (target <= 2000 us)")
    print(
        f"    of which moments          {t_mom:8.1f} us   (order 5, compiled; mask_moments on "
        f"the same block {t_ref:.1f} us)"
    )
    lower, upper = np.array(cfg.lower), np.array(cfg.upper)
    sk = skimage_pipeline(frame720, lower, upper)
    assert sk is not None
    t_sk = _median_us(lambda: skimage_pipeline(frame720, lower, upper), n=15, warmup=2)
    print(f"  scikit-image baseline       {t_sk:8.1f} us   full frame")
    print(
        f"  speed-up vs scikit-image    {t_sk / t_full:8.1f} x (full frame), "
        f"{t_sk / t_track:.1f} x (tracking)   (target >= 25 x)"
    )
    buf = np.empty_like(frame720)
    t_copy720 = _median_us(lambda: np.copyto(buf, frame720))
    print(f"  frame copy (floor)          {t_copy720:8.1f} us")

    K = camera_preset("d415-640x480")
    poses = [
        pose_from_thesis(
            307.5 + 20 * np.sin(s), 15 * np.sin(2 * s), 300, 180 + 3 * np.sin(s), 0, 30 * s
        )
        for s in np.linspace(0, 2 * np.pi, 400)
    ]
    for profile in ("clean", "realistic"):
        renderer = Renderer(target, K, profile=profile, seed=0)
        p = ImagePipeline(cfg, K)
        out = np.empty((480, 640, 3), np.uint8)
        state = {"i": 0}

        def step(renderer=renderer, p=p, out=out, state=state):
            T = poses[state["i"] % len(poses)]
            state["i"] += 1
            renderer.render(camera_pose=T, out=out, incremental=True)
            return p.process(out)

        t_step = _median_us(step, n=800)
        valid = sum(step().valid for _ in range(len(poses)))
        t_render = _median_us(lambda r=renderer, o=out: r.render(camera_pose=poses[0], out=o))
        render_module._KERNELS[:] = [None]  # the numpy path, for comparison
        try:
            t_numpy = _median_us(lambda r=renderer, o=out: r.render(camera_pose=poses[0], out=o))
        finally:
            render_module._KERNELS[:] = []
        print(
            f"640x480 {profile:9s} render + pipeline {1e6 / t_step:8.0f} frames/s "
            f"({t_step:.1f} us; render alone {t_render:.1f} us, its numpy path {t_numpy:.1f} us; "
            f"valid {valid}/{len(poses)})" + ("   (target >= 2500/s)" if profile == "clean" else "")
        )
        if profile == "clean":
            _print_shares(renderer, p, poses[0], target, K, lower, upper)
    buf = np.empty((480, 640, 3), np.uint8)
    src = np.zeros_like(buf)
    t_copy = _median_us(lambda: np.copyto(buf, src))
    print(f"640x480 frame copy (floor)   {1e6 / t_copy:8.0f} frames/s ({t_copy:.1f} us)")


if __name__ == "__main__":
    main()
