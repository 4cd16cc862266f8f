"""Gross outliers planted in a data set, to measure what a cleaning rule catches (thesis
3.4.1): a pose moved out of the Table 3.2 box (a wrong reading), the moments of a segmentation
that merged a second blob (raw moments add), and the pose of another sample (a mislabelled
row). ``figures/cleaning.py`` and the tests of :mod:`.clean` use them."""

from __future__ import annotations

import numpy as np

from momentvs.datasets.store import PER_SAMPLE, Dataset
from momentvs.moments import moments_from_raw, polygon_moments
from momentvs.setup.lab import BOX_M

__all__ = ["KINDS", "append_rows", "catch_rates", "inject_gross_outliers", "second_blob"]

#: The kinds of :func:`inject_gross_outliers`, in the order of their codes 1, 2, 3.
KINDS = ("out of box", "merged blob", "mislabelled")


def append_rows(ds: Dataset, rows: dict[str, np.ndarray]) -> Dataset:
    """``ds`` with the per-sample ``rows`` appended (metadata kept)."""
    arrays = dict(ds.arrays)
    for key, extra in rows.items():
        arrays[key] = np.concatenate([ds[key], extra])
    return Dataset(arrays, dict(ds.meta), ds.path)


def second_blob(m: np.ndarray, rng: np.random.Generator, tries: int = 50):
    """Raw moments of a square (25-100 % of the target's area) in view beside the target,
    not overlapping it (None where none fits), in normalized image coordinates."""
    n = len(m)
    m00 = m[:, 0, 0]
    xg, yg = m[:, 1, 0] / m00, m[:, 0, 1] / m00
    side = np.sqrt(rng.uniform(0.25, 1.0, n) * m00)
    found = np.zeros(n, bool)
    centre = np.zeros((n, 2))
    for _ in range(tries):
        c = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.37, 0.37, n)])
        inside = (np.abs(c[:, 0]) + side / 2 < 0.5) & (np.abs(c[:, 1]) + side / 2 < 0.37)
        apart = np.hypot(c[:, 0] - xg, c[:, 1] - yg) > 1.3 * np.sqrt(m00) + side / np.sqrt(2)
        new = inside & apart & ~found
        centre[new], found[new] = c[new], True
    square = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    verts = centre[:, None, :] + side[:, None, None] * square
    return polygon_moments(verts, order=m.shape[-1] - 1).m, found


def inject_gross_outliers(ds: Dataset, k: int, seed: int = 5) -> tuple[Dataset, np.ndarray]:
    """``k`` gross outliers of each kind appended to ``ds``; the kind of every row (0: clean).

    1. the pose moved 200-500 mm out of the Table 3.2 box in x, y or z (a wrong reading);
    2. the moments of a segmentation that merged a second blob (raw moments add);
    3. the pose (and camera pose) of another sample (a mislabelled row).
    """
    rng = np.random.default_rng(seed)
    src = rng.permutation(ds.n)
    box = ds.take(src[:k])
    pose = box["pose"].copy()
    axis = rng.integers(0, 3, k)
    lo, hi = (np.array([b[i] for b in BOX_M]) * 1000.0 for i in (0, 1))
    out = rng.uniform(200.0, 500.0, k)
    pose[np.arange(k), axis] = np.where(rng.random(k) < 0.5, lo[axis] - out, hi[axis] + out)
    box.arrays["pose"] = pose
    cand = ds.take(src[k : 5 * k])
    extra, fits = second_blob(cand["m"], rng)
    blob = cand.take(np.flatnonzero(fits)[:k])
    merged = moments_from_raw(blob["m"] + extra[np.flatnonzero(fits)[:k]])
    blob.arrays["m"], blob.arrays["mu"] = merged.m, merged.mu
    assert blob.n == k
    wrong = ds.take(src[5 * k : 6 * k])
    other = rng.choice(ds.n, k)
    wrong.arrays["pose"] = ds["pose"][other]
    wrong.arrays["camera_pose"] = ds["camera_pose"][other]
    rows = {key: np.concatenate([box[key], blob[key], wrong[key]]) for key in PER_SAMPLE}
    kind = np.repeat(np.arange(4), [ds.n, k, k, k])
    return append_rows(ds, rows), kind


def catch_rates(removed: np.ndarray, kind: np.ndarray) -> dict[str, float]:
    """The share of each kind's rows that ``removed`` (a boolean per row) flags."""
    return {name: float(removed[kind == j + 1].mean()) for j, name in enumerate(KINDS)}
