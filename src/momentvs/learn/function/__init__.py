"""Function features of thesis ch. 4: F = A/B of trainable monomials of moments
(eqs. 4.1-4.6), their costs (eqs. 4.12-4.16), training and evaluation."""
