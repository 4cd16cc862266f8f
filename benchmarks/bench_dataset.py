"""Benchmark of data-set generation (thesis 3.4) and cleaning (3.4.1).

Run: ``python benchmarks/bench_dataset.py [--full]``. Prints:

* ``generate --render`` at 640x480 on 2 workers, clean and realistic profiles, samples/s
  (issue targets 5,000/s and 2,000/s; the thesis' RoboDK run made 9/s);
* ``generate --exact`` on 2 workers end to end (file written), and the exact path's compute
  alone in one process, samples/s (target 1,000,000/s);
* the file size per sample against the thesis' 405 MB / 434,528 = 932 bytes;
* cleaning (IQR + DBSCAN noise, ``local`` method) of 100,000 exact samples (``--full``:
  600,000, about 2 minutes).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from momentvs.learn.clean import clean
from momentvs.learn.dataset import GenerateConfig, compute_chunk, generate, load_dataset

THESIS_BYTES_PER_SAMPLE = 405e6 / 434528


def _rate(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> dict[str, float]:
    argv = sys.argv[1:] if argv is None else argv
    full = "--full" in argv
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        n_r = 4096
        for profile in ("clean", "realistic"):
            p = d / f"render-{profile}.npz"
            out[f"render_{profile}_per_s"] = _rate(
                lambda p=p, profile=profile: generate(
                    p, n_r, seed=1, mode="render", profile=profile, workers=2, chunk_size=512
                ),
                n_r,
            )
        n_e = 600_000
        pe = d / "exact.npz"
        out["exact_2workers_per_s"] = _rate(
            lambda: generate(pe, n_e, seed=1, mode="exact", workers=2), n_e
        )
        out["bytes_per_sample"] = pe.stat().st_size / n_e
        cfg = GenerateConfig(65536, 1, "d415-640x480", "pin", "clean", "exact", 65536)
        compute_chunk(GenerateConfig(64, 1, cfg.camera, "pin", "clean", "exact", 64), 0)
        out["exact_compute_1proc_per_s"] = _rate(lambda: compute_chunk(cfg, 0), cfg.n)
        ds = load_dataset(pe)
        n_c = n_e if full else 100_000
        sub = ds.take(slice(0, n_c))
        t0 = time.perf_counter()
        _, rep, _ = clean(sub, method="local", n_jobs=2)
        out[f"clean_{n_c}_s"] = time.perf_counter() - t0
    print("generate --render, 640x480, 2 workers (target 5,000/s clean, 2,000/s realistic):")
    print(f"  clean      {out['render_clean_per_s']:10.0f} samples/s")
    print(f"  realistic  {out['render_realistic_per_s']:10.0f} samples/s")
    print("generate --exact (target 1,000,000/s):")
    print(f"  2 workers, file written  {out['exact_2workers_per_s']:10.0f} samples/s")
    print(f"  compute, one process     {out['exact_compute_1proc_per_s']:10.0f} samples/s")
    print(f"file size: {out['bytes_per_sample']:.0f} bytes/sample "
          f"(thesis {THESIS_BYTES_PER_SAMPLE:.0f})")  # fmt: skip
    print(f"clean {n_c} samples: {out[f'clean_{n_c}_s']:.1f} s "
          f"(IQR {rep.iqr_found}, DBSCAN {rep.dbscan_found}, removed {rep.removed})")  # fmt: skip
    return out


if __name__ == "__main__":
    main()
