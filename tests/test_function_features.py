"""Function-based features (thesis ch. 4): structure, interaction row, costs, training, I/O, CLI."""

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
typer = pytest.importorskip("typer")

from typer.testing import CliRunner  # noqa: E402

from momentvs import compute_features, polygon_moments  # noqa: E402
from momentvs.datasets.generate import generate  # noqa: E402
from momentvs.datasets.store import load_dataset  # noqa: E402
from momentvs.errors import InputError  # noqa: E402
from momentvs.geometry import pose_from_thesis, se3_exp  # noqa: E402
from momentvs.learn.function import structure as fs  # noqa: E402
from momentvs.learn.function.config import CostWeights, TrainConfig  # noqa: E402
from momentvs.learn.function.costs import (  # noqa: E402
    cost_terms,
    monotonicity_penalty,
    penalty_ii,
    training_cost,
)
from momentvs.learn.function.io import (  # noqa: E402
    load_model,
    read_model,
    save_model,
    train_config_from_meta,
)
from momentvs.learn.function.model import FunctionFeature  # noqa: E402
from momentvs.learn.function.structure import (  # noqa: E402
    FunctionStructure,
    literature_feature,
    moment_inputs,
    moment_scales,
)
from momentvs.learn.function.sweeps import sweep_inputs, sweep_poses  # noqa: E402
from momentvs.learn.function.train import evaluate_terms, prepare, train  # noqa: E402
from momentvs.moments import Moments  # noqa: E402
from momentvs.sim.truth import camera_from_target, exact_moments  # noqa: E402

from .shapes import image_of, point_velocity, random_scenes, random_screws  # noqa: E402

torch.set_num_threads(1)
LIT = ("sx_liu", "sy_liu", "c1", "c2")
W = CostWeights()


def perturbed(structure=None, seed=0, scale=0.05):
    """A model with every parameter non-zero (powers near their start)."""
    m = FunctionFeature(structure or FunctionStructure()).init_random(seed, scale=0.1)
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=p.dtype))
        m.B.w6.fill_(1.0)
    return m


def numpy_params(model):
    return {k: v.detach().double().numpy() for k, v in model.state_dict().items()}


def scene_scales(moments, plane):
    mu, _ = moment_inputs(moments, plane)
    return tuple(float(np.sqrt(np.mean(mu[:, k] ** 2))) for k in range(8))


@pytest.fixture(scope="module")
def small_sets(tmp_path_factory):
    d = tmp_path_factory.mktemp("fn")
    paths = {}
    for name, n, seed in (("train", 1500, 1), ("val", 500, 2)):
        paths[name] = generate(d / f"{name}.npz", n, seed=seed, mode="exact").path
    return paths


# ---------------------------------------------------------------------------------------------
# Structure and interaction row


def test_parameter_count_and_breakdown_of_table_a1():
    m = FunctionFeature()
    assert m.n_parameters == 252
    per = {"type1": 40, "type2": 60, "type3": 9, "type4": 6, "type5": 10, "type6": 1}
    assert m.breakdown() == {"A": per, "B": per}
    assert sum(per.values()) == 126
    ext = FunctionFeature(FunctionStructure(literature=LIT, signed_powers=True))
    assert ext.n_parameters == 252 + 2 * (len(LIT) + 10)
    # type 1 pairs items of two different signed moments; type 2 all (positive, item) pairs
    assert len(fs.TYPE1_PAIRS) == 40 and len(set(fs.TYPE1_PAIRS)) == 40
    assert all(fs.ITEMS[a][0] != fs.ITEMS[b][0] for a, b in fs.TYPE1_PAIRS)
    assert sorted(zip(fs.TYPE2_MOMENT, fs.TYPE2_ITEM, strict=True)) == [
        (v, q) for v in range(3) for q in range(10)
    ]


@pytest.mark.parametrize(
    "structure", [{}, {"literature": LIT}, {"literature": LIT, "signed_powers": True}]
)
def test_interaction_row_matches_finite_differences_of_camera_motion(structure):
    n, H = 60, 1e-6
    P, normals = random_scenes(n, v=10, seed=5, tilt=0.6)
    screw = random_screws(n, seed=6)
    Pd = point_velocity(P, screw)  # eq. 2.10
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    m = perturbed(FunctionStructure(scene_scales(M, plane), **structure))
    F, L = m.evaluate(M, plane)

    def value(Q):
        xy_q, plane_q = image_of(Q, normals)
        return m.evaluate(polygon_moments(xy_q, order=5), plane_q)[0]

    numeric = (value(P + H * Pd) - value(P - H * Pd)) / (2 * H)
    predicted = np.einsum("nk,nk->n", L, screw)
    scale = np.linalg.norm(L, axis=-1) * np.linalg.norm(screw, axis=-1)
    assert np.all(np.isfinite(F)) and np.all(scale > 0)
    assert np.max(np.abs(predicted - numeric) / scale) < 1e-5
    # the numpy forward-mode reference (no torch) and the closed form used for training
    mu, L_mu = moment_inputs(M, plane)
    F_np, L_np = fs.value_and_interaction(numpy_params(m), m.structure, mu, L_mu)
    np.testing.assert_allclose(F_np, F, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(L_np, L, rtol=1e-8, atol=1e-10 * np.abs(L).max())
    F2, L2 = m.fast_value_and_interaction(
        m.fast_inputs(torch.from_numpy(mu), torch.from_numpy(L_mu))
    )
    np.testing.assert_allclose(F2.detach().numpy(), F, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(L2.detach().numpy(), L, rtol=1e-8, atol=1e-10 * np.abs(L).max())


def test_literature_terms_match_the_feature_module():
    P, normals = random_scenes(20, v=9, seed=8, tilt=0.4)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    mu, _ = moment_inputs(M, plane)
    ref = compute_features(M, plane, LIT)
    for name in LIT:
        ours = literature_feature(name, torch.from_numpy(mu)).numpy()
        np.testing.assert_allclose(ours, ref[name].value, rtol=1e-10)
        np.testing.assert_allclose(literature_feature(name, mu), ref[name].value, rtol=1e-10)


def test_literature_init_is_liu_feature():
    P, normals = random_scenes(10, v=9, seed=9, tilt=0.4)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    m = FunctionFeature(FunctionStructure(literature=LIT)).init_literature(3)
    F, L = m.evaluate(M, plane)
    ref = compute_features(M, plane, ("sx_liu",))["sx_liu"]
    np.testing.assert_allclose(F, ref.value, rtol=1e-10)
    np.testing.assert_allclose(L, ref.L, rtol=1e-7, atol=1e-9 * np.abs(ref.L).max())


def test_fused_kernel_gradients_match_torch_autograd(small_sets):
    n = 300
    tr = prepare(load_dataset(small_sets["train"]), n)
    g = torch.Generator().manual_seed(4)
    gF, gL, gB = (torch.randn(s, generator=g, dtype=torch.float64) for s in (n, (n, 6), n))
    for lit in ((), LIT):
        m = perturbed(FunctionStructure(scene_scales(tr.moments, tr.plane), literature=lit))
        inp = m.fast_inputs(tr.mu, tr.L_mu)

        def autograd(inputs, denominator, m=m, lit=lit):  # dF/dmu by autograd, twice
            F, L = m.value_and_interaction(tr.mu, tr.L_mu, create_graph=True)
            x = tr.mu / torch.tensor(m.structure.scales, dtype=torch.float64)
            lp, sg = torch.log(x[:, fs.POSITIVE_INDEX]), x[:, fs.SIGNED_INDEX]
            lits = None
            if lit:
                lits = torch.stack([literature_feature(k, tr.mu) for k in lit], 1)
            return F, L, m.B(lp, sg, lits)

        out = []
        for fn in (m.fast_value_and_interaction, m.torch_value_and_interaction, autograd):
            m.zero_grad()
            F, L, B = fn(inp, denominator=True)
            ((F * gF).sum() + (L * gL).sum() + (B * gB).sum()).backward()
            out.append((F.detach(), L.detach(), [p.grad.clone() for p in m.parameters()]))
        F0, L0, g0 = out[-1]
        for F1, L1, g1 in out[:-1]:
            np.testing.assert_allclose(F1, F0, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(L1, L0, rtol=1e-8, atol=1e-9 * float(L0.abs().max()))
            for a, b in zip(g1, g0, strict=True):
                tol = 1e-8 * float(b.abs().max() + 1e-300)
                np.testing.assert_allclose(a, b, rtol=1e-7, atol=tol)


# ---------------------------------------------------------------------------------------------
# Costs


def test_cost_functions_against_hand_computed_values():
    L = torch.tensor([[0.0, 0.0, 0.0, 2.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.5, 0.0, -1.0]])
    L = L.double()
    F = torch.tensor([1.0, 3.0], dtype=torch.float64)
    ang = torch.tensor([10.0, 20.0], dtype=torch.float64)
    t = {k: float(v) for k, v in cost_terms(L, F, ang, 3, W).items()}
    # eq. 4.9: non-targeted elements squared: 0 and 1 + 1
    assert t["mse"] == pytest.approx(1.0)
    # eq. 4.10: |2 - 0| = 2 -> 0; |0.5 - 0| = 0.5 -> relu(1 - 0.5) = 0.5; mean 0.25
    assert t["difference_penalty"] == pytest.approx(0.25)
    # two points are perfectly correlated: rho = 1
    assert t["correlation_penalty"] == pytest.approx(0.0, abs=1e-12)
    assert t["cost1"] == pytest.approx(1.0 + 1e3 * 0.25)
    # eq. 4.15: sample 1: |2-1| = 1 > 0.1 -> 1e3 e^(0.01*0.9); sample 2: |1| and |-1| each
    # 1e3 e^(0.009), |0.5-1| = 0.5 -> 1e3 e^(0.004); zeros contribute 0
    e = np.exp
    cost2 = (1e3 * e(0.009) + (2 * 1e3 * e(0.009) + 1e3 * e(0.004))) / 2
    assert t["cost2"] == pytest.approx(cost2)
    assert t["cost2_train"] == pytest.approx(cost2)  # far below the cap
    assert t["mae"] == pytest.approx((1.0 + 1.0 + 0.5 + 1.0) / 12)
    assert t["mse_full"] == pytest.approx((1.0 + 1.0 + 0.25 + 1.0) / 2)
    # anti-correlated: |rho| = 1 too; constant F: rho = 0, penalty 1
    t2 = cost_terms(L, -F, ang, 3, W)
    assert float(t2["correlation_penalty"]) == pytest.approx(0.0, abs=1e-12)
    t2 = cost_terms(L, torch.tensor([1.0, 1.0], dtype=torch.float64), ang, 3, W)
    assert float(t2["correlation_penalty"]) == pytest.approx(1.0)
    rho = np.corrcoef([1.0, 2.5, 2.0], [0.0, 1.0, 3.0])[0, 1]  # eq. 4.12 on three points
    x, y = torch.tensor([1.0, 2.5, 2.0]).double(), torch.tensor([0.0, 1.0, 3.0]).double()
    t3 = cost_terms(L[[0, 1, 1]], x, y, 3, W)
    assert float(t3["correlation_penalty"]) == pytest.approx(1.0 - abs(rho))
    # what training minimizes: each cost from its own terms only
    for cost, want in ((1, t["cost1"]), (2, t["cost2"]), (3, t["mse_full"])):
        terms = cost_terms(L, F, ang, 3, W, cost)
        assert float(training_cost(terms, cost, None, W)) == pytest.approx(want)
    mono = torch.tensor(0.25, dtype=torch.float64)
    c3 = training_cost(cost_terms(L, F, ang, 3, W, 3), 3, mono, W)
    assert float(c3) == pytest.approx(t["mse_full"] + W.lambda_mono * 0.25)


def test_monotonicity_hinge():
    step = np.radians(1.0)
    up = torch.arange(5, dtype=torch.float64)[None] * step  # slope 1 / rad > margin 0.5
    assert float(monotonicity_penalty(up, step, 0.5)) == 0.0
    assert float(monotonicity_penalty(-up, step, 0.5)) == pytest.approx(1.5)  # 0.5 - (-1)
    flat = torch.zeros(2, 4, dtype=torch.float64)
    assert float(monotonicity_penalty(flat, step, 0.5)) == pytest.approx(0.5)


def test_cost_ii_is_overflow_free_and_exact_below_the_cap():
    d = torch.tensor([0.05, 1.0, 500.0, 1e5, 1e9], dtype=torch.float64, requires_grad=True)
    exact = penalty_ii(d.detach(), W)
    capped = penalty_ii(d, W, W.exp_cap)
    assert not torch.isfinite(exact[-1])  # eq. 4.15 itself overflows far from the band
    assert torch.all(torch.isfinite(capped))
    np.testing.assert_allclose(capped[:3].detach(), exact[:3], rtol=1e-12)
    capped.sum().backward()
    assert torch.all(torch.isfinite(d.grad)) and torch.all(d.grad > 0)


# ---------------------------------------------------------------------------------------------
# Training on a planted problem: a representable F* whose rows are exactly the target


PLANTED_DOF = 2  # v_z: no camera sweeps in cost III


@pytest.fixture(scope="module")
def planted(small_sets):
    """Real moments, rows L_mu built so that the planted F* has L_F* = e_vz on every sample
    and 'angles' equal to F* (correlation 1): every cost is 0 at F*. Trained from the random
    start with each cost function."""
    base = prepare(load_dataset(small_sets["train"]), 300)
    star = FunctionFeature(FunctionStructure(moment_scales(base)))
    with torch.no_grad():
        star.A.w6.fill_(0.3)
        star.A.w5[[0, 2, 6]] = torch.tensor([0.5, -0.4, 0.3], dtype=torch.float64)
        star.A.w4[1], star.A.p4[1] = 0.2, 0.5  # 0.2 (mu20 / s)^0.5
        star.B.w6.fill_(1.0)
    mu = base.mu.detach().requires_grad_(True)
    F = star(mu)
    (grad,) = torch.autograd.grad(F.sum(), mu)
    gen = torch.Generator().manual_seed(3)
    R = torch.randn(base.L_mu.shape, generator=gen, dtype=torch.float64)
    R = 0.3 * R * base.L_mu.abs().mean(0, keepdim=True)
    e = torch.zeros(6, dtype=torch.float64)
    e[PLANTED_DOF] = 1.0
    resid = e - torch.einsum("nk,nkd->nd", grad, R)
    L_mu = R + grad[:, :, None] * resid[:, None, :] / (grad * grad).sum(1)[:, None, None]
    pose = base.pose.clone()
    pose[:, PLANTED_DOF] = F.detach()
    data = replace(base, L_mu=L_mu, pose=pose)
    runs = {
        cost: train(data, None, TrainConfig(axis="vz", cost=cost, epochs=200)) for cost in (1, 2, 3)
    }
    initial = FunctionFeature(FunctionStructure(moment_scales(base))).init_random(0)
    return {"data": data, "star": star, "initial": initial, "runs": runs}


def _cost(terms: dict, cost: int) -> float:
    if cost == 3:
        return terms["mse_full"] + W.lambda2 * terms["correlation_penalty"]
    return terms[{1: "cost1", 2: "cost2"}[cost]]


def test_every_cost_vanishes_at_the_planted_optimum(planted):
    t = evaluate_terms(planted["star"], planted["data"], PLANTED_DOF, W)
    for cost in (1, 2, 3):
        assert _cost(t, cost) < 1e-9
    assert t["mae"] < 1e-12 and t["correlation_penalty"] < 1e-12


@pytest.mark.parametrize(("cost", "factor"), [(1, 50.0), (2, 25.0), (3, 10.0)])
def test_training_cuts_the_cost_of_the_random_start(planted, cost, factor):
    data, res = planted["data"], planted["runs"][cost]
    before = evaluate_terms(planted["initial"], data, PLANTED_DOF, W)
    after = evaluate_terms(res.model, data, PLANTED_DOF, W)
    assert _cost(after, cost) * factor < _cost(before, cost), (before, after)
    # the returned model is the best epoch's, and reproduces its validation cost
    h = res.history["val_cost"]
    assert res.best_epoch == 1 + int(np.argmin(h)) and res.best_val_cost == min(h)
    key = {1: "cost1", 2: "cost2_train", 3: None}[cost]
    kept = _cost(after, 3) if key is None else after[key]
    assert kept == pytest.approx(res.best_val_cost, rel=1e-9)
    if cost == 2:  # cost II drives every element of the row to the target (eq. 4.15)
        assert after["mae"] < 0.05 < 0.25 < before["mae"]


def test_trained_row_matches_finite_differences_of_camera_motion(planted, small_sets):
    model = planted["runs"][1].model
    poses = np.asarray(load_dataset(small_sets["val"])["pose"], float)[:8]
    screws = random_screws(len(poses), seed=11)
    H = 1e-6
    for p, s in zip(poses, screws, strict=True):
        T = pose_from_thesis(*p)

        def value(T_):
            view = exact_moments(camera_from_target(T_))
            return model.evaluate(view.moments, view.plane)

        F, L = value(T)
        Fp, Fm = value(T @ se3_exp(H * s))[0], value(T @ se3_exp(-H * s))[0]
        numeric = (float(Fp) - float(Fm)) / (2 * H)
        assert np.isfinite(F) and abs(float(L @ s) - numeric) < 1e-5 * np.linalg.norm(L) * (
            np.linalg.norm(s)
        )


def test_save_load_round_trip_gives_identical_outputs(planted, tmp_path, small_sets):
    res = planted["runs"][3]
    out = save_model(tmp_path / "m", res, extra={"note": "x"})
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "history.json", "weights.npz"]
    with np.load(out / "weights.npz", allow_pickle=False) as z:
        assert all(z[k].dtype == np.float64 for k in z.files)
    m2, meta = load_model(out)
    assert meta["format"] == "momentvs-function-feature" and meta["version"] == 1
    assert meta["n_parameters"] == 252 and meta["axis"] == "vz" and meta["cost_function"] == 3
    assert meta["best_epoch"] == res.best_epoch and meta["note"] == "x"
    history = json.loads((out / "history.json").read_text())
    assert list(history) == list(res.history)
    for k, v in res.history.items():
        np.testing.assert_array_equal(history[k], v)
    assert train_config_from_meta(meta) == res.config
    va = prepare(load_dataset(small_sets["val"]))
    F1, L1 = res.model.evaluate(va.moments, va.plane)
    F2, L2 = m2.evaluate(va.moments, va.plane)
    np.testing.assert_array_equal(F1, F2)
    np.testing.assert_array_equal(L1, L2)
    # the same folder evaluated without torch
    structure, params, _ = read_model(out)
    mu, L_mu = moment_inputs(va.moments, va.plane)
    F3, L3 = fs.value_and_interaction(params, structure, mu, L_mu)
    np.testing.assert_allclose(F3, F1, rtol=1e-10, atol=1e-12 * np.abs(F1).max())
    np.testing.assert_allclose(L3, L1, rtol=1e-8, atol=1e-10 * np.abs(L1).max())


def test_init_from_starts_at_the_saved_model_and_cost_ii_stays_finite(small_sets, tmp_path):
    tr = prepare(load_dataset(small_sets["train"]), 600)
    res1 = train(tr, None, TrainConfig(axis="x", cost=1, epochs=3))
    save_model(tmp_path / "c1", res1)
    frozen = TrainConfig(
        axis="x", cost=2, epochs=1, learning_rate=0.0, init_from=str(tmp_path / "c1")
    )
    same = train(tr, None, frozen).model
    for a, b in zip(same.parameters(), res1.model.parameters(), strict=True):
        np.testing.assert_array_equal(a.detach(), b.detach())
    res2 = train(tr, None, replace(frozen, epochs=6, learning_rate=1e-2))
    h = np.asarray(res2.history["val_cost"])
    assert np.all(np.isfinite(h)) and res2.best_val_cost < h[0]
    with pytest.raises(InputError, match="structure"):
        train(tr, None, replace(frozen, signed_powers=True))


def test_cost_iii_sweeps_enter_training(small_sets):
    tr = prepare(load_dataset(small_sets["train"]), 300)
    cfg = TrainConfig(axis="y", cost=3, epochs=2, init="literature", structure_literature=LIT)
    res = train(tr, None, cfg)
    mono = res.history["val_monotonicity"]
    assert len(mono) == 2 and all(np.isfinite(mono))
    # the kept model's hinge over the sweeps is the one recorded at its epoch
    from momentvs.learn.function.train import training_sweeps

    mu, _, shape, step = training_sweeps(4)
    assert shape == (9, 31)
    with torch.no_grad():
        Fs = res.model(mu).reshape(shape)
    kept = float(monotonicity_penalty(Fs, step, W.mono_margin))
    assert kept == pytest.approx(mono[res.best_epoch - 1], rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Bad inputs


def test_bad_inputs_raise_input_error_with_a_clear_message(small_sets, tmp_path):
    for kw, msg in (
        ({"cost": 4}, "--cost must be 1, 2 or 3"),
        ({"epochs": 0}, "--epochs must be >= 1"),
        ({"axis": "q"}, "unknown axis 'q'"),
        ({"init": "zero"}, "init must be 'random' or 'literature'"),
        ({"batch_size": 1}, "batch size must be >= 2"),
        ({"dtype": "float16"}, "dtype must be auto"),
    ):
        with pytest.raises(InputError, match=msg):
            TrainConfig(**kw).check()
    with pytest.raises(InputError, match="scales must be 8 positive"):
        FunctionStructure(scales=(1.0,) * 7)
    with pytest.raises(InputError, match="unknown literature term 'hu1'"):
        FunctionStructure(literature=("hu1",))
    with pytest.raises(InputError, match="needs the term 'sx_liu'"):
        FunctionFeature().init_literature(3)
    with pytest.raises(InputError, match="order >= 4"):
        moment_inputs(Moments(np.ones((3, 3)), np.ones((3, 3)), order=2), np.zeros(3))
    with pytest.raises(InputError, match="R_x and R_y"):
        sweep_poses(2)
    ds = load_dataset(small_sets["val"])
    with pytest.raises(InputError, match="fewer than 2 valid samples"):
        prepare(ds, 1)
    # model folders
    with pytest.raises(InputError, match="not a function-feature model"):
        load_model(tmp_path / "nope")
    good = save_model(tmp_path / "good", FunctionFeature(FunctionStructure(literature=LIT)))
    meta = json.loads((good / "config.json").read_text())

    def broken(name, text):
        d = tmp_path / name
        d.mkdir()
        (d / "weights.npz").write_bytes((good / "weights.npz").read_bytes())
        (d / "config.json").write_text(text)
        return d

    for name, text, msg in (
        ("json", "{", "not valid JSON"),
        ("format", json.dumps({**meta, "format": "other"}), "not a momentvs-function-feature"),
        ("version", json.dumps({**meta, "version": 2}), "version 2; this momentvs reads 1"),
        ("structure", json.dumps({**meta, "structure": {}}), "bad structure entry"),
        (
            "mismatch",
            json.dumps({**meta, "structure": {**meta["structure"], "literature": []}}),
            "weights do not match the config",
        ),
    ):
        with pytest.raises(InputError, match=msg):
            load_model(broken(name, text))
    bad_w = broken("weights", json.dumps(meta))
    (bad_w / "weights.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="weights.npz: unreadable"):
        read_model(bad_w)


# ---------------------------------------------------------------------------------------------
# Evaluation and CLI


def test_cli_train_and_evaluate_json(small_sets, tmp_path):
    from momentvs.cli import app

    runner = CliRunner()
    out = tmp_path / "model"
    args = ["--data", str(small_sets["train"]), "--val", str(small_sets["val"]), "--out", str(out)]
    r = runner.invoke(
        app, ["train", "function", "--axis", "y", "--cost", "1", *args, "--epochs", "2", "--quiet"]
    )
    assert r.exit_code == 0, r.output
    assert (out / "cost_curve.png").is_file()
    r = runner.invoke(
        app, ["evaluate", "function", str(out), "--data", str(small_sets["val"]), "--json"]
    )
    assert r.exit_code == 0, r.output
    obj = json.loads(r.stdout)
    assert list(obj) == ["n_parameters", "axis", "cost_function", "function", "liu"]
    keys = ["cost", "mse", "difference_penalty", "correlation_penalty", "mae"]
    assert obj["n_parameters"] == 252 and obj["axis"] == "y" and obj["cost_function"] == 1
    assert list(obj["function"]) == keys and list(obj["liu"]) == keys
    # the table is the costs of the saved model on the data set
    model, meta = load_model(out)
    va = prepare(load_dataset(small_sets["val"]))
    ours = evaluate_terms(model, va, 4, W)
    for k in keys[1:]:
        assert obj["function"][k] == pytest.approx(ours[k], rel=1e-12)
    assert obj["function"]["cost"] == pytest.approx(ours["cost1"], rel=1e-12)
    r = runner.invoke(
        app, ["evaluate", "function", str(tmp_path / "nope"), "--data", str(small_sets["val"])]
    )
    assert r.exit_code == 2 and "not a function-feature model" in r.output
    r = runner.invoke(app, ["train", "function", "--cost", "4", *args])
    assert r.exit_code == 2 and "--cost must be 1, 2 or 3" in r.output


def test_sweep_and_constrained_servo_of_liu_initialized_feature(tmp_path):
    from momentvs.learn.function.evaluate import constrained_servo, sweep, sweep_monotonicity

    m = FunctionFeature(FunctionStructure(literature=LIT)).init_literature(3)
    model_x = load_model(save_model(tmp_path / "x", m, TrainConfig(axis="x")))[0]
    s = sweep(model_x, 3, step_deg=1.0)
    np.testing.assert_allclose(s["function"], s["liu"], rtol=1e-10)
    d, mom, plane = sweep_inputs(3, step_deg=1.0)
    np.testing.assert_array_equal(s["offset_deg"], d)
    np.testing.assert_allclose(s["function"], model_x.evaluate(mom, plane)[0], rtol=1e-12)
    mono = sweep_monotonicity(s["function"], s["offset_deg"])
    assert set(mono) >= {"slope_sign_changes", "spearman", "monotonic"}
    run = constrained_servo(model_x, 3, iterations=40)
    vel, err = np.asarray(run["velocity"]), np.abs(run["pose_error_deg"])
    assert run["status"] == "ok" and np.all(vel[:, [0, 1, 2, 4, 5]] == 0)
    assert err[0] == pytest.approx(10.0, abs=1e-6)
    assert np.all(np.diff(err) < 0) and err[-1] < 0.7 * err[0]  # e^(-gain t) = 0.51 at 40


def test_loaded_model_rows_one_view_as_the_servo_reads_them(tmp_path):
    """The servo's function set calls ``model.evaluate(moments, plane)`` on one view and reads
    a value and a (6,) row; with Liu-initialized models those are Liu's sx, sy (eq. 2.50)."""
    from momentvs.setup.lab import desired_pose

    view = exact_moments(camera_from_target(desired_pose() @ se3_exp([0.01, 0, 0, 0.1, 0, 0])))
    ref = compute_features(view.moments, view.plane, ("sx_liu", "sy_liu"))
    for dof, axis, name in ((3, "x", "sx_liu"), (4, "y", "sy_liu")):
        m = FunctionFeature(FunctionStructure(literature=LIT)).init_literature(dof)
        model = load_model(save_model(tmp_path / axis, m, TrainConfig(axis=axis)))[0]
        F, L = model.evaluate(view.moments, view.plane)
        assert np.shape(F) == () and np.shape(L) == (6,)
        np.testing.assert_allclose(float(F), ref[name].value, rtol=1e-9)
        np.testing.assert_allclose(L, ref[name].L, rtol=1e-6, atol=1e-9 * np.abs(L).max())
