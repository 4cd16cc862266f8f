"""DNN pose-feature inference per frame (target: at most 0.2 ms on the CPU, issue 6).

Measured for the shipped model (or ``model`` given): the network alone on one view's moments
(inputs + forward pass, numpy), and the servo feature set's ``measure`` (network + PBVS error
and interaction matrix), the per-frame cost the servo loop pays on top of the image pipeline;
and the refinement with the exact moment model (:mod:`momentvs.learn.dnn.refine`, used by
``evaluate dnn``, not by the servo loop) per sample in a batch of 10,000 and for one view
(compiled, and the batched numpy path on one sample).
"""

from __future__ import annotations

import time

import numpy as np


def _per_call_us(fn, n: int) -> float:
    fn()
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main(model=None, n: int = 2000) -> dict:
    """Print and return microseconds per frame (best of 5 rounds of ``n`` calls)."""
    from momentvs.geometry import pose_from_thesis
    from momentvs.learn.dnn.model import load_model
    from momentvs.servo.feature_sets import FEATURE_SETS, DNNFeatureSet
    from momentvs.sim.truth import camera_from_target, exact_moments

    mdl = load_model(model)
    view = exact_moments(camera_from_target(pose_from_thesis(314.05, 37.05, 413.32, 166.21,
                                                             -11.40, -16.25)))  # fmt: skip
    base = FEATURE_SETS["dnn"]
    fs = DNNFeatureSet(base.name, base.features, base.gains,
                       model_path=None if model is None else str(model))  # fmt: skip
    ref = fs.reference(view.moments, view.plane)
    out = {
        "predict_us": _per_call_us(lambda: mdl.predict_moments(view.moments), n),
        "feature_set_measure_us": _per_call_us(lambda: fs.measure(view.moments, ref), n),
    }
    if mdl.refiner is not None:
        m, mu = view.moments.m[None], view.moments.mu[None]
        p = mdl.predict(m, mu)
        out["refine_one_us"] = _per_call_us(lambda: mdl.refiner.refine_one(p[0], view.moments),
                                            n // 4)  # fmt: skip
        out["refine_one_numpy_us"] = _per_call_us(lambda: mdl.refiner.refine(p, m, mu), n // 20)
        mb, mub, pb = (np.repeat(a, 10000, axis=0) for a in (m, mu, p))
        out["refine_batch_us"] = _per_call_us(lambda: mdl.refiner.refine(pb, mb, mub), 1) / 1e4
    print(f"model {mdl.path} ({mdl.config.inputs}, shared {mdl.config.shared}, "
          f"trans {mdl.config.trans}, rot {mdl.config.rot})")  # fmt: skip
    print(f"predict one view (inputs + forward):  {out['predict_us']:.1f} us")
    print(f"dnn feature set measure (s, L):       {out['feature_set_measure_us']:.1f} us "
          f"(target <= 200 us)")  # fmt: skip
    if "refine_one_us" in out:
        print(f"refinement ({mdl.refiner.iterations} Gauss-Newton steps): "
              f"{out['refine_batch_us']:.1f} us a sample in a batch; one view "
              f"{out['refine_one_us']:.0f} us compiled, {out['refine_one_numpy_us']:.0f} us "
              f"batched numpy")  # fmt: skip
    return out


if __name__ == "__main__":
    main()
