"""The coverage image's colour models against a lighting's bias of the pose (issue 16, session 8;
figures/coverage_colour.py): on realistic frames of one lighting of a hook-shaped marker, the
pose that fits the moments best (the exact moment model, from the true pose) was biased in y by
about 1.8 mm with the mean colours; with the affine colour models it is not."""

import json

import numpy as np
import pytest

from momentvs.datasets.exact_kernel import exact_fields
from momentvs.datasets.sampler import PoseSampler
from momentvs.learn.dnn.inputs import input_matrix
from momentvs.learn.dnn.refine import FEATURES, Refiner
from momentvs.setup.files import load_setup
from momentvs.sim.render import Renderer
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig

HOOK = {"format": "momentvs-target/1", "name": "hook",
        "outline_mm": [[-22, 35], [8, 35], [8, -10], [22, -10], [22, -35], [-6, -35], [-6, 20],
                       [-22, 20]],
        "colour": [240, 140, 30],
        "plate": {"size_mm": [100, 110], "colour": [30, 40, 90]}}  # fmt: skip
SETUP = {"format": "momentvs-setup/1", "name": "hook-bench", "camera": "d415-640x480",
         "target": "hook.json", "robot": "free", "target_pose": [450, 0, 0, 0, 0, 0],
         "desired": [450, 0, 320, 180, 0, 0],
         "initial_poses": {"side": [470, 25, 350, 184, -4, 12]}, "profile": "realistic",
         "workspace": {"box_mm": [400, 500, -50, 50, 280, 380], "rz_deg": [-40, 40]}}  # fmt: skip


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """True poses and the features of 160 realistic frames of one lighting, read both ways."""
    d = tmp_path_factory.mktemp("hook")
    (d / "hook.json").write_text(json.dumps(HOOK))
    (d / "setup.json").write_text(json.dumps(SETUP))
    su = load_setup(str(d / "setup.json"))
    box, rz = su.workspace()
    sampler = PoseSampler(su.target, su.camera, su.target_pose, box, rz)
    T, _ = sampler.sample(160, np.random.default_rng(1000012))
    renderer = Renderer(su.target, su.camera, "realistic", seed=[1000012, 2**31])
    pipes = {c: ImagePipeline(PipelineConfig.for_target(su.target, tracking=False,
                                                        moments="coverage", coverage_colour=c),
                              su.camera) for c in ("mean", "affine")}  # fmt: skip
    out = {c: [] for c in pipes}
    keep = []
    for Ti in T:
        frame = renderer.render(camera_pose=Ti, target_pose=su.target_pose)
        res = {c: pipe.process(frame, full_frame=True) for c, pipe in pipes.items()}
        if all(r.valid for r in res.values()):
            keep.append(Ti)
            for c, r in res.items():
                out[c].append(input_matrix(r.moments.m[None], r.moments.mu[None], FEATURES)[0])
    K = su.camera
    scene = dict(camera="own", target="hook", target_pose=su.target_pose,
                 outline=su.target.outline, intrinsics=(K.fx, K.fy, K.cx, K.cy, K.width,
                                                        K.height))  # fmt: skip
    pose = exact_fields(sampler, np.array(keep), 0.0)["pose"]
    return pose, {c: np.array(v) for c, v in out.items()}, scene


def _best_fit_bias(pose, f, scene) -> np.ndarray:
    """The mean error (6,) of the pose that fits features ``f`` best, from the true pose,
    under their own mean residual and covariance."""
    exact = Refiner(np.zeros(len(FEATURES)), np.eye(len(FEATURES)), np.eye(6), **scene)
    r = f - exact.exact_features(pose)
    W = np.linalg.cholesky(np.linalg.inv(np.cov((r - r.mean(0)).T) + 1e-30 * np.eye(len(r.T))))
    # one lighting: its own mean residual is the bias under test, so the model gets none
    fit = Refiner(np.zeros(len(FEATURES)), W.T, 1e-9 * np.eye(6), iterations=3, **scene)
    e = fit.refine_features(pose, f) - pose
    e[:, 3:] = (e[:, 3:] + 180.0) % 360.0 - 180.0
    return e.mean(0)


def test_affine_colours_remove_the_lightings_y_bias_of_the_pose(frames):
    pose, feats, scene = frames
    assert len(pose) > 140  # nearly every frame is read both ways
    mean_bias = _best_fit_bias(pose, feats["mean"], scene)
    affine_bias = _best_fit_bias(pose, feats["affine"], scene)
    # measured: y -1.99 mm (x -0.54, rx 0.35 deg) with the mean colours, y -0.12 mm with the
    # affine models
    assert abs(mean_bias[1]) > 1.0, mean_bias
    assert abs(affine_bias[1]) < 0.3 and np.all(np.abs(affine_bias[:3]) < 0.3), affine_bias
    assert np.all(np.abs(affine_bias[3:]) < 0.1), affine_bias


def test_refine_features_refuses_mismatched_shapes(frames):
    _, _, scene = frames
    ref = Refiner(np.zeros(len(FEATURES)), np.eye(len(FEATURES)), np.eye(6), **scene)
    from momentvs.errors import InputError

    with pytest.raises(InputError, match="features"):
        ref.refine_features(np.zeros((3, 6)), np.zeros((2, len(FEATURES))))
