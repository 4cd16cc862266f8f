"""Compiled (numba) kernels imported on first use, so that importing momentvs does not import
numba."""

from __future__ import annotations

import importlib
import os
import tempfile
from pathlib import Path

__all__ = ["configure_numba_cache", "lazy_kernel"]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def configure_numba_cache(environ=os.environ, package_dir: Path | None = None) -> str | None:
    """Make numba's on-disk cache of the compiled kernels writable, before numba is imported.

    numba caches next to the sources (``__pycache__``) or in ``NUMBA_CACHE_DIR``; when neither
    can be written (a read-only install, a bad ``NUMBA_CACHE_DIR``) a kernel would fail at
    import. Then ``NUMBA_CACHE_DIR`` is pointed at a writable folder (``~/.cache/momentvs/
    numba``, else the system's temporary folder). Returns the folder chosen, or None when the
    setting was left alone.
    """
    here = Path(__file__).resolve().parent if package_dir is None else Path(package_dir)
    given = environ.get("NUMBA_CACHE_DIR")
    if given and _writable(Path(given)):
        return None
    if not given and _writable(here / "__pycache__"):
        return None
    for folder in (Path.home() / ".cache" / "momentvs" / "numba",
                   Path(tempfile.gettempdir()) / f"momentvs-numba-{os.getuid()}"):  # fmt: skip
        if _writable(folder):
            environ["NUMBA_CACHE_DIR"] = str(folder)
            return str(folder)
    return None  # nothing writable: numba will say so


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
