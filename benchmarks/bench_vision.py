"""Benchmark of the image pipeline (thesis 3.1.5) and the renderer, on one core.

Run: ``python benchmarks/bench_vision.py [--quick] [--out FILE]``. Medians; each figure beside
a baseline timed in the same run on the same frames:

* the pipeline on a 1280x720 frame while tracking (target 0.5 ms) against a naive OpenCV pass
  over the full frame (the same steps, ``cv2.findContours``, ``cv2.moments`` to order 3), and
  on the full frame (target 2 ms) against the same steps in scikit-image, as the thesis wrote
  them (target: 25x faster);
* the pipeline's moments (step 6, compiled) against its numpy path (``mask_moments``);
* render + pipeline at 640x480 in frames/s, clean (target 2,500/s) and realistic, and the
  render alone, against the same with the renderer's and the pipeline's numpy paths (their
  kernel caches set to ``[None]``);
* the coverage moments (``PipelineConfig(moments="coverage")``) against the thesis' binary
  mask, 640x480 tracking;
* the exact-coverage rasterization (compiled, with the blend) against its numpy reference
  (coverage only), and the segmentation (``cv2.inRange``) against numpy comparisons.
"""

from __future__ import annotations

import warnings

import cv2
import numpy as np

import momentvs.sim.render as render_module
import momentvs.vision.pipeline as pipeline_module
from _figures import median_s, numpy_path, standalone
from momentvs.camera import camera_preset
from momentvs.geometry import pose_from_thesis
from momentvs.setup.lab import desired_pose
from momentvs.sim.render import Renderer
from momentvs.sim.truth import camera_from_target, project_outline
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

README_PIPE = "image pipeline at 1280x720, tracking / full frame"
README_SK = "... against the same steps in scikit-image (same run)"
README_RENDER = "render + pipeline at 640x480, clean / realistic"
README_COV = "coverage moments on top of the pipeline, 640x480 tracking"
_K3 = np.ones((3, 3), np.uint8)


def _us(fn, n: int, warmup: int = 10) -> float:
    return median_s(fn, n, warmup) * 1e6


def skimage_pipeline(rgb, lower, upper, threshold=0, order=5):
    """The thesis' steps with scikit-image and numpy (the baseline): mask, validity, moments."""
    from skimage import measure, morphology

    seg = np.all((rgb >= lower) & (rgb <= upper), axis=2)
    fp = np.ones((3, 3), bool)
    with warnings.catch_warnings():  # binary_* are deprecated in 0.26: erosion, dilation after
        warnings.simplefilter("ignore", FutureWarning)
        erode = getattr(morphology, "binary_erosion", morphology.erosion)
        dilate = getattr(morphology, "binary_dilation", morphology.dilation)
        opened = dilate(erode(seg, fp), fp)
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


def opencv_pass(rgb, lower, upper, threshold=0):
    """The thesis' steps in OpenCV on the whole frame, naively (a baseline): range, erosion,
    dilation, grey, threshold, contours, ``cv2.moments`` of the mask (order 3)."""
    seg = cv2.inRange(rgb, lower, upper)
    opened = cv2.dilate(cv2.erode(seg, _K3), _K3)
    segmented = cv2.bitwise_and(rgb, rgb, mask=opened)
    gray = cv2.cvtColor(segmented, cv2.COLOR_RGB2GRAY)
    _, binary = cv2.threshold(gray, threshold, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    big = [c for c in contours if cv2.contourArea(c) > 500]
    if len(big) != 1:
        return None
    return cv2.boundingRect(big[0]), cv2.moments(binary, binaryImage=True)


def _compiled_caches() -> tuple[list, ...]:
    """The renderer's and the pipeline's kernel caches (``[None]`` forces the numpy path)."""
    return render_module._KERNELS, pipeline_module._KERNEL, pipeline_module._COVERAGE


def _hd(report, quick: bool, target: str, cfg) -> None:
    n = 30 if quick else 300
    K720 = camera_preset("d415-1280x720")
    frame = Renderer(target, K720).render(camera_from_target(desired_pose()))
    pipe = ImagePipeline(cfg, K720)
    res = pipe.process(frame)
    assert res.valid, res.reason
    t_track = _us(lambda: pipe.process(frame), n)
    assert pipe.process(frame).tracked
    t_full = _us(lambda: pipe.process(frame, full_frame=True), n)
    lower, upper = np.array(cfg.lower, np.uint8), np.array(cfg.upper, np.uint8)
    assert opencv_pass(frame, lower, upper) is not None
    t_cv = _us(lambda: opencv_pass(frame, lower, upper), n)
    assert skimage_pipeline(frame, lower, upper) is not None
    t_sk = _us(lambda: skimage_pipeline(frame, lower, upper), 3 if quick else 15, warmup=1)
    buf = np.empty_like(frame)
    t_copy = _us(lambda: np.copyto(buf, frame), n)
    bw, bh = res.bbox[2], res.bbox[3]
    note = f"target at 300 mm, box {bw}x{bh} px; frame copy {t_copy:.0f} us"
    report.add(
        "pipeline_720p_tracking",
        t_track,
        "us",
        "naive OpenCV pass, full frame",
        t_cv,
        target=500.0,
        readme=README_PIPE,
        note=note,
    )
    report.add(
        "pipeline_720p_full_frame",
        t_full,
        "us",
        "the same steps in scikit-image",
        t_sk,
        target=2000.0,
        target_ratio=1 / 25,
        readme=f"{README_PIPE}; {README_SK}",
    )
    blk, (ou, ov) = res._mask, res._mask_origin
    centre = (ou + 100.0, ov + 100.0)
    t_mom = _us(lambda: pipe._moments(blk, ou, ov, centre), n)
    with numpy_path(*_compiled_caches()):
        t_ref = _us(lambda: pipe._moments(blk, ou, ov, centre), n)
    report.add(
        "pipeline_moments_order5",
        t_mom,
        "us",
        "its numpy path (mask_moments)",
        t_ref,
        note=f"step 6 on the {blk.shape[1]}x{blk.shape[0]} block, compiled",
    )


def _vga(report, quick: bool, target: str, cfg) -> None:
    K = camera_preset("d415-640x480")
    poses = [
        pose_from_thesis(
            307.5 + 20 * np.sin(s), 15 * np.sin(2 * s), 300, 180 + 3 * np.sin(s), 0, 30 * s
        )
        for s in np.linspace(0, 2 * np.pi, 100 if quick else 400)
    ]
    n_step = 60 if quick else 800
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

        t_step = _us(step, n_step)
        valid = sum(step().valid for _ in range(len(poses)))
        t_render = _us(lambda r=renderer, o=out: r.render(camera_pose=poses[0], out=o), n_step)
        with numpy_path(*_compiled_caches()):
            p.reset()
            t_step_np = _us(step, max(n_step // 4, 40))
            t_render_np = _us(
                lambda r=renderer, o=out: r.render(camera_pose=poses[0], out=o),
                max(n_step // 4, 40),
            )
        report.add(
            f"render_pipeline_640_{profile}",
            1e6 / t_step,
            "frames/s",
            "the same with the numpy paths (renderer, pipeline)",
            1e6 / t_step_np,
            target=2500.0 if profile == "clean" else None,
            readme=README_RENDER,
            note=f"{t_step:.0f} us a frame; valid {valid}/{len(poses)}",
        )
        report.add(
            f"render_640_{profile}", t_render, "us", "the renderer's numpy path", t_render_np
        )
        if profile == "clean":
            clean_renderer = renderer
    frame = clean_renderer.render(camera_from_target(poses[0]))
    pipes = {
        m: ImagePipeline(PipelineConfig.for_target(target, moments=m), K)
        for m in ("binary", "coverage")
    }
    t = {}
    for m, pp in pipes.items():
        assert pp.process(frame).valid and pp.process(frame).tracked
        t[m] = _us(lambda pp=pp: pp.process(frame), 2 * n_step)
    report.add(
        "pipeline_640_tracking_coverage",
        t["coverage"],
        "us",
        "the thesis' binary mask (moments='binary')",
        t["binary"],
        readme=README_COV,
        note=f"+{t['coverage'] - t['binary']:.0f} us",
        words=("faster", "slower"),
    )
    _shares(report, clean_renderer, pipes["binary"], poses[0], target, K, cfg, n_step)


def _shares(report, renderer, pipe, pose, target, K, cfg, n: int) -> None:
    """The exact-coverage rasterization and the segmentation of the tracking ROI."""
    from momentvs.sim import raster
    from momentvs.sim.coverage import coverage8, extent, pixel_box

    T = camera_from_target(pose)
    uv = K.to_pixels(project_outline(T, target))
    bounds = extent(uv)
    box = pixel_box(bounds, K.width, K.height, 1)
    t_cov = _us(lambda: coverage8(uv, box, bounds), n)
    frame = renderer.render(T)
    lut = renderer._lut(renderer.target.plate_colour, renderer.target.colour)[:, 0]
    bufs, views = renderer._raster_buffers(), renderer._views(frame)
    t_draw = _us(lambda: raster.draw(uv, *box, *bufs, lut, *views), n)
    report.add(
        "coverage_and_blend",
        t_draw,
        "us",
        "numpy reference, coverage only",
        t_cov,
        note=f"compiled; {box[2] - box[0]}x{box[3] - box[1]} px box",
    )
    pipe.reset()
    pipe.process(frame)
    u0, v0, u1, v1 = pipe.process(frame).roi
    roi = frame[v0:v1, u0:u1]
    lower, upper = np.array(cfg.lower, np.uint8), np.array(cfg.upper, np.uint8)
    t_seg = _us(lambda: cv2.inRange(roi, lower, upper), n)
    t_np = _us(lambda: np.all((roi >= lower) & (roi <= upper), axis=2), n)
    report.add(
        "segmentation_roi",
        t_seg,
        "us",
        "numpy comparisons (np.all of >=, <=)",
        t_np,
        note=f"cv2.inRange on the {u1 - u0}x{v1 - v0} tracking ROI",
    )


def run(report, quick: bool = False) -> None:
    """Add the pipeline and renderer figures to ``report``."""
    cv2.setNumThreads(1)
    target = "pin"
    cfg = PipelineConfig.for_target(target)
    _hd(report, quick, target, cfg)
    _vga(report, quick, target, cfg)


def main(argv: list[str] | None = None):
    return standalone("bench_vision", run, argv)


if __name__ == "__main__":
    main()
