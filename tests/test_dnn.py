"""DNN pose features (thesis ch. 5): inputs, training, files, evaluation, feature set."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from momentvs.datasets.generate import generate
from momentvs.datasets.store import load_dataset, save_dataset
from momentvs.errors import InputError
from momentvs.learn.dnn.evaluate import interaction_slopes, joint_interaction, mae_tables
from momentvs.learn.dnn.inputs import INPUT_SETS, TABLE_5_4_RANGES, input_matrix
from momentvs.learn.dnn.model import DNNConfig, load_model

torch = pytest.importorskip("torch")

TINY = DNNConfig(shared=(16, 16), trans=(16,), rot=(12,), epochs=3, batch=64, lr=3e-3, seed=1)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """3000 training and 800 validation samples of the exact path (about 0.1 s)."""
    d = tmp_path_factory.mktemp("dnn")
    generate(d / "all.npz", 3800, seed=5, mode="exact")
    ds = load_dataset(d / "all.npz")
    save_dataset(ds.take(np.arange(3000)), d / "train.npz")
    save_dataset(ds.take(np.arange(3000, 3800)), d / "val.npz")
    return d


@pytest.fixture(scope="module")
def trained(data):
    from momentvs.learn.dnn.train import train_files

    return train_files(data / "train.npz", data / "val.npz", TINY, data / "model", threads=1)


def test_core_imports_no_torch():
    code = ("import sys, momentvs, momentvs.learn, momentvs.servo.loop, momentvs.cli, "
            "momentvs.learn.dnn.model, momentvs.learn.dnn.evaluate; "
            "sys.exit(1 if 'torch' in sys.modules else 0)")  # fmt: skip
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_inputs_match_compute_features(data):
    from momentvs.features import compute_features
    from momentvs.moments import Moments

    ds = load_dataset(data / "val.npz")
    mom = Moments(ds["m"][:50], ds["mu"][:50], 5)
    f = compute_features(mom, ds["plane"][:50], ["alpha", "c1", "c2", "c3", "c4"])
    X = input_matrix(ds["m"][:50], ds["mu"][:50], "thesis15")
    assert X.shape == (50, 15)
    for k, name in enumerate(("alpha", "c1", "c2", "c3", "c4")):
        np.testing.assert_allclose(X[:, 10 + k], f[name].v, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(X[:, 1], mom.xg)
    E = input_matrix(ds["m"][:50], ds["mu"][:50], "extended")
    assert E.shape == (50, len(INPUT_SETS["extended"])) and np.all(np.isfinite(E))


def test_training_lowers_loss_and_writes_files(trained, data):
    h = trained.history
    assert len(h["train"]) == 3 and h["train"][-1] < 0.7 * h["train"][0]
    assert h["val"][-1] < h["val"][0]
    for name in ("model.json", "weights.npz", "loss.png", "history.json", "checkpoint.pt"):
        assert (data / "model" / name).is_file()
    doc = json.loads((data / "model" / "model.json").read_text())
    prov = doc["provenance"]
    assert len(prov["train_data"]["sha256"]) == 64 and prov["n_train"] == 3000
    assert doc["metrics"]["best_epoch"] == int(np.argmin(h["val"])) + 1
    assert len(doc["normalization"]["x_mean"]) == 15


def test_round_trip_identical_outputs(trained, data):
    from momentvs.learn.dnn.train import to_torch

    ds = load_dataset(data / "val.npz")
    loaded = load_model(data / "model")
    a = trained.model.predict(ds["m"], ds["mu"])
    b = loaded.predict(ds["m"], ds["mu"])
    np.testing.assert_array_equal(a, b)
    # the torch network rebuilt from the file agrees with the numpy forward pass
    xn = (input_matrix(ds["m"], ds["mu"]) - loaded.x_mean) / loaded.x_std
    with torch.no_grad():
        yt = to_torch(loaded)(torch.from_numpy(xn.astype(np.float32))).numpy()
    np.testing.assert_allclose(yt, loaded.forward_normalized(xn), rtol=1e-4, atol=1e-4)


def test_deterministic_and_resumable(data):
    from momentvs.learn.dnn.train import train

    tr = load_dataset(data / "train.npz").take(np.arange(1000))
    va = load_dataset(data / "val.npz")
    cfg = TINY.replace(epochs=2)
    a = train(tr, va, cfg, threads=1).model.weights
    out = data / "resume"
    train(tr, va, cfg, out, threads=1, stop_after_epochs=1)
    with pytest.raises(InputError, match="--resume"):
        train(tr, va, cfg, out, threads=1)
    with pytest.raises(InputError, match="other settings"):
        train(tr, va, cfg.replace(lr=1e-2), out, threads=1, resume=True)
    b = train(tr, va, cfg, out, threads=1, resume=True)
    assert b.epochs_run == 2
    for k in a:
        np.testing.assert_array_equal(a[k], b.model.weights[k])


def test_mismatched_config_refused(trained, data, tmp_path):
    import shutil

    m = trained.model
    with pytest.raises(InputError, match="takes 15 inputs"):
        m.predict_inputs(np.zeros((2, 10)))
    bad = tmp_path / "bad"
    shutil.copytree(data / "model", bad)
    doc = json.loads((bad / "model.json").read_text())
    doc["config"]["shared"] = [32, 16]
    (bad / "model.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="weights shared.0.weight"):
        load_model(bad)
    doc["config"]["shared"], doc["config"]["inputs"] = [16, 16], "moments10"
    (bad / "model.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="inputs"):
        load_model(bad)
    ds = load_dataset(data / "val.npz")
    ds.arrays["intrinsics"] = ds["intrinsics"] * 2
    with pytest.raises(InputError, match="intrinsics"):
        m.check_dataset(ds)
    with pytest.raises(InputError, match="no model"):
        load_model(tmp_path / "nothing")


def test_mae_tables_by_hand():
    actual = np.array([[300.0, 0, 300, 179, 0, 10], [310, 10, 320, 181, 2, -10]])
    pred = np.array([[302.0, -1, 300, 181, 0, 10], [310, 13, 316, 179, 3, -12]])
    pred[1, 3] = 359.0 + 181.0 - 360.0  # 180 +- wrap: 180 vs 181 -> 1 deg
    r = mae_tables(actual, pred)
    expect = np.array([1.0, 2.0, 2.0, 1.5, 0.5, 1.0])
    got = np.array(list(r["mae"].values()))
    np.testing.assert_allclose(got, expect)
    np.testing.assert_allclose(list(r["scaled_mae"].values()), expect / TABLE_5_4_RANGES)
    assert r["average_mae"]["translation_mm"] == pytest.approx(5.0 / 3)
    assert r["average_scaled_mae"] == pytest.approx(np.mean(expect / TABLE_5_4_RANGES))
    # angle wrap across 0/360: 359 vs 1 is 2 deg
    r2 = mae_tables(np.array([[0, 0, 0, 1.0, 0, 0]]), np.array([[0, 0, 0, 359.0, 0, 0]]))
    assert r2["mae"]["rx_deg"] == pytest.approx(2.0)


def test_interaction_slopes_by_hand():
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, (500, 6)) * [100, 100, 100, 20, 20, 20] + [300, 0, 300, 180, 0, 0]
    s = p.copy()
    s[:, 0] = 2.0 * p[:, 0] + 0.5 * p[:, 4]  # x depends on ry as in eq. 5.6
    J = joint_interaction(p, s)
    expect = np.eye(6)
    expect[0, 0], expect[0, 4] = 2.0, 0.5
    np.testing.assert_allclose(J, expect, atol=1e-9)
    L = interaction_slopes(p, s)
    cov = np.cov(s[:, 0], p[:, 4])
    assert L[0, 4] == pytest.approx(cov[0, 1] / cov[1, 1])
    assert L[0, 0] == pytest.approx(2.0, abs=0.1)


def test_cli_train_and_evaluate_json(data, tmp_path):
    from typer.testing import CliRunner

    from momentvs.cli import app

    out = tmp_path / "cli_model"
    args = ["train", "dnn", "--data", str(data / "train.npz"), "--val", str(data / "val.npz"),
            "--out", str(out), "--epochs", "1", "--batch", "256", "--shared", "8",
            "--trans", "8", "--rot", "8", "--threads", "1"]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(app, ["evaluate", "dnn", str(out), "--data",
                                 str(data / "val.npz"), "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    keys = {"x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert set(res["mae"]) == keys and set(res["scaled_mae"]) == keys
    assert np.asarray(res["interaction_matrix"]).shape == (6, 6)
    assert isinstance(res["average_scaled_mae"], float)
    r = CliRunner().invoke(app, ["evaluate", "dnn", str(tmp_path), "--data", "x.npz"])
    assert r.exit_code == 2 and "error:" in r.output


def test_dnn_feature_set_zero_at_desired(trained, data):
    from momentvs.experiments.methods import feature_set
    from momentvs.geometry import pose_from_thesis
    from momentvs.servo.interface import View
    from momentvs.sim.targets import load_target
    from momentvs.sim.truth import camera_from_target, exact_moments

    fs = feature_set("dnn", dnn_model=data / "model")
    target = load_target("pin")
    view = exact_moments(camera_from_target(pose_from_thesis(307.5, 0, 300, 180, 0, 0)), target)
    ref = fs.reference(View(view.moments, view.plane))
    s, L = fs.measure(View(view.moments), ref)
    np.testing.assert_allclose(s, 0.0, atol=1e-9)
    np.testing.assert_allclose(L, np.eye(6), atol=1e-9)
    v2 = exact_moments(camera_from_target(pose_from_thesis(317.5, 0, 300, 180, 0, 0)), target)
    s2, _ = fs.measure(View(v2.moments), ref)
    assert np.all(np.isfinite(s2)) and np.linalg.norm(s2) > 0


def test_single_view_inputs_equal_batch(data, trained):
    from momentvs.moments import Moments

    ds = load_dataset(data / "val.npz")
    from momentvs.learn.dnn.inputs import input_vector

    for k in range(5):
        mom = Moments(ds["m"][k], ds["mu"][k], 5)
        for name in INPUT_SETS:
            np.testing.assert_allclose(
                input_vector(mom, name), input_matrix(ds["m"][k], ds["mu"][k], name), rtol=1e-12
            )
        np.testing.assert_allclose(
            trained.model.predict_moments(mom),
            trained.model.predict(ds["m"][k : k + 1], ds["mu"][k : k + 1])[0],
            rtol=1e-12,
        )


def test_fast_pose_matrix_matches_geometry():
    from momentvs.geometry import pose_from_thesis
    from momentvs.servo.pose_sets import thesis_pose_matrix

    for p in ((314.05, 37.05, 413.32, 166.21, -11.40, -16.25), (250.0, -20, 200, 215, 30, 100)):
        np.testing.assert_allclose(thesis_pose_matrix(p), pose_from_thesis(*p), atol=1e-12)


def test_shipped_model_servo_converges_free_camera():
    from momentvs.experiments.runs import SimConfig, run_sim
    from momentvs.learn.dnn.model import DEFAULT_MODEL_DIR

    if not (DEFAULT_MODEL_DIR / "weights.npz").is_file():
        pytest.skip("no shipped model")
    m = load_model()
    assert m.config.inputs == "extended" and len(m.input_names) == 28
    cfg = SimConfig(method="dnn", initial=(317.5, 8.0, 320.0, 183.0, -2.0, 5.0), robot="free",
                    frames="exact", duration_s=40.0, gains=(0.5,))  # fmt: skip
    s = run_sim(cfg).summary
    assert s["converged"], s["final_error"]
    assert max(abs(v) for k, v in s["final_error"].items() if k.endswith("mm")) < 0.5
    assert max(abs(v) for k, v in s["final_error"].items() if k.endswith("deg")) < 0.05


def test_reference_averages_views(trained, data):
    from momentvs.experiments.methods import feature_set
    from momentvs.moments import Moments
    from momentvs.servo.interface import View

    fs = feature_set("dnn", dnn_model=data / "model")
    ds = load_dataset(data / "val.npz")
    views = [View(Moments(ds["m"][k], ds["mu"][k], 5)) for k in range(2)]
    one = fs.reference(views[0]).T_cam_target
    both = fs.reference(views + [views[0]]).T_cam_target
    R = both[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert not np.allclose(one, both)
    with pytest.raises(InputError, match="at least one view"):
        fs.reference([])


def test_fast_pbvs_error_matches_reference_functions():
    from momentvs.geometry import pose_from_thesis, rotation_log
    from momentvs.servo.pose_sets import pose_error_fast as _pbvs_error
    from momentvs.servo.pose_sets import theta_u_interaction

    for p in ((1.0, -2, 3, 10, -20, 30), (0, 0, 0, 0, 0, 0), (5, 5, 5, 0.001, 0, 0),
              (0, 0, 0, 179.9999, 0, 0), (3, 2, 1, -120, 40, 75)):  # fmt: skip
        T = pose_from_thesis(*p)
        s, L = _pbvs_error(T)
        tu = rotation_log(T[:3, :3])
        np.testing.assert_allclose(s, np.r_[T[:3, 3], tu], atol=1e-9)
        # near theta = pi the reference's |theta-u| carries ~1e-5 of roundoff
        atol = 1e-4 if abs(p[3]) > 179 else 1e-9
        np.testing.assert_allclose(L[3:, 3:], theta_u_interaction(tu), atol=atol)
        np.testing.assert_allclose(L[:3, :3], T[:3, :3])


def test_fine_tune_from_init_model(trained, data, tmp_path):
    """--init: starts from the model's weights and normalization, never ends worse on val."""
    from momentvs.learn.dnn.train import train_files, weights_sha256

    base = load_model(data / "model")
    cfg = TINY.replace(epochs=2, lr=1e-3)
    res = train_files(data / "train.npz", data / "val.npz", cfg, tmp_path / "ft", threads=1,
                      init=data / "model")  # fmt: skip
    m = res.model
    for k in ("x_mean", "x_std", "y_mean", "y_std"):
        np.testing.assert_array_equal(getattr(m, k), getattr(base, k))
    h = res.history
    assert h["best_val"] <= h["init_val"]
    # the first epoch starts from the init weights: its train loss is near the init's val loss,
    # far below a fresh network's first epoch
    assert h["train"][0] < 0.5 * trained.history["train"][0]
    prov = json.loads((tmp_path / "ft" / "model.json").read_text())["provenance"]
    assert prov["init_model"]["weights_sha256"] == weights_sha256(base.weights)
    assert prov["init_model"]["metrics"] == base.meta["metrics"]
    # a different network is refused with a clear error
    with pytest.raises(InputError, match="cannot start from"):
        train_files(data / "train.npz", data / "val.npz", cfg.replace(shared=(8, 8)),
                    tmp_path / "bad", threads=1, init=data / "model")  # fmt: skip


@pytest.mark.parametrize("activation", ["relu", "leaky_relu", "tanh", "sigmoid", "silu"])
def test_numpy_forward_equals_torch_for_every_activation(activation, data):
    """The servo's numpy forward pass computes what torch trained, unit by unit."""
    from momentvs.learn.dnn.model import ACTIVATIONS, DNNModel
    from momentvs.learn.dnn.train import build_net

    assert activation in ACTIVATIONS
    cfg = TINY.replace(activation=activation)
    net = build_net(cfg, seed=3)
    weights = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
    n_in = len(cfg.input_names)
    model = DNNModel(cfg, np.zeros(n_in), np.ones(n_in), np.zeros(6), np.ones(6), weights)
    xn = np.random.default_rng(0).normal(0.0, 2.0, (64, n_in))
    with torch.no_grad():
        yt = net(torch.from_numpy(xn.astype(np.float32))).numpy()
    np.testing.assert_allclose(model.forward_normalized(xn), yt, rtol=1e-5, atol=1e-5)


def test_silu_is_x_times_sigmoid():
    from momentvs.learn.dnn.model import _act

    x = np.array([-30.0, -1.0, 0.0, 0.5, 40.0])
    np.testing.assert_allclose(_act("silu", x), x / (1.0 + np.exp(-x)), rtol=1e-12, atol=1e-14)
