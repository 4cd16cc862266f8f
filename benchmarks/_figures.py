"""Figures of the benchmarks: each measured value beside a baseline measured in the same run.

A bench module has ``run(report, quick)``, which measures and calls :meth:`Report.add` once a
figure, and ``main(argv)``, which runs it alone (``--quick``: small sizes; ``--out FILE``:
write its figures as JSON). ``run_all.py`` collects every bench's figures in ``bench.json``.

A figure is ``value`` (in ``unit``) and ``baseline_value`` (same unit) of ``baseline``;
``ratio = value / baseline_value``; ``better`` says which way is better ("lower" for times,
errors and sizes, "higher" for rates), so ``gain`` (the factor by which the figure beats the
baseline, > 1 better) is ``1 / ratio`` or ``ratio``. ``target`` is the target on ``value``
(None where there is none), ``target_ratio`` one on ``ratio``, ``thesis`` the thesis' figure
in ``unit`` where it has one that is not the baseline, ``readme`` the row of README's
"Results" table the figure backs.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

SCHEMA = 1
ROOT = Path(__file__).resolve().parent.parent


@dataclass
class Figure:
    """One measured figure and its baseline (module docstring)."""

    bench: str
    name: str
    value: float
    unit: str
    baseline: str
    baseline_value: float
    better: str
    ratio: float
    gain: float
    target: float | None = None
    target_ratio: float | None = None
    meets_target: bool | None = None
    thesis: float | None = None
    readme: str | None = None
    note: str = ""

    def as_dict(self) -> dict:
        """JSON-ready (non-finite floats as None)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def _meets(value: float, target: float | None, better: str) -> bool | None:
    if target is None:
        return None
    return bool(value <= target if better == "lower" else value >= target)


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return str(x)
    a = abs(x)
    if a != 0 and (a < 1e-2 or a >= 1e6):
        return f"{x:.3g}"
    return f"{x:,.4g}" if a >= 1000 else f"{x:.4g}"


@dataclass
class Report:
    """The figures of one bench (or of all, in ``run_all.py``), printed as they are added."""

    bench: str = ""
    figures: list[Figure] = field(default_factory=list)

    def add(
        self,
        name: str,
        value: float,
        unit: str,
        baseline: str,
        baseline_value: float,
        *,
        better: str | None = None,
        target: float | None = None,
        target_ratio: float | None = None,
        thesis: float | None = None,
        readme: str | None = None,
        note: str = "",
        words: tuple[str, str] = ("faster", "slower"),
    ) -> Figure:
        """Record and print one figure; ``better`` defaults to "higher" for rates (a unit
        with "/s"), "lower" otherwise; ``words`` name a gain above and below 1."""
        if better is None:
            better = "higher" if "/s" in unit else "lower"
        if better not in ("lower", "higher"):
            raise ValueError(f"better must be 'lower' or 'higher', got {better!r}")
        value, baseline_value = float(value), float(baseline_value)
        ratio = value / baseline_value if baseline_value else math.inf
        gain = ratio if better == "higher" else (1.0 / ratio if ratio else math.inf)
        meets = _meets(value, target, better)
        if target_ratio is not None:
            ok = _meets(ratio, target_ratio, better)
            meets = ok if meets is None else (meets and ok)
        fig = Figure(
            bench=self.bench,
            name=name,
            value=value,
            unit=unit,
            baseline=baseline,
            baseline_value=baseline_value,
            better=better,
            ratio=ratio,
            gain=gain,
            target=target,
            target_ratio=target_ratio,
            meets_target=meets,
            thesis=thesis,
            readme=readme,
            note=note,
        )
        self.figures.append(fig)
        print(self.line(fig, words), flush=True)
        return fig

    @staticmethod
    def line(fig: Figure, words=("faster", "slower")) -> str:
        """Two lines: the figure (target, verdict, thesis), then the baseline and the ratio."""
        head = f"  {fig.name:<40} {_fmt(fig.value):>10} {fig.unit}"
        cmp = "<=" if fig.better == "lower" else ">="
        if fig.target is not None:
            head += f"   target {cmp} {_fmt(fig.target)}"
        if fig.target_ratio is not None:
            head += f"   target ratio {cmp} {_fmt(fig.target_ratio)}"
        if fig.meets_target is not None:
            head += " (meets)" if fig.meets_target else " (MISSES)"
        if fig.thesis is not None:
            head += f"   thesis {_fmt(fig.thesis)}"
        g = fig.gain
        if not g > 0:
            how = "no ratio"
        else:
            how = f"{g:.3g}x {words[0]}" if g >= 1 else f"{1 / g:.3g}x {words[1]}"
        tail = (
            f"      vs {fig.baseline}: {_fmt(fig.baseline_value)} {fig.unit}; "
            f"ratio {_fmt(fig.ratio)} ({how})"
        )
        if fig.note:
            tail += f"; {fig.note}"
        return head + "\n" + tail


def machine() -> dict:
    """What the figures were measured on."""
    import numpy as np

    info = {
        "cpu_count": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    for dist in ("numba", "opencv-python-headless", "torch", "scikit-image", "scikit-learn"):
        try:
            info[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            info[dist] = None
    try:
        rev = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = None
    info["git_revision"] = rev
    return info


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def document(
    figures: list[Figure], *, quick: bool, wall_s: float, benches: dict, load_start=None
) -> dict:
    """The content of ``bench.json``."""
    mach = machine()
    mach["load_average_start"] = load_start
    return {
        "schema": SCHEMA,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "quick": quick,
        "wall_s": wall_s,
        "machine": mach,
        "benches": benches,
        "figures": [f.as_dict() for f in figures],
    }


def write_json(path, doc: dict) -> Path:
    """Write ``doc`` (strict JSON: no NaN) to ``path``."""
    path = Path(path)
    path.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return path


def standalone(bench: str, run, argv: list[str] | None = None) -> Report:
    """``main`` of a bench module: ``[--quick] [--out FILE]``."""
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    report = Report(bench)
    t0 = time.perf_counter()
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    run(report, quick)
    if "--out" in argv:
        out = argv[argv.index("--out") + 1]
        doc = document(
            report.figures,
            quick=quick,
            wall_s=time.perf_counter() - t0,
            benches={bench: {"wall_s": time.perf_counter() - t0, "error": None}},
            load_start=load,
        )
        write_json(out, doc)
    return report


# --- timing helpers ---------------------------------------------------------------------------


def median_s(fn, n: int, warmup: int = 1) -> float:
    """Median seconds of ``n`` calls of ``fn`` after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def best_s(fn, repeat: int) -> float:
    """Best of ``repeat`` timed calls [s] (no warm-up)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


@contextlib.contextmanager
def numpy_path(*caches: list):
    """Force the numpy reference path: each compiled-kernel cache (a module-level list of
    :func:`momentvs.compiled.lazy_kernel`) set to ``[None]``, restored afterwards."""
    saved = [list(c) for c in caches]
    for c in caches:
        c[:] = [None]
    try:
        yield
    finally:
        for c, s in zip(caches, saved, strict=True):
            c[:] = s
