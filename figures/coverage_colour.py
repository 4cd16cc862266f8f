"""Coverage moments under the ``realistic`` profile's lighting: the target's and the plate's
colours read as their means (this package before) or as affine models across the block (now,
:mod:`momentvs.vision.pipeline`).

For the shipped pin (``thesis-lab``) and the hook marker of ``figures/pipeline_marker.py``,
each of four single lightings (the seeds of ``train pipeline``'s held-out tests) renders the
same frames once and reads them both ways. The score is what the moments themselves say about
the pose: the pose that fits them best under the exact moment model of the outline, searched
from the true pose (Gauss-Newton, :class:`~momentvs.learn.dnn.refine.Refiner` with no prior;
features weighted by the covariance of their error over all the marker's frames of the
reading). A model that reads the moments cannot do better than that on average (the network's
error sits on top of it), so it is the floor of the DNN features of issue 16.

    python figures/coverage_colour.py --out docs/coverage_colour.md [--n 1024]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
SEEDS = (1000011, 1000012, 1000013, 1000014)  # train pipeline's test lightings (seed 0)
COLOURS = ("mean", "affine")
READINGS = ("binary",) + COLOURS  # the thesis' mask, then the two coverage readings


def readings(setup: str, seed: int, n: int, profile: str | None = None) -> dict:
    """True poses (n, 6), the exact features (n, 21) and, per reading (:data:`READINGS`), the
    features of frames of one lighting (``seed``; the set-up's profile unless ``profile``; NaN
    rows where a reading found no valid target)."""
    from momentvs.datasets.exact_kernel import exact_fields
    from momentvs.datasets.sampler import PoseSampler
    from momentvs.learn.dnn.inputs import input_matrix
    from momentvs.learn.dnn.refine import FEATURES
    from momentvs.setup.files import load_setup
    from momentvs.sim.profiles import needs_light_check
    from momentvs.sim.render import Renderer
    from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

    su = load_setup(setup)
    box, rz = su.workspace("coverage colour frames")
    sampler = PoseSampler(su.target, su.camera, su.target_pose, box, rz)
    T, _ = sampler.sample(n, np.random.default_rng(seed))
    profile = profile or su.profile
    renderer = Renderer(su.target, su.camera, profile, seed=[seed, 2**31])
    pipes = {c: ImagePipeline(PipelineConfig.for_target(
        su.target, tracking=False, moments="binary" if c == "binary" else "coverage",
        coverage_colour="affine" if c == "binary" else c,
        light_check=needs_light_check(profile)), su.camera) for c in READINGS}  # fmt: skip
    out = {c: np.full((n, len(FEATURES)), np.nan) for c in READINGS}
    for i in range(n):
        frame = renderer.render(camera_pose=T[i], target_pose=su.target_pose)
        for c, pipe in pipes.items():
            res = pipe.process(frame, full_frame=True)
            if res.valid:
                out[c][i] = input_matrix(res.moments.m[None], res.moments.mu[None], FEATURES)[0]
    ex = exact_fields(sampler, T, 0.0)
    out["pose"], out["exact"] = ex["pose"], input_matrix(ex["m"], ex["mu"], FEATURES)
    out["fx_fy"] = (su.camera.fx, su.camera.fy)
    return out


def moment_errors(s: dict) -> dict[str, tuple[float, float, float]]:
    """Per reading: the centroid error (px) median and largest, and the median relative error of
    m00, against the exact moments of the same frames."""
    fx, fy = s["fx_fy"]
    res = {}
    for c in READINGS:
        ok = np.all(np.isfinite(s[c]), axis=1)
        f, e = s[c][ok], s["exact"][ok]
        px = np.hypot((f[:, 1] - e[:, 1]) * fx, (f[:, 2] - e[:, 2]) * fy)
        res[c] = (float(np.median(px)), float(px.max()),
                  float(np.median(np.abs(f[:, 0] / e[:, 0] - 1))))  # fmt: skip
    return res


def floor(setup: str, sets: list[dict]) -> dict[str, list[dict]]:
    """Per colour reading and lighting: the average scaled MAE and the mean error (6,) of the
    pose that fits the moments best (module docstring)."""
    from momentvs.learn.dnn.evaluate import _wrapped_error, mae_tables
    from momentvs.learn.dnn.refine import FEATURES, Refiner
    from momentvs.setup.files import load_setup

    su = load_setup(setup)
    K = su.camera
    scene = dict(camera="own", target=su.target.name, target_pose=su.target_pose,
                 outline=su.target.outline, intrinsics=(K.fx, K.fy, K.cx, K.cy, K.width,
                                                        K.height))  # fmt: skip
    exact = Refiner(np.zeros(len(FEATURES)), np.eye(len(FEATURES)), np.eye(6), **scene)
    res = {}
    for c in COLOURS:
        ok = [np.all(np.isfinite(s[c]), axis=1) for s in sets]
        resid = np.concatenate([s[c][k] - exact.exact_features(s["pose"][k])
                                for s, k in zip(sets, ok, strict=True)])  # fmt: skip
        bias = resid.mean(0)
        weight = np.linalg.cholesky(np.linalg.inv(np.cov((resid - bias).T))).T
        fit = Refiner(bias, weight, 1e-9 * np.eye(6), iterations=3, **scene)
        res[c] = []
        for s, k in zip(sets, ok, strict=True):
            truth = s["pose"][k]
            f = s[c][k]
            p = fit.refine_features(truth, f)
            res[c].append({"n": int(k.sum()),
                           "scaled": mae_tables(truth, p)["average_scaled_mae"],
                           "mean_error": _wrapped_error(p, truth).mean(0).tolist()})  # fmt: skip
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/coverage_colour.md"))
    ap.add_argument("--n", type=int, default=1024, help="frames per lighting")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pipeline_marker import HOOK, SETUP

    rows, table = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "hook.json").write_text(json.dumps(HOOK))
        (Path(tmp) / "setup.json").write_text(json.dumps(SETUP))
        hook = str(Path(tmp) / "setup.json")
        for label, setup in (("pin (thesis-lab)", "thesis-lab"),
                             ("hook (figures/pipeline_marker.py)", hook)):  # fmt: skip
            sets = []
            for seed in SEEDS:
                sets.append(readings(setup, seed, args.n))
                print(f"{label}: lighting {seed} read", file=sys.stderr, flush=True)
            table[label] = floor(setup, sets)
            if setup == "thesis-lab":
                clean = readings(setup, SEEDS[0], args.n, profile="clean")
                moments = {"clean": moment_errors(clean), "realistic": moment_errors(sets[0])}
    lines = [
        "# Coverage moments: mean colours against affine colour models",
        "",
        f"`python figures/coverage_colour.py --n {args.n}`: {args.n} realistic frames per "
        "lighting (four single lightings, the seeds of `train pipeline`'s held-out tests), "
        "each read with the target's and the plate's colours as their means (before) and as "
        "affine models across the block (now). The score is the pose that fits the moments "
        "best under the exact model, from the true pose: the floor of any pose estimate that "
        "reads these moments (the module docstring).",
        "",
        "| marker | lighting | mean colours: average scaled MAE | largest mean error | "
        "affine: average scaled MAE | largest mean error |",
        "|---|---|---|---|---|---|",
    ]
    names = ("x mm", "y mm", "z mm", "rx deg", "ry deg", "rz deg")

    def worst(e):
        k = int(np.argmax(np.abs(e)))
        return f"{e[k]:+.2f} {names[k]}"

    for label, res in table.items():
        for i, seed in enumerate(SEEDS):
            a, b = res["mean"][i], res["affine"][i]
            lines.append(f"| {label} | {seed} | {a['scaled']:.2e} | {worst(a['mean_error'])} | "
                         f"{b['scaled']:.2e} | {worst(b['mean_error'])} |")  # fmt: skip
            rows.append((label.split()[0], seed, a["scaled"], b["scaled"]))
        ma = np.mean([r["scaled"] for r in res["mean"]])
        mb = np.mean([r["scaled"] for r in res["affine"]])
        lines.append(f"| {label} | **mean** | **{ma:.2e}** | | **{mb:.2e}** | |")
    lines += ["", "![floor per lighting](coverage_colour.png)", "",
              f"## Moments of the pin's frames against the exact ones ({args.n} poses, lighting "
              f"{SEEDS[0]})", "",
              "| frames | reading | centroid error median / largest (px) | m00 error median |",
              "|---|---|---|---|"]
    names_r = {"binary": "binary mask (thesis)", "mean": "coverage, mean colours",
               "affine": "coverage, affine colours"}  # fmt: skip
    for prof, res in moments.items():
        for c in READINGS:
            med, big, a = res[c]
            lines.append(f"| {prof} | {names_r[c]} | {med:.5f} / {big:.5f} | {a:.2e} |")
    lines.append("")
    fig, ax = plt.subplots(figsize=(7, 3.4))
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r[2] for r in rows], 0.4, label="mean colours")
    ax.bar(x + 0.2, [r[3] for r in rows], 0.4, label="affine colour models")
    ax.set_xticks(x, [f"{r[0]}\n{r[1] - 1000010}" for r in rows])
    ax.set_ylabel("average scaled MAE of the\nbest-fitting pose")
    ax.set_xlabel("marker / single lighting")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=110)
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
