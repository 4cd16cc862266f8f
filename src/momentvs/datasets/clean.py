"""Outlier removal of thesis 3.4.1: IQR and DBSCAN (MinPts 4, eps 1), removed when both flag.

What the thesis fixes and what it leaves open
---------------------------------------------
3.4.1 fixes the rule, an example "is only flagged as an outlier if both IQR and DBSCAN mark
it", the fences ``Q1 - 1.5 IQR``, ``Q3 + 1.5 IQR`` (eqs. 3.9-3.10, ``Q1``, ``Q3`` the medians
of the lower and upper halves), DBSCAN's MinPts 4 and eps 1, and the outcome: of its 434,528
synthetic and 198,588 real samples, IQR found 109,563, DBSCAN 1,793, and the 1,777 both found
(0.28 %) were removed. It names neither the columns nor their scale. Its boxplots (Fig. 3.19)
are of the DNN's inputs, an entry of the data set is "the pose itself, the calculated image
moments, and the central moments" (3.4), and its one normalization is 5.4's: "Normalization
scales the values of datasets to a common range, typically between 0 and 1 [...] using the
mean and variance of the data through a process called z-score normalization" (eq. 5.5).

Decisions
---------
* Scale: the z-score of eq. 5.5 per column, so eps = 1 is one standard deviation of every
  column; the mean and standard deviation are those of the column's values inside its 1.5
  IQR fences (eq. 3.10), so that a few gross outliers do not set the scale (one pose 10 km
  off would otherwise squeeze z into 0.01 standard deviations). Not min-max to [0, 1]: there
  eps = 1 is a column's whole range, and DBSCAN flags none of 50,000 clean samples and none
  of 150 gross outliers, so that is not the scale in which the thesis' DBSCAN found 1,793.
* Columns (12, :data:`COLUMNS`): the pose as the thesis prints it (x, y, z mm; rx, ry, rz
  deg, rx in [0, 360): the manipulator's reading, 3.4.1's "camera and manipulator
  readings") and the moments of order <= 2 expressed so that one standard deviation is about
  the same distance in pose across the workspace: ``a_n, x_n, y_n`` (eq. 2.38's ``a_n = Z*
  sqrt(a*/a)``, ``x_n = a_n x_g``, ``y_n = a_n y_g``, without the constant ``Z* sqrt(a*)``
  that the z-score removes), linear in the target's depth and position (for a parallel
  target their interaction matrices have -1 on v_z, v_x, v_y), and ``eta_pq = mu_pq /
  m00^(1 + (p+q)/2)``, p+q = 2 (Hu's scale normalization). The raw moments cannot share one
  eps: m00 ~ Z^-2 and mu_pq ~ Z^-(p+q+2), so their standard deviation is set by the
  close-range tail; far samples crowd within a fraction of eps while close ones lie eps
  apart. On the raw columns (z-scored pose and m_ij, m00..m03) the rule removed 10.2 % of
  100,000 clean exact samples (16.6 % of 50,000, 5.3 % of 200,000) and 24.8 % of 20,000
  rendered ones, mostly from z < 250 mm (KS p of z: 1e-135). The third-order eta_pq (the
  DNN's mu21, mu12, mu30, mu03) are left out: they vary least uniformly with the pose and
  doubled the clean removal (0.8 % of 50,000) without catching more outliers.
* IQR: the fences of eq. 3.10 on one joint statistic, the log of each sample's core distance
  (the distance to its MinPts-th nearest tested sample, itself included, in the z-scored
  columns): a sample is flagged when its neighbourhood is unusually sparse for this data set,
  ``log d > Q3 + 1.5 IQR`` (the log because a distance scales multiplicatively with density;
  samples at distance 0, duplicates, are never flagged and do not enter the quartiles).
  Per-column fences (``iqr="columns"``: flagged when any column lies outside its fences, as
  Fig. 3.19's boxplots read) see one column at a time: a pose of another sample lies inside
  every fence (2 % of such rows flagged), so the AND rule could never remove it. The joint
  fence also keeps the AND "robust and conservative" (3.4.1) below the thesis' size: eps is
  an absolute density threshold that clean data fall below when there are fewer samples (at
  20,000 rendered samples DBSCAN alone flags ~25 %), and the relative fence bounds what is
  removed to the unusually sparse ones (mostly at the corners of the Table 3.2 box).

Measured with the defaults (``tests/test_clean.py``): removed from clean data 0.4 % of
50,000 exact samples, 0.15 % of 100,000, 0.02 % of 200,000, 8 of 600,000, 0.6-0.8 % of
20,000 rendered ones (clean and realistic profiles); no pose coordinate's distribution moves
(KS p > 0.99). Of 100 gross outliers of each kind among 100,000 exact samples: 100 % of poses
moved 200-500 mm out of the Table 3.2 box, 100 % of moments of a segmentation that merged a
second blob (a square of 25-100 % of the target's area beside it), 91 % of poses of another
sample (90-94 % over other seeds and sizes; the original rule caught 100 %, 54 %, 25 % and
removed 10 % of the clean rows). The mislabelled rows left are the camera displaced along y
with a compensating rx (or x with ry) at a similar distance and rz: the look-at leaves an
almost unchanged image, the coupling that 5.5's DNN also finds hardest.

Inputs
------
Only valid samples are tested; the others are passed through unchanged (``drop_invalid=True``
removes them). Poses must be finite, and valid samples need finite moments with m00 > 0:
otherwise :class:`~momentvs.errors.InputError` names the file and the field.

Large data sets
---------------
``sklearn.cluster.DBSCAN`` keeps every point's eps-neighbourhood in memory; in dense regions of
600,000 samples that can be billions of indices. Only the *noise* label is needed, and it is
local: a point is a core point when at least MinPts points (itself included) lie within eps,
and noise when it is not a core point and no core point lies within eps. ``method="local"``
computes exactly that with scipy's k-d tree: the core distance of every point (O(N MinPts)
memory, the distances the joint IQR uses) decides the core points, then the nearest core
point of each non-core point decides between border and noise. It gives the same noise set as
``sklearn.cluster.DBSCAN`` (tested), in bounded memory: on this machine's 2 cores cleaning
200,000 exact samples takes 7-10 s (the original rule: 32-76 s), 600,000 about 36 s and
1.1 GB with the data set loaded. ``method="auto"`` runs ``sklearn.cluster.DBSCAN`` itself up
to ``dbscan_max`` (20,000) samples when its neighbourhoods, estimated by counting the
eps-neighbours of 2,000 random samples, fit ``memory_budget`` bytes, and ``local`` otherwise.
Nothing is subsampled or chunked: the noise set is exact at any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from momentvs.datasets.store import Dataset
from momentvs.errors import InputError

__all__ = [
    "COLUMNS",
    "CleanReport",
    "clean",
    "core_distances",
    "dbscan_noise",
    "feature_matrix",
    "iqr_flags",
    "sparse_flags",
    "standardize",
    "tukey_quartiles",
]

ETA_PQ = ((2, 0), (1, 1), (0, 2))
COLUMNS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg", "a_n", "x_n", "y_n") + tuple(
    f"eta{p}{q}" for p, q in ETA_PQ
)
IQR_K = 1.5
MIN_PTS = 4
EPS = 1.0
IQR_MODES = ("joint", "columns")


def _bad(ds: Dataset, field: str, what: str, bad: np.ndarray) -> InputError:
    """The error naming the file, the field and the samples ``bad`` (indices)."""
    return InputError(
        f"{ds.path}: field {field!r} {what} in {bad.size} sample(s) (first: sample {bad[0]})"
    )


def feature_matrix(ds: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """The 12 :data:`COLUMNS` (module docstring) of the valid samples, and their indices.

    Raises
    ------
    InputError
        Naming the file and the field: a pose that is not finite, or a valid sample whose
        moments are not finite or whose m00 is not positive.
    """
    pose = np.asarray(ds["pose"], dtype=float)
    bad = ~np.all(np.isfinite(pose), axis=1)
    if bad.any():
        raise _bad(ds, "pose", "is not finite (NaN or inf)", np.flatnonzero(bad))
    idx = np.flatnonzero(np.asarray(ds["valid"], bool))
    m = np.asarray(ds["m"], dtype=float)[idx, :3, :3]
    mu = np.asarray(ds["mu"], dtype=float)[idx, :3, :3]
    for name, arr in (("m", m), ("mu", mu)):
        bad = ~np.all(np.isfinite(arr), axis=(1, 2))
        if bad.any():
            raise _bad(ds, name, "is not finite (NaN or inf) although 'valid' is set", idx[bad])
    m00 = m[:, 0, 0]
    if np.any(m00 <= 0):
        raise _bad(ds, "m", "has m00 <= 0 although 'valid' is set", idx[m00 <= 0])
    a_n = 1.0 / np.sqrt(m00)
    cols = [pose[idx], a_n[:, None], (a_n * m[:, 1, 0] / m00)[:, None],
            (a_n * m[:, 0, 1] / m00)[:, None]]  # fmt: skip
    cols += [(mu[:, p, q] / m00 ** (1.0 + (p + q) / 2.0))[:, None] for p, q in ETA_PQ]
    return np.hstack(cols), idx


def tukey_quartiles(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Q1``, ``Q3`` per column as 3.4.1 defines them (medians of the lower, upper halves)."""
    X = np.sort(np.asarray(X, dtype=float), axis=0)
    n = X.shape[0]
    if n < 2:
        raise InputError(f"quartiles need at least 2 samples, got {n}")
    half = n // 2
    lower, upper = X[:half], X[n - half :]
    return np.median(lower, axis=0), np.median(upper, axis=0)


def iqr_flags(X: np.ndarray, k: float = IQR_K) -> np.ndarray:
    """True where any column lies outside the fences ``Q1 - k IQR``, ``Q3 + k IQR`` (3.10)."""
    q1, q3 = tukey_quartiles(X)
    iqr = q3 - q1
    return np.any((X < q1 - k * iqr) | (X > q3 + k * iqr), axis=1)


def sparse_flags(dist: np.ndarray, k: float = IQR_K) -> np.ndarray:
    """True where ``log(dist)`` exceeds the upper fence ``Q3 + k IQR`` of eq. 3.10.

    The joint IQR of the module docstring, on core distances ``dist``; zero distances
    (duplicates) and infinite ones (fewer than MinPts samples) are never flagged and are left
    out of the quartiles.
    """
    dist = np.asarray(dist, dtype=float)
    pos = (dist > 0) & np.isfinite(dist)
    out = np.zeros(dist.shape, bool)
    if pos.sum() < 2:
        return out
    ld = np.log(dist[pos])
    q1, q3 = tukey_quartiles(ld[:, None])
    out[pos] = ld > q3[0] + k * (q3[0] - q1[0])
    return out


def standardize(X: np.ndarray, k: float | None = IQR_K) -> np.ndarray:
    """z-score per column, ``(v - mean) / std`` (eq. 5.5); constant columns become 0.

    ``mean`` and ``std`` are those of the column's values inside its fences ``Q1 - k IQR``,
    ``Q3 + k IQR`` (eq. 3.10), so that a few gross outliers do not set the scale of eps;
    ``k=None`` takes all values (eq. 5.5 as printed).
    """
    X = np.asarray(X, dtype=float)
    if k is None or len(X) < 2:
        mean, sd = X.mean(axis=0), X.std(axis=0)
    else:
        q1, q3 = tukey_quartiles(X)
        inside = (X >= q1 - k * (q3 - q1)) & (X <= q3 + k * (q3 - q1))
        cnt = inside.sum(axis=0)
        mean = np.where(inside, X, 0.0).sum(axis=0) / np.maximum(cnt, 1)
        sd = np.sqrt(np.where(inside, (X - mean) ** 2, 0.0).sum(axis=0) / np.maximum(cnt, 1))
        few = (cnt < 2) | (sd == 0)  # degenerate fences: the plain statistics
        mean = np.where(few, X.mean(axis=0), mean)
        sd = np.where(few, X.std(axis=0), sd)
    return (X - mean) / np.where(sd > 0, sd, 1.0)


def _workers(n_jobs: int | None) -> int:
    return 1 if n_jobs is None else int(n_jobs)


def core_distances(Z: np.ndarray, min_pts: int = MIN_PTS, n_jobs: int | None = None):
    """Distance from every row of ``Z`` to its ``min_pts``-th nearest row, itself included.

    ``inf`` when there are fewer than ``min_pts`` rows.
    """
    from scipy.spatial import cKDTree

    Z = np.asarray(Z, dtype=float)
    if len(Z) < min_pts:
        return np.full(len(Z), np.inf)
    d, _ = cKDTree(Z).query(Z, k=[min_pts], workers=_workers(n_jobs))
    return d[:, 0]


def _local_noise(Z, eps, min_pts, n_jobs, kd=None) -> np.ndarray:
    from scipy.spatial import cKDTree

    kd = core_distances(Z, min_pts, n_jobs) if kd is None else kd
    core = kd <= eps
    noise = ~core
    if core.any() and noise.any():
        d1, _ = cKDTree(Z[core]).query(Z[noise], k=1, workers=_workers(n_jobs))
        noise[np.flatnonzero(noise)[d1 <= eps]] = False
    return noise


def _neighbourhood_bytes(Z: np.ndarray, eps: float, rng: np.random.Generator) -> float:
    from scipy.spatial import cKDTree

    probe = Z[rng.choice(len(Z), size=min(2000, len(Z)), replace=False)]
    counts = cKDTree(Z).query_ball_point(probe, eps, return_length=True)
    return float(np.mean(counts)) * len(Z) * 8.0


def dbscan_noise(
    Z: np.ndarray,
    eps: float = EPS,
    min_pts: int = MIN_PTS,
    *,
    method: str = "auto",
    memory_budget: float = 2e9,
    dbscan_max: int = 20_000,
    n_jobs: int | None = None,
    seed: int = 0,
    core_dist: np.ndarray | None = None,
) -> tuple[np.ndarray, str]:
    """DBSCAN noise flags of the rows of ``Z`` and the method used (module docstring).

    ``method``: ``"dbscan"`` (``sklearn.cluster.DBSCAN``), ``"local"`` (exact noise set in
    O(N MinPts) memory) or ``"auto"``. ``core_dist``: :func:`core_distances` of ``Z``, if
    already computed (``local`` reuses them).
    """
    Z = np.asarray(Z, dtype=float)
    if method not in ("auto", "dbscan", "local"):
        raise InputError(f"method must be auto, dbscan or local, got {method!r}")
    if len(Z) == 0:
        return np.zeros(0, bool), method
    if method == "auto" and len(Z) > dbscan_max:
        method = "local"
    if method == "auto":
        est = _neighbourhood_bytes(Z, eps, np.random.default_rng(seed))
        method = "dbscan" if est <= memory_budget else "local"
    if method == "dbscan":
        from sklearn.cluster import DBSCAN

        labels = DBSCAN(eps=eps, min_samples=min_pts, n_jobs=n_jobs).fit(Z).labels_
        return labels == -1, method
    return _local_noise(Z, eps, min_pts, n_jobs, core_dist), method


@dataclass
class CleanReport:
    """Counts as thesis 3.4.1 reports them (found by IQR, by DBSCAN, removed) and settings."""

    n_in: int
    n_tested: int
    iqr_found: int
    dbscan_found: int
    removed: int
    invalid_dropped: int
    method: str
    iqr: str = "joint"
    iqr_k: float = IQR_K
    eps: float = EPS
    min_pts: int = MIN_PTS

    @property
    def n_out(self) -> int:
        return self.n_in - self.removed - self.invalid_dropped

    def lines(self) -> list[str]:
        how = ("upper fence of the log core distance" if self.iqr == "joint"
               else "fences per column")  # fmt: skip
        return [
            f"samples in: {self.n_in} ({self.n_tested} valid, tested)",
            f"found by IQR ({self.iqr_k:g} IQR {how}): {self.iqr_found}",
            f"found by DBSCAN (MinPts {self.min_pts}, eps {self.eps:g} on z-scores, "
            f"{self.method}): {self.dbscan_found}",
            f"removed (both): {self.removed}",
            f"invalid dropped: {self.invalid_dropped}",
            f"samples out: {self.n_out}",
        ]


def _check_settings(iqr_k, eps, min_pts, iqr, method) -> None:
    def number(v) -> float:
        try:
            return float(v)
        except (TypeError, ValueError):
            return float("nan")

    if method not in ("auto", "dbscan", "local"):
        raise InputError(f"method must be auto, dbscan or local, got {method!r}")
    if not (np.isfinite(number(iqr_k)) and number(iqr_k) >= 0):
        raise InputError(f"iqr_k must be a finite number >= 0, got {iqr_k!r}")
    if not (np.isfinite(number(eps)) and number(eps) > 0):
        raise InputError(f"eps must be a finite number > 0, got {eps!r}")
    if not (np.isfinite(number(min_pts)) and number(min_pts) >= 1 and number(min_pts) % 1 == 0):
        raise InputError(f"min_pts must be an integer >= 1, got {min_pts!r}")
    if iqr not in IQR_MODES:
        raise InputError(f"iqr must be {' or '.join(IQR_MODES)}, got {iqr!r}")


def clean(
    ds: Dataset,
    *,
    iqr_k: float = IQR_K,
    eps: float = EPS,
    min_pts: int = MIN_PTS,
    iqr: str = "joint",
    method: str = "auto",
    drop_invalid: bool = False,
    n_jobs: int | None = None,
) -> tuple[Dataset, CleanReport, np.ndarray]:
    """Remove the samples both IQR and DBSCAN flag (thesis 3.4.1, module docstring).

    Parameters
    ----------
    ds : Dataset
    iqr_k, eps, min_pts : float, float, int
        Fence factor (eq. 3.10), DBSCAN's eps (on z-scores) and MinPts; the thesis' defaults.
    iqr : "joint" or "columns"
        Fences on the log core distance, or per column (any column outside).
    method : "auto", "dbscan" or "local"
        How DBSCAN's noise set is computed (the same set).
    drop_invalid : bool
        Also drop the samples that are not valid.
    n_jobs : int, optional
        Threads of the neighbour searches (-1: all).

    Returns
    -------
    Dataset, CleanReport, ndarray
        The cleaned data set, the report and the boolean mask of removed samples.
    """
    _check_settings(iqr_k, eps, min_pts, iqr, method)
    min_pts = int(min_pts)
    X, idx = feature_matrix(ds)
    removed = np.zeros(ds.n, dtype=bool)
    used = method
    f_iqr = f_db = np.zeros(len(idx), bool)
    if len(idx) >= 2:
        Z = standardize(X)
        kd = core_distances(Z, min_pts, n_jobs)
        f_iqr = sparse_flags(kd, iqr_k) if iqr == "joint" else iqr_flags(X, iqr_k)
        f_db, used = dbscan_noise(Z, eps, min_pts, method=method, n_jobs=n_jobs, core_dist=kd)
    removed[idx[f_iqr & f_db]] = True
    keep = ~removed
    invalid = np.ones(ds.n, bool)
    invalid[idx] = False
    if drop_invalid:
        keep &= ~invalid
    report = CleanReport(
        n_in=ds.n,
        n_tested=len(idx),
        iqr_found=int(f_iqr.sum()),
        dbscan_found=int(f_db.sum()),
        removed=int(removed.sum()),
        invalid_dropped=int(invalid.sum()) if drop_invalid else 0,
        method=used,
        iqr=iqr,
        iqr_k=float(iqr_k),
        eps=float(eps),
        min_pts=min_pts,
    )
    return ds.take(keep), report, removed
