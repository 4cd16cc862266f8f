"""Benchmark of data-set generation (thesis 3.4) and cleaning (3.4.1).

Run: ``python benchmarks/bench_dataset.py [--quick] [--full] [--out FILE]``. Each figure beside
a baseline measured in the same run:

* ``generate --render`` of 40,960 samples at 640x480 on 2 workers, clean and realistic
  (targets 5,000/s and 2,000/s; the thesis' RoboDK run made 434,528 in 13 h, 9.3/s), against
  the reference path in one process: whole frames drawn and processed whole
  (``compute_chunk(reference=True)``, 2,048 samples, best of 2);
* ``generate --exact`` on 2 workers end to end, 600,000 samples (file written; each run starts
  with the previous file removed and the page cache written out, see :func:`_flushed`), and
  the exact path's compute alone in one process (the compiled kernel on all the process'
  CPUs), samples/s (target 1,000,000/s), against the numpy reference path in one process;
  medians of several runs (the machine is shared), with the CPU time per sample of all threads;
* the file size per sample against the thesis' 405 MB / 434,528 = 932 bytes (its target);
* cleaning (IQR + DBSCAN noise, ``local`` method) of 100,000 exact samples against
  ``sklearn.cluster.DBSCAN`` (``method="dbscan"``) on the same samples; ``--full`` adds all
  600,000 (about 2 minutes) against the 100,000 scaled linearly (DBSCAN's neighbourhoods of
  600,000 samples do not fit in memory).

``--quick``: 256 rendered (one process), 32,768 exact, 2,000 cleaned samples.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _figures import best_s, standalone
from momentvs.datasets.clean import clean
from momentvs.datasets.exact_kernel import default_threads
from momentvs.datasets.generate import GenerateConfig, compute_chunk, generate
from momentvs.datasets.store import load_dataset
from momentvs.setup.reference import table

README_RENDER = (
    "data set, rendered, `generate --render`, 2 workers, 40,960 samples, clean / realistic"
)
README_EXACT = (
    "data set, exact path: compute in one process / `generate --exact`, 2 workers, "
    "600,000 samples, file written"
)


def _thesis() -> tuple[float, float]:
    """The thesis' bytes per sample and samples per second (its RoboDK data set)."""
    t = table("dataset")
    n = t["synthetic_samples"]
    return t["synthetic_MB"] * 1e6 / n, n / (t["synthetic_hours"] * 3600.0)


def _median_rate(fn, n: int, repeats: int, setup=None) -> tuple[float, float]:
    """Median samples/s (wall clock) and median CPU microseconds per sample (all threads);
    ``setup()`` runs before each timed call."""
    rates, cpus = [], []
    for _ in range(repeats):
        if setup:
            setup()
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        rates.append(n / (time.perf_counter() - t0))
        cpus.append((time.process_time() - c0) / n * 1e6)
    return statistics.median(rates), statistics.median(cpus)


def _flushed(path: Path) -> None:
    """Remove the previous run's file and write the page cache out: a run does not pay for
    the disk writes and the freeing of its predecessor's 470 MB (a single run would not)."""
    path.unlink(missing_ok=True)
    os.sync()


def _rendered(report, d: Path, quick: bool, thesis_rate: float) -> None:
    n_r = 256 if quick else 40960  # full: 20 chunks a profile, the workers' start-up counts little
    workers = 1 if quick else 2  # quick: no worker processes to start
    chunk = 128 if quick else None
    n_ref = 64 if quick else 2048
    for profile, target in (("clean", 5000.0), ("realistic", 2000.0)):
        p = d / f"render-{profile}.npz"
        t0 = time.perf_counter()
        generate(p, n_r, seed=1, mode="render", profile=profile, workers=workers, chunk_size=chunk)
        rate = n_r / (time.perf_counter() - t0)
        p.unlink()
        cfg = GenerateConfig(n_ref, 1, "d415-640x480", "pin", profile, "render", n_ref)
        # best of 2 (the first also builds the renderer and the pipeline)
        ref = n_ref / best_s(lambda cfg=cfg: compute_chunk(cfg, 0, reference=True), 2)
        report.add(
            f"dataset_render_{profile}",
            rate,
            "samples/s",
            "whole frames, one process (compute_chunk reference=True)",
            ref,
            target=target,
            thesis=thesis_rate,
            readme=README_RENDER,
            note=f"{n_r} samples, {workers} worker(s), file written",
        )


def _exact(report, d: Path, quick: bool, thesis_bytes: float) -> Path:
    n_e = 32768 if quick else 600_000
    pe = d / "exact.npz"
    generate(d / "warm.npz", 64, seed=1, mode="exact")  # compile / load the kernel
    rate2, cpu2 = _median_rate(
        lambda: generate(pe, n_e, seed=1, mode="exact", workers=2),
        n_e,
        1 if quick else 5,
        setup=lambda: _flushed(pe),
    )
    size = pe.stat().st_size / n_e
    os.sync()  # the last file's write-back would otherwise run during the compute figures
    n_c = 16384 if quick else 65536
    cfg = GenerateConfig(n_c, 1, "d415-640x480", "pin", "clean", "exact", n_c)
    rate1, cpu1 = _median_rate(lambda: compute_chunk(cfg, 0), cfg.n, 2 if quick else 7)
    n_np = 4096 if quick else 65536
    cfg_np = GenerateConfig(n_np, 1, "d415-640x480", "pin", "clean", "exact", n_np)
    ref, _ = _median_rate(lambda: compute_chunk(cfg_np, 0, reference=True), n_np, 1 if quick else 3)
    threads = default_threads()
    report.add(
        "dataset_exact_generate_2workers",
        rate2,
        "samples/s",
        "numpy reference path, one process",
        ref,
        target=1e6,
        readme=README_EXACT,
        note=f"{n_e} samples, file written, CPU {cpu2:.2f} us/sample",
    )
    report.add(
        "dataset_exact_compute_1proc",
        rate1,
        "samples/s",
        "numpy reference path, one process",
        ref,
        target=1e6,
        readme=README_EXACT,
        note=f"compiled, {threads} threads, CPU {cpu1:.2f} us/sample",
    )
    report.add(
        "dataset_bytes_per_sample",
        size,
        "bytes",
        "thesis (405 MB / 434,528 samples)",
        thesis_bytes,
        target=thesis_bytes,
        readme="file size per sample",
        words=("smaller", "larger"),
    )
    return pe


def _clean_s(ds, n: int, method: str):
    sub = ds.take(slice(0, n))
    t0 = time.perf_counter()
    _, rep, removed = clean(sub, method=method, n_jobs=2)
    return time.perf_counter() - t0, rep, removed


def _cleaning(report, pe: Path, quick: bool, full: bool) -> None:
    import sklearn.cluster  # noqa: F401  (imported before timing)
    import sklearn.neighbors  # noqa: F401

    ds = load_dataset(pe)
    n_c = 2000 if quick else 100_000
    t_local, rep, removed = _clean_s(ds, n_c, "local")
    t_db, _, removed_db = _clean_s(ds, n_c, "dbscan")
    same = "same removals" if (removed == removed_db).all() else "REMOVALS DIFFER"
    report.add(
        f"clean_{n_c}",
        t_local,
        "s",
        "sklearn.cluster.DBSCAN (method='dbscan')",
        t_db,
        note=f"IQR {rep.iqr_found}, DBSCAN {rep.dbscan_found}, removed {rep.removed}; {same}",
    )
    if full:  # DBSCAN's neighbourhoods of 600,000 samples do not fit in memory
        t_all, rep, _ = _clean_s(ds, ds.n, "local")
        report.add(
            f"clean_{ds.n}",
            t_all,
            "s",
            f"clean_{n_c}, scaled linearly",
            t_local * ds.n / n_c,
            note=f"removed {rep.removed}",
        )


def run(report, quick: bool = False, full: bool = False) -> None:
    """Add the generation, size and cleaning figures to ``report``."""
    thesis_bytes, thesis_rate = _thesis()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _rendered(report, d, quick, thesis_rate)
        pe = _exact(report, d, quick, thesis_bytes)
        _cleaning(report, pe, quick, full)


def main(argv: list[str] | None = None):
    argv = sys.argv[1:] if argv is None else argv
    full = "--full" in argv
    return standalone("bench_dataset", lambda r, q: run(r, q, full), argv)


if __name__ == "__main__":
    main()
