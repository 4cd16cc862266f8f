"""Visual servo control: the IBVS law (eq. 2.7), feature sets, the servo loop, metrics (5.6).

Modules: :mod:`.law`, :mod:`.feature_sets`, :mod:`.loop`, :mod:`.metrics`. Nothing here
imports :mod:`momentvs.learn` or :mod:`momentvs.datasets`: a learned pose estimator is handed
in from outside.
"""
