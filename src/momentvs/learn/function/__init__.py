"""Function features of thesis ch. 4: F = A/B of trainable monomials of moments
(eqs. 4.1-4.6), their costs (eqs. 4.9-4.16), training and evaluation.

Modules, from the bottom up: ``structure`` (terms, F and L_F in numpy), ``sweeps`` (the camera
sweeps of 4.5), ``config`` (options, weights, result), ``io`` (saved models), ``model`` (the
torch module), ``kernels`` (fused numba closed form), ``costs`` (cost functions I, II, III),
``train`` (data and optimization), ``evaluate`` (tables, sweeps, constrained servo, plots).
torch is imported by ``model``, ``kernels``, ``costs`` and ``train`` only.
"""
