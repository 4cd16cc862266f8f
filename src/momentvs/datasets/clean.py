"""Outlier removal of thesis 3.4.1: IQR fences and DBSCAN, a sample removed when both flag it.

Inputs (the columns both tests look at)
---------------------------------------
The 16 columns of a valid sample: its pose as the thesis prints it (x, y, z [mm], rx, ry, rz
[deg], rx in [0, 360)) and the ten raw moments of order <= 3 (m00, m10, m01, m20, m11, m02,
m30, m21, m12, m03), the DNN's ten inputs (thesis 5.5.1). Invalid samples (NaN moments) are
not tested and are passed through unchanged (``drop_invalid=True`` removes them).

* IQR (eqs. 3.9-3.10): per column, ``Q1`` and ``Q3`` are the medians of the lower and upper
  halves (the overall median excluded when the count is odd, as 3.4.1 defines them); a sample
  is flagged when any column lies outside ``[Q1 - 1.5 IQR, Q3 + 1.5 IQR]``.
* DBSCAN (MinPts 4, eps 1): on the z-scored columns, ``(v - mean) / std`` per column over the
  valid samples (the z-score of eq. 5.5; a constant column is left at 0). A sample is flagged
  when DBSCAN labels it noise.

Large data sets
---------------
``sklearn.cluster.DBSCAN`` keeps every point's eps-neighbourhood in memory; in dense regions
of 600,000 samples that is billions of indices. Only the *noise* label is needed here, and it
is local: a point is a core point when at least MinPts points (itself included) lie within
eps, and noise when it is not a core point and no core point lies within eps. ``method=
"local"`` computes exactly that with scikit-learn's k-d tree: the distance to the MinPts-th
nearest neighbour of every point (O(N MinPts) memory) decides the core points, then the
nearest core point of each non-core point decides between border and noise. It gives the
same noise set as ``sklearn.cluster.DBSCAN`` (tested), in bounded memory and faster (600,000
exact-path samples: about 2 min and 1.2 GB on this machine's 2 cores; DBSCAN itself took 80 s
for 100,000). ``method="auto"`` runs ``sklearn.cluster.DBSCAN`` itself up to
``dbscan_max`` (20,000) samples when its neighbourhoods, estimated by counting the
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
    "dbscan_noise",
    "feature_matrix",
    "iqr_flags",
    "standardize",
    "tukey_quartiles",
]

MOMENT_IJ = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3))
COLUMNS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg") + tuple(
    f"m{i}{j}" for i, j in MOMENT_IJ
)
IQR_K = 1.5
MIN_PTS = 4
EPS = 1.0


def feature_matrix(ds: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """The 16 tested columns (module docstring) of the valid samples, and their indices."""
    idx = np.flatnonzero(ds["valid"] & np.isfinite(ds["m"][:, 0, 0]))
    m = ds["m"][idx]
    cols = [ds["pose"][idx]] + [m[:, i, j][:, None] for i, j in MOMENT_IJ]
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


def standardize(X: np.ndarray) -> np.ndarray:
    """z-score per column, ``(v - mean) / std`` (eq. 5.5); constant columns become 0."""
    X = np.asarray(X, dtype=float)
    sd = X.std(axis=0)
    return (X - X.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def _local_noise(Z: np.ndarray, eps: float, min_pts: int, n_jobs: int | None) -> np.ndarray:
    from sklearn.neighbors import NearestNeighbors

    k = min(min_pts, len(Z))
    nn = NearestNeighbors(n_neighbors=k, algorithm="kd_tree", n_jobs=n_jobs).fit(Z)
    dist, _ = nn.kneighbors(Z)
    core = (dist[:, -1] <= eps) if k == min_pts else np.zeros(len(Z), bool)
    noise = ~core
    if core.any() and noise.any():
        nc = NearestNeighbors(n_neighbors=1, algorithm="kd_tree", n_jobs=n_jobs).fit(Z[core])
        d1, _ = nc.kneighbors(Z[noise])
        cand = np.flatnonzero(noise)
        noise[cand[d1[:, 0] <= eps]] = False
    return noise


def _neighbourhood_bytes(Z: np.ndarray, eps: float, rng: np.random.Generator) -> float:
    from sklearn.neighbors import KDTree

    probe = Z[rng.choice(len(Z), size=min(2000, len(Z)), replace=False)]
    counts = KDTree(Z).query_radius(probe, eps, count_only=True)
    return float(counts.mean()) * len(Z) * 8.0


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
) -> tuple[np.ndarray, str]:
    """DBSCAN noise flags of the rows of ``Z`` and the method used (module docstring).

    ``method``: ``"dbscan"`` (``sklearn.cluster.DBSCAN``), ``"local"`` (exact noise set in
    O(N MinPts) memory) or ``"auto"``.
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
    return _local_noise(Z, eps, min_pts, n_jobs), method


@dataclass
class CleanReport:
    """Counts as thesis 3.4.1 reports them (Table: found by IQR, by DBSCAN, removed)."""

    n_in: int
    n_tested: int
    iqr_found: int
    dbscan_found: int
    removed: int
    invalid_dropped: int
    method: str

    @property
    def n_out(self) -> int:
        return self.n_in - self.removed - self.invalid_dropped

    def lines(self) -> list[str]:
        return [
            f"samples in: {self.n_in} ({self.n_tested} valid, tested)",
            f"found by IQR (1.5 IQR fences): {self.iqr_found}",
            f"found by DBSCAN (MinPts {MIN_PTS}, eps {EPS:g}, {self.method}): {self.dbscan_found}",
            f"removed (both): {self.removed}",
            f"invalid dropped: {self.invalid_dropped}",
            f"samples out: {self.n_out}",
        ]


def clean(
    ds: Dataset,
    *,
    iqr_k: float = IQR_K,
    eps: float = EPS,
    min_pts: int = MIN_PTS,
    method: str = "auto",
    drop_invalid: bool = False,
    n_jobs: int | None = None,
) -> tuple[Dataset, CleanReport, np.ndarray]:
    """Remove the samples both IQR and DBSCAN flag (thesis 3.4.1).

    Returns the cleaned data set, the report and the boolean mask of removed samples.
    """
    X, idx = feature_matrix(ds)
    removed = np.zeros(ds.n, dtype=bool)
    if len(idx) >= 2:
        f_iqr = iqr_flags(X, iqr_k)
        f_db, used = dbscan_noise(standardize(X), eps, min_pts, method=method, n_jobs=n_jobs)
    else:
        f_iqr = f_db = np.zeros(len(idx), bool)
        used = method
    removed[idx[f_iqr & f_db]] = True
    keep = ~removed
    invalid = ~np.isin(np.arange(ds.n), idx)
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
    )
    return ds.take(keep), report, removed
