"""Benchmark of data-set generation (thesis 3.4) and cleaning (3.4.1).

Run: ``python benchmarks/bench_dataset.py [--full]``. Prints:

* ``generate --render`` of 40,960 samples at 640x480 on 2 workers, clean and realistic
  profiles, samples/s (issue targets 5,000/s and 2,000/s; the thesis' RoboDK run made 9/s);
* ``generate --exact`` on 2 workers end to end (file written; each run starts with the previous
  file removed and the page cache written out, see :func:`_flushed`), and the exact path's compute
  alone in one process (the compiled kernel on all the process' CPUs), samples/s (target
  1,000,000/s), with the numpy reference path's figure and the ratio, measured in the same run;
  medians of several runs (the machine is shared), with the CPU time per sample of all threads
  (on a busy machine the steadier figure: 2 free cores make about 2 / CPU samples per us);
* the file size per sample against the thesis' 405 MB / 434,528 = 932 bytes;
* cleaning (IQR + DBSCAN noise, ``local`` method) of 100,000 exact samples (``--full``:
  600,000, about 2 minutes).
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from momentvs.datasets.clean import clean
from momentvs.datasets.exact_kernel import default_threads
from momentvs.datasets.generate import GenerateConfig, compute_chunk, generate
from momentvs.datasets.store import load_dataset

THESIS_BYTES_PER_SAMPLE = 405e6 / 434528


def _rate(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t0)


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


def main(argv: list[str] | None = None) -> dict[str, float]:
    argv = sys.argv[1:] if argv is None else argv
    full = "--full" in argv
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        n_r = 40960  # 20 chunks a profile: the workers' start-up (a second) counts little
        for profile in ("clean", "realistic"):
            p = d / f"render-{profile}.npz"
            out[f"render_{profile}_per_s"] = _rate(
                lambda p=p, profile=profile: generate(
                    p, n_r, seed=1, mode="render", profile=profile, workers=2
                ),
                n_r,
            )
        n_e = 600_000
        pe = d / "exact.npz"
        generate(d / "warm.npz", 64, seed=1, mode="exact")  # compile / load the kernel
        out["exact_2workers_per_s"], out["exact_2workers_cpu_us"] = _median_rate(
            lambda: generate(pe, n_e, seed=1, mode="exact", workers=2), n_e, 5,
            setup=lambda: _flushed(pe),
        )  # fmt: skip
        out["bytes_per_sample"] = pe.stat().st_size / n_e
        os.sync()  # the last file's write-back would otherwise run during the compute figures
        cfg = GenerateConfig(65536, 1, "d415-640x480", "pin", "clean", "exact", 65536)
        out["exact_compute_1proc_per_s"], out["exact_compute_cpu_us"] = _median_rate(
            lambda: compute_chunk(cfg, 0), cfg.n, 7
        )
        out["exact_numpy_1proc_per_s"], _ = _median_rate(
            lambda: compute_chunk(cfg, 0, reference=True), cfg.n, 3
        )
        ds = load_dataset(pe)
        n_c = n_e if full else 100_000
        sub = ds.take(slice(0, n_c))
        t0 = time.perf_counter()
        _, rep, _ = clean(sub, method="local", n_jobs=2)
        out[f"clean_{n_c}_s"] = time.perf_counter() - t0
    print("generate --render, 640x480, 2 workers (target 5,000/s clean, 2,000/s realistic):")
    print(f"  clean      {out['render_clean_per_s']:10.0f} samples/s")
    print(f"  realistic  {out['render_realistic_per_s']:10.0f} samples/s")
    ratio = out["exact_compute_1proc_per_s"] / out["exact_numpy_1proc_per_s"]
    print(f"generate --exact (target 1,000,000/s; medians; {default_threads()} CPUs):")
    print(f"  2 workers, file written  {out['exact_2workers_per_s']:10.0f} samples/s "
          f"(CPU {out['exact_2workers_cpu_us']:.2f} us/sample)")  # fmt: skip
    print(f"  compute, one process     {out['exact_compute_1proc_per_s']:10.0f} samples/s "
          f"(CPU {out['exact_compute_cpu_us']:.2f} us/sample)")  # fmt: skip
    print(f"  numpy reference path     {out['exact_numpy_1proc_per_s']:10.0f} samples/s "
          f"(compiled / numpy = {ratio:.1f}x)")  # fmt: skip
    print(f"file size: {out['bytes_per_sample']:.0f} bytes/sample "
          f"(thesis {THESIS_BYTES_PER_SAMPLE:.0f})")  # fmt: skip
    print(f"clean {n_c} samples: {out[f'clean_{n_c}_s']:.1f} s "
          f"(IQR {rep.iqr_found}, DBSCAN {rep.dbscan_found}, removed {rep.removed})")  # fmt: skip
    return out


if __name__ == "__main__":
    main()
