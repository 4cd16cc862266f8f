"""Data sets (thesis 3.4, 3.4.1): pose sampling, generation, the ``.npz`` store, recording,
cleaning, splitting and summaries.

Modules: :mod:`.sampler` (random camera poses of Table 3.2), :mod:`.generate` (generation),
:mod:`.store` (the schema, loading with validation, saving), :mod:`.npz_writer` (the in-place
writer), :mod:`.exact_kernel` (the compiled exact path), :mod:`.record` (recording during
robot motion), :mod:`.clean` (IQR + DBSCAN), :mod:`.split`, :mod:`.info`.
"""
