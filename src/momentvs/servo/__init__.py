"""Visual servo control: the IBVS law (eq. 2.7), feature sets, the loop, its live runtime.

Modules: :mod:`.law` (eq. 2.7), :mod:`.interface` (the FeatureSet protocol: View, Reference,
plane providers, pose estimators), :mod:`.moment_sets` and :mod:`.pose_sets` (the sets),
:mod:`.feature_sets` (the built-in ones, Table 5.11's gains), :mod:`.loop` (the loop and its
log), :mod:`.adapters` (simulated robots and frame sources), :mod:`.build` (the one
composition root), :mod:`.live` (pacing, timing, safe stop), :mod:`.metrics` (thesis 5.6).
Nothing here imports :mod:`momentvs.learn` or :mod:`momentvs.datasets`: learned models (a
pose estimator, trained function features) are handed in from outside
(:mod:`momentvs.experiments.methods`).
"""
