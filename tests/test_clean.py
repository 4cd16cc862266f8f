"""Outlier removal of thesis 3.4.1: IQR fences, DBSCAN noise, removal when both flag."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli.dataset import dataset_app
from momentvs.datasets.clean import (
    clean,
    dbscan_noise,
    feature_matrix,
    iqr_flags,
    standardize,
    tukey_quartiles,
)
from momentvs.datasets.generate import exact_samples
from momentvs.datasets.sampler import UP, PoseSampler
from momentvs.datasets.store import (
    FORMAT,
    REASONS,
    SCHEMA_VERSION,
    Dataset,
    load_dataset,
    save_dataset,
)
from momentvs.geometry import look_at, pose_to_thesis


def _trajectory_dataset(n_goals=30, steps=100, seed=0) -> Dataset:
    """Dense samples along straight camera paths between random goals (like recorded data)."""
    s = PoseSampler()
    rng = np.random.default_rng(seed)
    goals, _ = s.sample(n_goals + 1, rng)
    c = goals[:, :3, 3]
    t = np.linspace(0.0, 1.0, steps, endpoint=False)[None, :, None]
    path = (c[:-1, None] + t * (c[1:, None] - c[:-1, None])).reshape(-1, 3)
    T = look_at(path, s.centre, up=UP)
    T[:, :3, :3] = T[:, :3, :3] @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # theta 90
    r = exact_samples(s, T)
    n = len(T)
    K = s.intrinsics
    arrays = dict(r, camera_pose=T, pose=pose_to_thesis(T), valid=r["reason"] == 0,
                  target_pose=s.target_pose, outline=s.target.outline,
                  intrinsics=np.array([K.fx, K.fy, K.cx, K.cy]),
                  image_size=np.array([K.width, K.height]),
                  segment=np.repeat(np.arange(n_goals), steps).astype(np.int32))  # fmt: skip
    assert n == n_goals * steps
    meta = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "source": "record",
            "reason_names": REASONS}  # fmt: skip
    return Dataset(arrays, meta)


def _plant(ds: Dataset, k: int, seed=1) -> tuple[Dataset, np.ndarray]:
    rng = np.random.default_rng(seed)
    idx = rng.choice(ds.n, k, replace=False)
    arrays = {key: v.copy() for key, v in ds.arrays.items()}
    arrays["pose"][idx, 2] += rng.uniform(400, 800, k)  # a wrong z reading
    arrays["pose"][idx, 3] += rng.choice([-1, 1], k) * rng.uniform(60, 90, k)
    arrays["m"][idx] *= rng.uniform(2.5, 4.0, k)[:, None, None]  # a second blob, glare
    return Dataset(arrays, dict(ds.meta)), idx


def test_tukey_quartiles_follow_the_thesis_definition():
    odd = np.array([[1.0], [2], [3], [4], [5], [6], [7]])  # halves 1,2,3 and 5,6,7
    q1, q3 = tukey_quartiles(odd)
    assert q1[0] == 2 and q3[0] == 6
    even = np.array([[1.0], [2], [3], [4], [5], [6], [7], [8]])  # 1..4 and 5..8
    q1, q3 = tukey_quartiles(even)
    assert q1[0] == 2.5 and q3[0] == 6.5
    x = np.array([[1.0], [2], [3], [4], [5], [6], [7], [20]])  # upper fence 6.5 + 6
    assert iqr_flags(x).tolist() == [False] * 7 + [True]


def test_standardize_is_the_z_score():
    X = np.random.default_rng(0).normal(5, 3, (1000, 3))
    X[:, 2] = 1.0
    Z = standardize(X)
    np.testing.assert_allclose(Z[:, :2].mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(Z[:, :2].std(0), 1, atol=1e-12)
    assert np.all(Z[:, 2] == 0)


def test_local_noise_equals_sklearn_dbscan():
    rng = np.random.default_rng(4)
    Z = np.vstack([rng.normal(0, 0.4, (1500, 5)), rng.normal(3, 0.8, (300, 5)),
                   rng.uniform(-6, 6, (60, 5))])  # fmt: skip
    a, ma = dbscan_noise(Z, method="dbscan")
    b, mb = dbscan_noise(Z, method="local")
    assert ma == "dbscan" and mb == "local"
    assert 0 < a.sum() < len(Z) and np.array_equal(a, b)
    _, m = dbscan_noise(Z)  # auto picks DBSCAN itself at this size
    assert m == "dbscan"


def test_planted_outliers_are_removed_and_little_else():
    ds, planted = _plant(_trajectory_dataset(), 20)
    cleaned, rep, removed = clean(ds, method="local")
    assert removed[planted].all()
    others = np.delete(removed, planted)
    assert others.sum() <= 0.02 * ds.n  # sparse ends of fast close-up motions
    assert rep.removed == removed.sum() and rep.iqr_found >= 20 and rep.dbscan_found >= 20
    assert cleaned.n == ds.n - rep.removed
    assert rep.removed <= min(rep.iqr_found, rep.dbscan_found)


def test_invalid_samples_pass_through_or_are_dropped():
    ds = _trajectory_dataset(n_goals=10, steps=60)
    ds.arrays["valid"][:5] = False
    ds.arrays["reason"][:5] = 1
    ds.arrays["m"][:5] = np.nan
    X, idx = feature_matrix(ds)
    assert len(idx) == ds.n - 5 and X.shape[1] == 16 and np.isfinite(X).all()
    kept, rep, _ = clean(ds)
    assert rep.n_tested == ds.n - 5 and (~kept["valid"]).sum() == 5
    kept, rep, _ = clean(ds, drop_invalid=True)
    assert kept["valid"].all() and rep.invalid_dropped == 5


def test_cli_clean_reports_counts(tmp_path):
    ds, _ = _plant(_trajectory_dataset(n_goals=12, steps=80), 8)
    src = save_dataset(ds, tmp_path / "in.npz")
    out = tmp_path / "out.npz"
    res = CliRunner().invoke(dataset_app, ["clean", str(src), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "found by IQR" in res.output and "found by DBSCAN" in res.output
    assert "removed (both)" in res.output
    back = load_dataset(out)
    assert 0 < ds.n - back.n <= 8 + 0.02 * ds.n
    assert "segment" in back


@pytest.mark.parametrize("method", ["nope"])
def test_bad_method(method):
    with pytest.raises(Exception, match="method"):
        dbscan_noise(np.zeros((5, 2)), method=method)
