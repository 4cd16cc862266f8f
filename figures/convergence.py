"""README's servo tables, regenerated: which of Table 5.10's poses A-E each method converges
from (thesis 5.6: within 1 cm and 3 deg after 100 s at 30 Hz) in four settings, and a
Monte-Carlo over random poses of the data-set distribution.

    python figures/convergence.py [--out docs/convergence.md] [--workers 2] [--quick]

Writes the Markdown tables (and a JSON of every run beside them) and prints them; `make
figures` runs it. About 7 minutes on 2 cores (`--quick`: 20 s runs, poses A and B).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from momentvs.experiments.montecarlo import monte_carlo
from momentvs.experiments.runs import SimConfig, run_sim
from momentvs.setup.lab import POSES_MM_DEG

SETTINGS = {  # column -> SimConfig fields
    "free camera, exact moments": dict(robot="free", frames="exact"),
    "free camera, clean frames": dict(robot="free", frames="render", profile="clean"),
    "Denso, realistic frames (default)": dict(robot="denso", frames="render"),
    "Denso, realistic frames, binary mask": dict(robot="denso", frames="render",
                                                 moments="binary"),
}  # fmt: skip
ROWS = {  # row -> SimConfig fields
    "`liu`": dict(method="liu"),
    "`liu --gains tuned`": dict(method="liu", tuned=True),
    "`tahri`": dict(method="tahri"),
    "`chaumette`": dict(method="chaumette"),
    "`pbvs`": dict(method="pbvs"),
    "`dnn`": dict(method="dnn"),
    "`dnn --gains tuned`": dict(method="dnn", tuned=True),
}
MONTE_CARLO = dict(methods=("liu", "tahri", "chaumette", "pbvs"), n=20, seed=7,
                   config=dict(robot="free", frames="exact", duration_s=100.0))  # fmt: skip


def _run(job):
    row, col, pose, fields = job
    try:
        s = run_sim(SimConfig(initial=POSES_MM_DEG[pose], label=pose, **fields)).summary
    except Exception as exc:  # an unreachable start: reported, not fatal
        s = {"error": str(exc)}
    return row, col, pose, s


def _cell(runs: dict) -> str:
    ok = [p for p, s in runs.items() if s.get("converged")]
    if not ok:
        worst = [s for s in runs.values() if "final_error" in s]
        if not worst:
            return "none"
        e = np.array([list(s["final_error"].values()) for s in worst])
        return f"none ({np.abs(e[:, :3]).max(1).min():.0f} mm off at best)"
    e = np.array([list(runs[p]["final_error"].values()) for p in ok])
    t = [runs[p]["time_to_converge_s"] for p in ok]
    poses = "A-E" if ok == list("ABCDE") else " ".join(ok)
    return (f"{poses} ({np.abs(e[:, :3]).max():.2g} mm, {np.abs(e[:, 3:]).max():.2g} deg; "
            f"{min(t):.0f}-{max(t):.0f} s)")  # fmt: skip


def rms_against(results: dict, ours: str, theirs: str, col: str) -> str:
    """Average RMS pose error (translation mm, rotation deg) of two rows over the poses where
    both converge, and how much lower ours is (the thesis' headline, 5.6: 32 %)."""
    a, b = results[ours][col], results[theirs][col]
    both = [p for p in a if a[p].get("converged") and b.get(p, {}).get("converged")]
    if not both:
        return f"{ours} against {theirs}: no pose where both converge"

    def avg(runs, dofs):
        return float(np.mean([runs[p]["metrics"]["pose_error"][d]["rms"] for p in both
                              for d in dofs]))  # fmt: skip

    t = [avg(r, ("x", "y", "z")) for r in (a, b)]
    r = [avg(r, ("rx", "ry", "rz")) for r in (a, b)]
    return (
        f"{ours} against {theirs} ({col}, poses {' '.join(both)}): average RMS pose error "
        f"{t[0]:.1f} against {t[1]:.1f} mm and {r[0]:.2f} against {r[1]:.2f} deg "
        f"({100 * (1 - t[0] / t[1]):.0f} % and {100 * (1 - r[0] / r[1]):.0f} % lower)"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/convergence.md"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="20 s runs from A and B only")
    ap.add_argument("--from-json", type=Path, help="redraw the tables of a previous run's JSON")
    args = ap.parse_args(argv)
    if args.from_json is not None:
        doc = json.loads(args.from_json.read_text())
        print(render(doc["runs"], doc["monte_carlo"], doc["duration_s"], doc["poses"],
                     doc["wall_s"]))  # fmt: skip
        return 0
    duration = 20.0 if args.quick else 100.0
    poses = "AB" if args.quick else "ABCDE"
    jobs = [(r, c, p, {**rf, **cf, "duration_s": duration})
            for r, rf in ROWS.items() for c, cf in SETTINGS.items() for p in poses]  # fmt: skip
    t0 = time.perf_counter()
    results: dict = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for k, (row, col, pose, s) in enumerate(pool.map(_run, jobs), start=1):
            results.setdefault(row, {}).setdefault(col, {})[pose] = s
            print(f"\r{k}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    mc = MONTE_CARLO
    mc_cfg = SimConfig(method=mc["methods"][0], tuned=False, **mc["config"])
    n_mc = 4 if args.quick else mc["n"]
    carlo = monte_carlo(mc["methods"], n_mc, mc["seed"], mc_cfg)
    wall = time.perf_counter() - t0
    text = render(results, carlo, duration, poses, wall)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    doc = {"settings": SETTINGS, "rows": ROWS, "runs": results, "monte_carlo": carlo,
           "duration_s": duration, "poses": poses, "wall_s": wall,
           "base_config": asdict(SimConfig())}  # fmt: skip
    args.out.with_suffix(".json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    print(text)
    return 0


def render(results: dict, carlo: dict, duration: float, poses: str, wall: float) -> str:
    """The Markdown of :func:`main`'s runs."""
    n_mc = carlo["n"]
    mc = MONTE_CARLO
    lines = [
        "# Servo convergence (`make figures`: figures/convergence.py)",
        "",
        f"Converged (within 1 cm and 3 deg at the end of {duration:g} s at 30 Hz) from Table "
        f"5.10's poses {', '.join(poses)}; in brackets the largest final error of the converged "
        "runs and their times to converge.",
        "",
        "| method | " + " | ".join(SETTINGS) + " |",
        "|---" * (len(SETTINGS) + 1) + "|",
    ]
    for row in ROWS:
        lines.append(f"| {row} | " + " | ".join(_cell(results[row][c]) for c in SETTINGS) + " |")
    lines += ["", f"Monte-Carlo, {n_mc} random initial poses of the data-set distribution (seed "
              f"{mc['seed']}), free camera, exact moments, {mc['config']['duration_s']:g} s:", "",
              "| method | converged | 95 % Wilson interval |", "|---|---|---|"]  # fmt: skip
    for m, r in carlo["methods"].items():
        lo, hi = r["success_ci95"]
        lines.append(f"| `{m}` | {r['converged']}/{r['runs']} | {100 * lo:.0f}-{100 * hi:.0f} % |")
    col = "Denso, realistic frames (default)"
    lines += [
        "",
        "- " + rms_against(results, "`dnn`", "`liu`", col),
        "- " + rms_against(results, "`dnn --gains tuned`", "`liu --gains tuned`", col),
    ]
    n_runs = sum(len(c) for r in results.values() for c in r.values())
    lines += ["", f"({n_runs} runs and the Monte-Carlo in {wall:.0f} s.)"]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
