"""Outlier removal of thesis 3.4.1: joint IQR fence, DBSCAN noise, removal when both flag."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import ks_2samp
from typer.testing import CliRunner

from momentvs.cli.dataset import dataset_app
from momentvs.datasets.clean import (
    COLUMNS,
    clean,
    core_distances,
    dbscan_noise,
    feature_matrix,
    iqr_flags,
    sparse_flags,
    standardize,
    tukey_quartiles,
)
from momentvs.datasets.generate import exact_samples, generate
from momentvs.datasets.outliers import (
    append_rows,
    catch_rates,
    inject_gross_outliers,
)
from momentvs.datasets.sampler import UP, PoseSampler
from momentvs.datasets.store import (
    FORMAT,
    REASONS,
    SCHEMA_VERSION,
    Dataset,
    load_dataset,
    save_dataset,
)
from momentvs.errors import InputError
from momentvs.geometry import look_at, pose_to_thesis

N_EXACT = 100_000  # the k-d tree cleans it in ~3 s; DBSCAN's density means something here
N_RENDER = 20_000  # ~5 s to render on 2 workers
KS_ALPHA = 0.05  # level of the two-sample KS test per pose coordinate
POSE = ("x", "y", "z", "rx", "ry", "rz")


@pytest.fixture(scope="module")
def exact_set(tmp_path_factory) -> Dataset:
    path = tmp_path_factory.mktemp("clean") / "exact.npz"
    generate(path, N_EXACT, seed=11, mode="exact")
    return load_dataset(path)


@pytest.fixture(scope="module")
def render_set(tmp_path_factory) -> Dataset:
    path = tmp_path_factory.mktemp("clean") / "render.npz"
    generate(path, N_RENDER, seed=12, mode="render", workers=2)
    return load_dataset(path)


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


# ---------------------------------------------------------------------------------------------
# Clean data keep their samples and their pose distribution


@pytest.mark.parametrize("which", ["exact_set", "render_set"])
def test_clean_data_lose_under_one_percent_and_keep_their_pose_distribution(which, request):
    ds = request.getfixturevalue(which)
    kept, rep, removed = clean(ds, n_jobs=-1)
    assert rep.n_tested == ds["valid"].sum() > 0.99 * ds.n
    assert rep.removed / rep.n_tested < 0.01, rep.lines()
    p = {name: ks_2samp(kept["pose"][:, j], ds["pose"][:, j]).pvalue for j, name in enumerate(POSE)}
    assert min(p.values()) > KS_ALPHA, p
    # the close range (z < 250 mm, the largest areas) keeps its share of the data
    near = ds["pose"][:, 2] < 250
    assert abs(np.mean(kept["pose"][:, 2] < 250) - near.mean()) < 0.002


def test_gross_outliers_are_caught(exact_set):
    k = 100  # of each kind: 0.3 % of the rows in all, like the thesis' 1,777 of ~633,000
    ds, kind = inject_gross_outliers(exact_set, k)
    _, rep, removed = clean(ds, n_jobs=-1)
    catch = catch_rates(removed, kind)
    assert catch["out of box"] >= 0.95 and catch["merged blob"] >= 0.95, catch
    # a pose of another sample along the look-at's y/rx or x/ry coupling leaves the image
    # almost unchanged: a few of those stay (6-10 %, module docstring)
    assert catch["mislabelled"] >= 0.85, catch
    assert removed[kind > 0].mean() >= 0.95, catch
    assert removed[kind == 0].mean() < 0.01
    assert rep.removed <= min(rep.iqr_found, rep.dbscan_found)


def test_per_column_fences_cannot_see_a_pose_of_another_sample(exact_set):
    ds, kind = inject_gross_outliers(exact_set.take(slice(0, 30_000)), 60, seed=6)
    _, _, joint = clean(ds, n_jobs=-1)
    _, _, cols = clean(ds, iqr="columns", n_jobs=-1)
    assert (
        catch_rates(cols, kind)["mislabelled"] < 0.2 < 0.8 < catch_rates(joint, kind)["mislabelled"]
    )
    assert catch_rates(cols, kind)["out of box"] == 1.0


def test_one_wild_value_does_not_set_the_scale(exact_set):
    ds = exact_set.take(slice(0, 30_000))
    _, _, before = clean(ds, n_jobs=-1)
    wild = ds.take([0])
    wild.arrays["pose"] = wild["pose"] + np.array([[0, 0, 1e7, 0, 0, 0]])  # 10 km up
    _, _, after = clean(append_rows(ds, dict(wild.arrays)), n_jobs=-1)
    assert after[-1]
    assert np.mean(after[:-1] != before) < 1e-3


# ---------------------------------------------------------------------------------------------
# The parts


def test_tukey_quartiles_follow_the_thesis_definition():
    odd = np.array([[1.0], [2], [3], [4], [5], [6], [7]])  # halves 1,2,3 and 5,6,7
    q1, q3 = tukey_quartiles(odd)
    assert q1[0] == 2 and q3[0] == 6
    even = np.array([[1.0], [2], [3], [4], [5], [6], [7], [8]])  # 1..4 and 5..8
    q1, q3 = tukey_quartiles(even)
    assert q1[0] == 2.5 and q3[0] == 6.5
    x = np.array([[1.0], [2], [3], [4], [5], [6], [7], [20]])  # upper fence 6.5 + 6
    assert iqr_flags(x).tolist() == [False] * 7 + [True]


def test_sparse_flags_fence_the_log_distance():
    d = np.exp(np.array([0.0, 1, 2, 3, 4, 5, 6, 7, 20]))  # log: halves 0..3, 5..20
    assert sparse_flags(d).tolist() == [False] * 8 + [True]  # fence 5.5 + 1.5 * 4 = 11.5
    dup = np.r_[np.zeros(50), d]  # duplicates (distance 0) neither count nor get flagged
    assert sparse_flags(dup).tolist() == [False] * 58 + [True]


def test_standardize_is_the_z_score_of_the_fenced_values():
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 5, (1000, 3))
    X[:, 2] = 1.0
    Z = standardize(X, None)  # eq. 5.5 as printed
    np.testing.assert_allclose(Z[:, :2].mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(Z[:, :2].std(0), 1, atol=1e-12)
    assert np.all(Z[:, 2] == 0)
    np.testing.assert_allclose(standardize(X), Z, atol=1e-12)  # uniform: nothing outside
    wild = np.vstack([X, [1e9, 1e9, 1.0]])
    np.testing.assert_allclose(standardize(wild)[:-1], Z, atol=0.01)
    assert np.all(np.abs(standardize(wild, None)[:-1, :2]) < 0.1)  # what the plain one does


def test_local_noise_equals_sklearn_dbscan():
    rng = np.random.default_rng(4)
    Z = np.vstack([rng.normal(0, 0.4, (1500, 5)), rng.normal(3, 0.8, (300, 5)),
                   rng.uniform(-6, 6, (60, 5))])  # fmt: skip
    a, ma = dbscan_noise(Z, method="dbscan")
    b, mb = dbscan_noise(Z, method="local")
    assert ma == "dbscan" and mb == "local"
    assert 0 < a.sum() < len(Z) and np.array_equal(a, b)
    c, _ = dbscan_noise(Z, method="local", core_dist=core_distances(Z))
    assert np.array_equal(a, c)
    _, m = dbscan_noise(Z)  # auto picks DBSCAN itself at this size
    assert m == "dbscan"
    _, m = dbscan_noise(Z, dbscan_max=1000)  # and the bounded-memory path above it
    assert m == "local"


def test_core_distance_counts_the_point_itself():
    Z = np.array([[0.0], [1], [3], [6], [10]])
    np.testing.assert_array_equal(core_distances(Z, 2), [1, 1, 2, 3, 4])
    assert np.all(np.isinf(core_distances(Z[:3], 4)))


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
    assert len(idx) == ds.n - 5 and X.shape[1] == len(COLUMNS) and np.isfinite(X).all()
    kept, rep, _ = clean(ds)
    assert rep.n_tested == ds.n - 5 and (~kept["valid"]).sum() == 5
    kept, rep, _ = clean(ds, drop_invalid=True)
    assert kept["valid"].all() and rep.invalid_dropped == 5


# ---------------------------------------------------------------------------------------------
# Bad input and the command line


@pytest.mark.parametrize(
    "field, value, said",
    [("pose", np.inf, "'pose'"), ("pose", np.nan, "'pose'"), ("m", np.inf, "'m'"),
     ("mu", np.nan, "'mu'")],
)  # fmt: skip
def test_non_finite_values_name_the_file_and_the_field(tmp_path, field, value, said):
    ds = _trajectory_dataset(n_goals=4, steps=50)
    ds.arrays[field][7] = value  # sample 7 is valid
    path = save_dataset(ds, tmp_path / "bad.npz")
    with pytest.raises(InputError, match=rf"bad\.npz: field {said} .*sample 7"):
        clean(load_dataset(path))
    res = CliRunner().invoke(dataset_app, ["clean", str(path), "--out", str(tmp_path / "o.npz")])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert "error:" in res.output and "bad.npz" in res.output and said in res.output


@pytest.mark.parametrize(
    "kw", [{"eps": 0.0}, {"eps": np.inf}, {"min_pts": 0}, {"min_pts": 2.5}, {"iqr_k": -1.0},
           {"iqr": "both"}, {"method": "nope"}],
)  # fmt: skip
def test_bad_settings(kw):
    with pytest.raises(InputError, match=next(iter(kw))):
        clean(_trajectory_dataset(n_goals=3, steps=20), **kw)


@pytest.mark.parametrize("method", ["nope"])
def test_bad_method(method):
    with pytest.raises(Exception, match="method"):
        dbscan_noise(np.zeros((5, 2)), method=method)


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
    args = ["--iqr", "columns", "--eps", "1.5", "--min-pts", "5"]
    res = CliRunner().invoke(dataset_app, ["clean", str(src), "--out", str(out), *args])
    assert res.exit_code == 0, res.output
    assert "fences per column" in res.output and "MinPts 5, eps 1.5" in res.output


def test_cli_clean_help_states_the_decision():
    res = CliRunner().invoke(dataset_app, ["clean", "--help"])
    text = " ".join(res.output.split())
    for said in ("z-score", "5.5", "3.10", "core distance", "a_n", "eta", "[0, 1]"):
        assert said in text, said
