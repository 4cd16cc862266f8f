"""Data sets for learning (thesis 3.4, 3.4.1): pose sampling, generation, recording, cleaning.

Modules: :mod:`.sampler` (random camera poses of Table 3.2), :mod:`.dataset` (generation, the
``.npz`` schema, loading with validation), :mod:`.record` (recording during robot motion),
:mod:`.clean` (IQR + DBSCAN outlier removal), :mod:`.split` (train / validation / test).

Importing this package imports neither torch nor scikit-learn (the latter only when cleaning).
"""

from .dataset import (
    FORMAT,
    REASONS,
    SCHEMA_VERSION,
    Dataset,
    GenerateSummary,
    generate,
    load_dataset,
)
from .sampler import PoseSampler, derive_tilt_limits

__all__ = [
    "FORMAT",
    "REASONS",
    "SCHEMA_VERSION",
    "Dataset",
    "GenerateSummary",
    "PoseSampler",
    "derive_tilt_limits",
    "generate",
    "load_dataset",
]
