"""Train / validation / test splits: the thesis' rule (3.4, 5.5) and plain random splits.

Thesis rule (3.4, Fig. 3.16; 5.5 step 1): training = all synthetic data + half of the real
data; the other half of the real data is split evenly into validation and test. The real data
is shuffled first (seeded); with ``by_segment=True`` whole recorded motions (the ``segment``
field of :mod:`.record`) go to one side, so that neighbouring frames of one motion do not end
up in both training and test (the thesis shuffles single samples, the default here).

Random split: one seeded shuffle of all samples, cut at the given fractions.
"""

from __future__ import annotations

import numpy as np

from momentvs.datasets.store import Dataset, concat
from momentvs.errors import InputError

__all__ = ["random_split", "split_indices", "thesis_split"]


def split_indices(n: int, fractions, rng: np.random.Generator) -> list[np.ndarray]:
    """Shuffle ``range(n)`` and cut it at ``fractions`` (normalized to sum to 1)."""
    f = np.asarray(fractions, dtype=float)
    if f.ndim != 1 or len(f) < 1 or np.any(f < 0) or not f.sum() > 0:
        raise InputError(f"fractions must be non-negative numbers with a positive sum, got {f}")
    perm = rng.permutation(n)
    cuts = np.round(np.cumsum(f / f.sum())[:-1] * n).astype(int)
    return [np.sort(p) for p in np.split(perm, cuts)]


def _grouped(groups: np.ndarray, fractions, rng) -> list[np.ndarray]:
    ids = np.unique(groups)
    parts = split_indices(len(ids), fractions, rng)
    return [np.flatnonzero(np.isin(groups, ids[p])) for p in parts]


def random_split(ds: Dataset, fractions=(0.8, 0.1, 0.1), seed: int = 0) -> dict[str, Dataset]:
    """Plain random split into ``train``, ``val``, ``test`` at ``fractions``."""
    if len(fractions) != 3:
        raise InputError(f"give three fractions (train, val, test), got {len(fractions)}")
    parts = split_indices(ds.n, fractions, np.random.default_rng(seed))
    return {k: ds.take(p) for k, p in zip(("train", "val", "test"), parts, strict=True)}


def thesis_split(
    synthetic: list[Dataset], real: list[Dataset], seed: int = 0, by_segment: bool = False
) -> dict[str, Dataset]:
    """The thesis' split (module docstring); outputs carry a per-sample ``synthetic`` flag."""
    if not real:
        raise InputError("the thesis split needs real (recorded) data: give --real FILE")
    rng = np.random.default_rng(seed)
    r = concat(real, synthetic=[False] * len(real))
    if by_segment:
        if "segment" not in r:
            raise InputError(f"{r.path}: --by-segment needs the field 'segment' (recorded data)")
        parts = _grouped(r["segment"], (0.5, 0.25, 0.25), rng)
    else:
        parts = split_indices(r.n, (0.5, 0.25, 0.25), rng)
    real_train, val, test = (r.take(p) for p in parts)
    train = concat(list(synthetic) + [real_train], synthetic=[True] * len(synthetic) + [False])
    return {"train": train, "val": val, "test": test}
