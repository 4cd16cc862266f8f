"""Speed of the moment core on one core: all features with interaction matrices, mask moments.

Run: ``python benchmarks/bench_features.py [--quick] [--out FILE]``. Targets (issue 2): all 29
features with their interaction matrices for 100,000 polygons of 8-20 vertices in under 1 s
(quick: 2,000, target scaled); moments of a 1280x720 mask in under 1 ms. Baselines, timed in
the same run on the same inputs:

* the batch (moments + features + L) against the same calls one polygon at a time (the
  single-view path, compiled interaction kernel), timed on 1,000 polygons and scaled;
* the batch's exact moments (order 4) against ``cv2.moments`` of each polygon as a contour
  (Green's theorem too, order 3 only), a Python loop over all of them;
* the input simplicity check against the same run unchecked;
* ``mask_moments`` (order 5) against ``cv2.moments(mask, binaryImage=True)`` (order 3) on the
  same mask, and on an all-ones frame (the worst case).
"""

from __future__ import annotations

import cv2
import numpy as np

from _figures import best_s, median_s, standalone
from momentvs import FEATURE_NAMES, camera_preset, compute_features, mask_moments, polygon_moments
from momentvs.moments import _as_padded_polygons

README_ALL = "100,000 polygons of 8-20 vertices: moments + all 29 features + interaction matrices"
README_MASK = "moments to order 5 of a 1280x720 mask (target 6 % of the frame)"
PLANE = (0.1, -0.2, 3.0)


def random_polygons(n, seed=0):
    """n star-shaped polygons with 8-20 vertices (ragged), in normalized image coordinates."""
    rng = np.random.default_rng(seed)
    polys = []
    for count in rng.integers(8, 21, n):
        gaps = rng.uniform(0.3, 1.0, count)
        ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
        r = rng.uniform(0.03, 0.08, count)
        polys.append(np.stack([r * np.cos(ang), r * np.sin(ang)], -1) + rng.normal(0, 0.1, 2))
    return polys


def _polygons(report, quick: bool) -> None:
    n = 2_000 if quick else 100_000
    scale = n / 100_000
    polys = random_polygons(n)
    planes = np.tile(PLANE, (n, 1))
    # padded once, as a batch producer (renderer, data set) would hand them over
    padded, _, _ = _as_padded_polygons(polys)

    def moments_only():
        return polygon_moments(padded, order=4, check=False)

    def everything(check: bool):
        return compute_features(polygon_moments(padded, order=4, check=check), planes)

    t_mom = best_s(moments_only, 3)
    t_all = best_s(lambda: everything(False), 3)
    t_chk = best_s(lambda: everything(True), 3)
    contours = [p.astype(np.float32) for p in polys]
    t_cv = best_s(lambda: [cv2.moments(c) for c in contours], 3)
    n_one = 200 if quick else 1000

    def one_at_a_time():
        for p in polys[:n_one]:
            compute_features(polygon_moments(p, order=4, check=False), PLANE)

    one_at_a_time()
    t_one = best_s(one_at_a_time, 2) * n / n_one
    tag = f"{n} polygons"
    print(f"  ({tag} of 8-20 vertices, padded to 20; {len(FEATURE_NAMES)} features + L)")
    report.add(
        "polygons_features_L",
        t_all,
        "s",
        f"one polygon a call (scaled from {n_one})",
        t_one,
        target=1.0 * scale,
        readme=README_ALL,
        note=tag,
    )
    report.add(
        "polygons_moments",
        t_mom,
        "s",
        "cv2.moments of each contour (order 3), a loop",
        t_cv,
        readme="... of which the exact moments (order 4)",
        note=tag,
    )
    report.add(
        "polygons_features_L_checked",
        t_chk,
        "s",
        "the same unchecked",
        t_all,
        readme="... with the input simplicity check (O(V^2) sign tests)",
        note=tag,
        words=("faster", "slower: the check's cost"),
    )


def _masks(report, quick: bool) -> None:
    reps = 20 if quick else 200
    intr = camera_preset("d415-1280x720")
    mask = np.zeros((720, 1280), np.uint8)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    outline = np.stack(
        [640 + 120 * np.cos(t) * (1 + 0.3 * np.sin(3 * t)), 360 + 90 * np.sin(t)], -1
    )
    cv2.fillPoly(mask, [outline.astype(np.int32)], 1)
    full = np.ones((720, 1280), np.uint8)
    t_copy = median_s(mask.copy, reps)
    t_mask = median_s(lambda: mask_moments(mask, intr, order=5), reps)
    t_cv = median_s(lambda: cv2.moments(mask, binaryImage=True), reps)
    share = 100 * mask.mean()
    report.add(
        "mask_moments_720p",
        t_mask * 1e3,
        "ms",
        "cv2.moments(binaryImage), order 3",
        t_cv * 1e3,
        target=1.0,
        readme=README_MASK,
        note=f"order 5, {share:.1f} % of the frame; frame copy {t_copy * 1e3:.3f} ms",
    )
    t_full = median_s(lambda: mask_moments(full, intr, order=5), max(reps // 4, 10))
    t_cvf = median_s(lambda: cv2.moments(full, binaryImage=True), max(reps // 4, 10))
    report.add(
        "mask_moments_720p_all_ones",
        t_full * 1e3,
        "ms",
        "cv2.moments on the same frame",
        t_cvf * 1e3,
        note="worst case: every pixel set",
    )


def run(report, quick: bool = False) -> None:
    """Add the polygon-batch and mask-moment figures to ``report`` (one thread)."""
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    with threadpool_limits(1):
        _polygons(report, quick)
        _masks(report, quick)


def main(argv: list[str] | None = None):
    return standalone("bench_features", run, argv)


if __name__ == "__main__":
    main()
