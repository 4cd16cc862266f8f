"""Refinement of the DNN's pose with the exact moment model: convergence, the shipped
statistics on fresh realistic frames, files, bad input, the CLI."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app
from momentvs.datasets.generate import generate
from momentvs.datasets.store import load_dataset
from momentvs.errors import InputError
from momentvs.learn.dnn.evaluate import evaluate_model
from momentvs.learn.dnn.model import DEFAULT_MODEL_DIR, load_model
from momentvs.learn.dnn.refine import FEATURES, Refiner, fit_refiner, load_refiner
from momentvs.setup.lab import TARGET_POSE


@pytest.fixture(scope="module")
def realistic(tmp_path_factory):
    """400 realistic-profile frames read with coverage moments (a lighting of their own)."""
    path = tmp_path_factory.mktemp("refine") / "real.npz"
    generate(path, 400, seed=77, profile="realistic", moments="coverage", chunk_size=200)
    return load_dataset(path)


def test_exact_moments_refine_to_the_true_pose(realistic):
    """Noise-free moments and a weak prior: Gauss-Newton recovers the pose from a guess that is
    mm and tenths of a degree off."""
    ref = Refiner(np.zeros(len(FEATURES)), np.eye(len(FEATURES)), 1e-9 * np.eye(6), "d415-640x480",
                  "pin", TARGET_POSE, iterations=4)  # fmt: skip
    pose = np.asarray(realistic["pose"][:20], float)
    f = ref.exact_features(pose)
    scale = np.abs(f).mean(axis=0)
    ref = Refiner(np.zeros(len(FEATURES)), np.diag(1 / scale), 1e-9 * np.eye(6), "d415-640x480",
                  "pin", TARGET_POSE, iterations=4)  # fmt: skip
    from momentvs.datasets.exact_kernel import exact_fields
    from momentvs.geometry import pose_from_thesis

    ex = exact_fields(ref._view, pose_from_thesis(*pose.T), 0.0)
    guess = pose + np.array([2.0, -1.5, 3.0, 0.3, -0.2, 0.4])
    out = ref.refine(guess, ex["m"], ex["mu"])
    err = out - pose
    err[:, 3] = (err[:, 3] + 180) % 360 - 180
    assert np.abs(err[:, :3]).max() < 0.01 and np.abs(err[:, 3:]).max() < 0.001  # mm, deg


def test_shipped_refinement_cuts_the_error_on_new_realistic_frames(realistic):
    model = load_model()
    assert model.refiner is not None  # shipped with the model (refine.json)
    res = evaluate_model(model, realistic)
    # issue 16's targets on realistic frames: network alone 1.5e-3, refined 1.0e-3; the SiLU
    # network leaves the refinement a quarter of its error to take (card: 8.8e-4 -> 6.6e-4)
    network = res["network"]["average_scaled_mae"]
    assert network < 1.5e-3
    assert res["refined"] and res["average_scaled_mae"] < 0.85 * network
    assert res["average_scaled_mae"] < 1.0e-3
    plain = evaluate_model(model, realistic, refine=False)
    assert not plain["refined"] and "network" not in plain
    assert plain["average_scaled_mae"] == res["network"]["average_scaled_mae"]


def test_fit_save_load_round_trip(realistic, tmp_path):
    model = load_model()
    ref = fit_refiner(model, realistic, n=300)
    assert ref.meta["data"]["n"] == 300 and ref.meta["data"]["sha256"]
    ref.save(tmp_path)
    back = load_refiner(tmp_path)
    p = model.predict(realistic["m"][:30], realistic["mu"][:30])
    assert np.array_equal(ref.refine(p, realistic["m"][:30], realistic["mu"][:30]),
                          back.refine(p, realistic["m"][:30], realistic["mu"][:30]))  # fmt: skip
    assert load_refiner(tmp_path / "nowhere") is None


def test_bad_refinement_input_is_refused(realistic, tmp_path):
    model = load_model()
    exact = tmp_path / "exact.npz"
    generate(exact, 300, seed=1, mode="exact")
    with pytest.raises(InputError, match="exact moments"):
        fit_refiner(model, load_dataset(exact))
    with pytest.raises(InputError, match="valid samples"):
        fit_refiner(model, realistic.take(np.arange(50)))
    with pytest.raises(InputError, match=r"shape \(N, 6\)"):
        model.refiner.refine(np.zeros(6), realistic["m"][:1], realistic["mu"][:1])
    good = json.loads((DEFAULT_MODEL_DIR / "refine.json").read_text())
    cases = {"format": ("format", "other"), "newer": ("version", 99),
             "features": ("features", ["m00"]), "shape": ("prior", [[1.0]])}  # fmt: skip
    for what, (key, value) in cases.items():
        folder = tmp_path / what
        folder.mkdir()
        (folder / "refine.json").write_text(json.dumps({**good, key: value}))
        with pytest.raises(InputError, match="refine.json"):
            load_refiner(folder)
    folder = tmp_path / "missing"
    folder.mkdir()
    (folder / "refine.json").write_text(json.dumps({k: v for k, v in good.items() if k != "bias"}))
    with pytest.raises(InputError, match="missing field"):
        load_refiner(folder)


def test_cli_fits_and_evaluates_with_and_without_refinement(realistic, tmp_path):
    folder = tmp_path / "model"
    shutil.copytree(DEFAULT_MODEL_DIR, folder)
    (folder / "refine.json").unlink()
    runner = CliRunner()
    r = runner.invoke(app, ["train", "dnn-refine", str(folder), "--data", str(realistic.path),
                            "--n", "300"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert (folder / "refine.json").is_file() and "(refined)" in r.output
    args = ["evaluate", "dnn", str(folder), "--data", str(realistic.path), "--json"]
    r = runner.invoke(app, args)
    res = json.loads(r.output)
    assert res["refined"] and res["average_scaled_mae"] < res["network"]["average_scaled_mae"]
    r = runner.invoke(app, [*args, "--no-refine"])
    assert not json.loads(r.output)["refined"]
    r = runner.invoke(app, ["train", "dnn-refine", str(folder), "--data", str(tmp_path / "no.npz")])
    assert r.exit_code == 2 and r.output.startswith("error:")


def test_one_view_compiled_refinement_equals_the_batched_one(realistic):
    from momentvs.moments import Moments

    model = load_model()
    m, mu = realistic["m"][:40], realistic["mu"][:40]
    batch = model.predict(m, mu, refine=True)
    one = np.array([model.predict_moments(Moments(m[i], mu[i], 5), refine=True)
                    for i in range(40)])  # fmt: skip
    err = one - batch
    err[:, 3] = (err[:, 3] + 180) % 360 - 180
    assert np.abs(err).max() < 1e-6
    plain = model.predict_moments(Moments(m[0], mu[0], 5))
    assert np.allclose(plain, model.predict(m[:1], mu[:1])[0]) and not np.allclose(plain, one[0])
    with pytest.raises(InputError, match=r"shape \(6,\)"):
        model.refiner.refine_one(np.zeros(5), Moments(m[0], mu[0], 5))


def test_the_servo_loop_refines_the_shipped_pose_and_can_run_the_network_alone(realistic):
    """DNNPoseEstimator (method dnn, --plane dnn) runs the refinement of a model that has one:
    closer to the truth than the network alone on realistic frames; refine=False is the
    network's pose itself."""
    from momentvs.experiments.methods import DNNPoseEstimator
    from momentvs.geometry import pose_to_thesis
    from momentvs.moments import Moments

    model = load_model()
    if model.refiner is None:
        pytest.skip("the shipped model has no refinement")
    ok = np.flatnonzero(realistic["valid"])[:40]
    both, alone = DNNPoseEstimator(None), DNNPoseEstimator(None, refine=False)
    err = {"refined": [], "network": []}
    for k in ok:
        mom = Moments(realistic["m"][k], realistic["mu"][k], 5)
        net = model.predict_moments(mom)
        np.testing.assert_allclose(pose_to_thesis(alone.pose(mom)[None])[0], net, atol=1e-6)
        for name, est in (("refined", both), ("network", alone)):
            e = pose_to_thesis(est.pose(mom)[None])[0] - realistic["pose"][k]
            e[3:] = (e[3:] + 180) % 360 - 180
            err[name].append(np.abs(e[:3]).mean())
    assert np.mean(err["refined"]) < 0.8 * np.mean(err["network"])
