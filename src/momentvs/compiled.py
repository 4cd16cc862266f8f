"""Compiled (numba) kernels imported on first use, so that importing momentvs does not import
numba."""

from __future__ import annotations

import importlib

__all__ = ["lazy_kernel"]


def lazy_kernel(cache: list, module: str, name: str | None = None):
    """``module`` (or its attribute ``name``), imported into ``cache`` on the first call; None
    where numba is missing (the caller then takes its numpy path). ``cache`` is the caller's
    module-level list, so a test can force the numpy path by setting it to ``[None]``."""
    if not cache:
        try:
            mod = importlib.import_module(module)
        except ImportError:  # pragma: no cover - numba is a dependency
            cache.append(None)
        else:
            cache.append(mod if name is None else getattr(mod, name))
    return cache[0]
