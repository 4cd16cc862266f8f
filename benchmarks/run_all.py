"""Run every benchmark in this folder (`make bench`); print each figure beside its baseline and
write them all to ``bench.json``.

Usage: ``python benchmarks/run_all.py [--quick] [--out FILE] [--only NAME,...]``. ``--quick``
runs small sizes (a check of the benches, not figures to quote); ``--out`` defaults to
``bench.json`` at the repository root; ``--only`` runs the named benches (``vision`` or
``bench_vision``). A bench that fails is reported with its error in the file and the others
still run; the exit status is then 1. The file's format is in ``_figures.py``.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
import traceback
from pathlib import Path

from _figures import ROOT, Report, document, write_json

HERE = Path(__file__).resolve().parent


def _arg(argv: list[str], name: str, default=None):
    return argv[argv.index(name) + 1] if name in argv else default


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    out = Path(_arg(argv, "--out", ROOT / "bench.json"))
    only = _arg(argv, "--only")
    names = (
        None
        if only is None
        else {n if n.startswith("bench_") else f"bench_{n}" for n in only.split(",")}
    )
    paths = [p for p in sorted(HERE.glob("bench_*.py")) if names is None or p.stem in names]
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    figures, benches = [], {}
    t_all = time.perf_counter()
    for path in paths:
        print(f"== {path.stem}" + (" (quick)" if quick else ""), flush=True)
        report = Report(path.stem)
        t0 = time.perf_counter()
        error = None
        try:
            _load(path).run(report, quick)
        except Exception as exc:  # one bench's failure must not hide the others' figures
            traceback.print_exc()
            error = f"{type(exc).__name__}: {exc}"
        wall = time.perf_counter() - t0
        benches[path.stem] = {
            "wall_s": wall,
            "figures": len(report.figures),
            "error": error,
            "load_average_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        }
        figures += report.figures
        print(f"-- {path.stem}: {len(report.figures)} figures in {wall:.1f} s\n", flush=True)
    wall_all = time.perf_counter() - t_all
    doc = document(figures, quick=quick, wall_s=wall_all, benches=benches, load_start=load)
    write_json(out, doc)
    failed = [k for k, v in benches.items() if v["error"]]
    missed = [f"{f.bench}:{f.name}" for f in figures if f.meets_target is False]
    print(f"{len(figures)} figures from {len(paths)} benches in {wall_all:.0f} s -> {out}")
    if quick:
        print("quick: small sizes, not figures to quote (the targets are for the full sizes)")
    elif missed:
        print(f"targets missed ({len(missed)}): {', '.join(missed)}")
    if failed:
        print(f"FAILED: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
