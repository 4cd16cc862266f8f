"""Exceptions of momentvs: bad input is reported with what was wrong and what was expected."""

import math


class InputError(ValueError):
    """Input that cannot be used: wrong shape, dtype, non-finite values, degenerate geometry."""


def check_number(
    value,
    what: str,
    lo: float,
    hi: float,
    *,
    lo_open: bool = True,
    hi_open: bool = False,
    unit: str = "",
    integer: bool = False,
) -> float:
    """``value`` as a float when it is a finite number within ``lo..hi`` (open or closed at
    each end; ``integer``: a whole number), else the one InputError naming ``what``."""
    ok = False
    try:
        x = float(value)
        ok = math.isfinite(x) and (x > lo if lo_open else x >= lo)
        ok = ok and (x < hi if hi_open else x <= hi) and (not integer or x == int(x))
    except (TypeError, ValueError):
        pass
    if not ok:
        kind = "a whole number" if integer else "a finite number"
        span = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise InputError(f"{what} must be {kind} in {span}{' ' + unit if unit else ''}, "
                         f"got {value!r}")  # fmt: skip
    return x
