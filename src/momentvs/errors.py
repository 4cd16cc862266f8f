"""Exceptions of momentvs: bad input is reported with what was wrong and what was expected."""


class InputError(ValueError):
    """Input that cannot be used: wrong shape, dtype, non-finite values, degenerate geometry."""
