"""Speed of the moment core: all features with interaction matrices, and mask moments.

Targets (issue 2): all features with their interaction matrices for 100,000 polygons of 8-20
vertices in under 1 s on one core; moments of a 1280x720 mask in under 1 ms.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from momentvs import (  # noqa: E402
    FEATURE_NAMES,
    camera_preset,
    compute_features,
    mask_moments,
    polygon_moments,  # noqa: E402
)


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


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


def main() -> dict[str, float]:
    cv2.setNumThreads(1)
    n = 100_000
    polys = random_polygons(n)
    planes = np.tile([0.1, -0.2, 3.0], (n, 1))
    # pad once, as a batch producer (renderer, data set) would hand them over
    from momentvs.moments import _as_padded_polygons

    padded, counts, _ = _as_padded_polygons(polys)
    results = {}

    def moments_only():
        return polygon_moments(padded, order=4, check=False)

    def everything_unchecked():
        M = polygon_moments(padded, order=4, check=False)
        return compute_features(M, planes)

    def everything_checked():
        M = polygon_moments(padded, order=4, check=True)
        return compute_features(M, planes)

    t_mom, _ = best_of(moments_only, 3)
    t_all, _ = best_of(everything_unchecked, 3)
    t_chk, _ = best_of(everything_checked, 3)
    print(f"{n} polygons of 8-20 vertices (padded to 20), {len(FEATURE_NAMES)} features + L:")
    print(f"  moments (order 4, exact)                 {t_mom * 1e3:8.1f} ms")
    print(f"  moments + all features + interaction     {t_all * 1e3:8.1f} ms   (target < 1000 ms)")
    print(f"  ... with the simplicity check of inputs  {t_chk * 1e3:8.1f} ms")
    results.update(polygons_moments_s=t_mom, polygons_all_s=t_all, polygons_all_checked_s=t_chk)

    intr = camera_preset("d415-1280x720")
    mask = np.zeros((720, 1280), np.uint8)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    outline = np.stack(
        [640 + 120 * np.cos(t) * (1 + 0.3 * np.sin(3 * t)), 360 + 90 * np.sin(t)], -1
    )
    cv2.fillPoly(mask, [outline.astype(np.int32)], 1)
    full = np.ones((720, 1280), bool)

    def copy_frame():
        return mask.copy()

    t_copy, m_copy = best_of(copy_frame, 200)
    t_mask, m_mask = best_of(lambda: mask_moments(mask, intr, order=5), 200)
    t_full, m_full = best_of(lambda: mask_moments(full, intr, order=5), 50)
    t_cv, m_cv = best_of(lambda: cv2.moments(mask, binaryImage=True), 200)
    print("1280x720 mask (target ~ 6 % of the frame), median:")
    print(f"  frame copy (floor)                       {m_copy * 1e3:8.3f} ms")
    print(f"  mask_moments, order 5                    {m_mask * 1e3:8.3f} ms   (target < 1 ms)")
    print(
        f"  cv2.moments, order 3 only (reference)    {m_cv * 1e3:8.3f} ms"
        f"   ratio {m_mask / m_cv:.2f}"
    )
    print(f"  mask_moments, order 5, all-ones frame    {m_full * 1e3:8.3f} ms   (worst case)")
    results.update(mask_ms=m_mask * 1e3, mask_full_ms=m_full * 1e3, cv2_moments_ms=m_cv * 1e3)
    return results


if __name__ == "__main__":
    main()
