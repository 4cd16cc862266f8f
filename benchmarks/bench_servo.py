"""Servo loop timings: a simulated 100 s run at 30 Hz (target: at most 5 s of wall time).

Both frame paths are measured with the simulated Denso and the free camera: ``render`` (RGB
frames through the image pipeline) and ``exact`` (exact moments, no pixels).
"""

from __future__ import annotations

import time

from momentvs.experiments.runs import POSES_MM_DEG, SimConfig, run_sim


def main(duration_s: float = 100.0, method: str = "liu") -> dict:
    """Print and return wall times [s] of one 100 s run per (frames, robot) pair."""
    out = {}
    for frames in ("exact", "render"):
        for robot in ("free", "denso"):
            cfg = SimConfig(method=method, initial=POSES_MM_DEG["A"], duration_s=duration_s,
                            robot=robot, frames=frames)  # fmt: skip
            t0 = time.perf_counter()
            res = run_sim(cfg)
            wall = time.perf_counter() - t0
            n = res.summary["iterations"]
            out[f"{frames}_{robot}_s"] = wall
            print(f"{frames:6s} {robot:5s}: {duration_s:g} s at 30 Hz ({n} steps) in {wall:.2f} s "
                  f"wall ({wall / max(n, 1) * 1e3:.2f} ms/step)")  # fmt: skip
    return out


if __name__ == "__main__":
    main()
