"""Function-based features (thesis ch. 4): structure, interaction matrix, costs, training, CLI."""

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
typer = pytest.importorskip("typer")

from typer.testing import CliRunner  # noqa: E402

from momentvs import compute_features, polygon_moments  # noqa: E402
from momentvs.cli.function import evaluate_function_command, train_function_command  # noqa: E402
from momentvs.datasets.generate import generate  # noqa: E402
from momentvs.datasets.store import load_dataset  # noqa: E402
from momentvs.learn.function.features import (  # noqa: E402
    MOMENTS,
    CostWeights,
    FunctionFeature,
    FunctionStructure,
    TrainConfig,
    cost_terms,
    literature_feature,
    load_model,
    moment_inputs,
    prepare,
    save_model,
    train,
)

from .shapes import image_of, point_velocity, random_scenes, random_screws  # noqa: E402

torch.set_num_threads(1)
LIT = ("sx_liu", "sy_liu", "c1", "c2")


def perturbed(structure=None, seed=0, scale=0.05):
    """A model with every parameter non-zero (powers near their start)."""
    m = FunctionFeature(structure or FunctionStructure()).init_random(seed, scale=0.1)
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=p.dtype))
        m.B.w6.fill_(1.0)
    return m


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


def test_parameter_count_and_breakdown_of_table_a1():
    m = FunctionFeature()
    assert m.n_parameters == 252
    per = {"type1": 40, "type2": 60, "type3": 9, "type4": 6, "type5": 10, "type6": 1}
    assert m.breakdown() == {"A": per, "B": per}
    assert sum(per.values()) == 126
    ext = FunctionFeature(FunctionStructure(literature=LIT, signed_powers=True))
    assert ext.n_parameters == 252 + 2 * (len(LIT) + 10)


@pytest.mark.parametrize("structure", [{}, {"literature": LIT, "signed_powers": True}])
def test_interaction_matrix_matches_finite_differences_of_camera_motion(structure):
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
    assert np.all(np.isfinite(F))
    assert np.max(np.abs(predicted - numeric) / scale) < 1e-5
    # the closed-form rows used for training equal the autograd ones
    mu, L_mu = moment_inputs(M, plane)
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


def test_literature_init_is_liu_feature():
    P, normals = random_scenes(10, v=9, seed=9, tilt=0.4)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    m = FunctionFeature(FunctionStructure(literature=LIT)).init_literature(3)
    F, L = m.evaluate(M, plane)
    ref = compute_features(M, plane, ("sx_liu",))["sx_liu"]
    np.testing.assert_allclose(F, ref.value, rtol=1e-10)
    np.testing.assert_allclose(L, ref.L, rtol=1e-7, atol=1e-9 * np.abs(ref.L).max())


def test_cost_functions_against_hand_computed_values():
    L = torch.tensor([[0.0, 0.0, 0.0, 2.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.5, 0.0, -1.0]])
    L = L.double()
    F = torch.tensor([1.0, 3.0], dtype=torch.float64)
    ang = torch.tensor([10.0, 20.0], dtype=torch.float64)
    w = CostWeights()
    t = {k: float(v) for k, v in cost_terms(L, F, ang, 3, w).items()}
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
    assert t["mae"] == pytest.approx((1.0 + 1.0 + 0.5 + 1.0) / 12)
    assert t["mse_full"] == pytest.approx((1.0 + 1.0 + 0.25 + 1.0) / 2)
    # anti-correlated: |rho| = 1 too; constant F: rho = 0, penalty 1
    t2 = cost_terms(L, torch.tensor([1.0, 1.0], dtype=torch.float64), ang, 3, w)
    assert float(t2["correlation_penalty"]) == pytest.approx(1.0)


def test_training_lowers_the_cost_and_round_trips(small_sets, tmp_path):
    tr = prepare(load_dataset(small_sets["train"]))
    va = prepare(load_dataset(small_sets["val"]))
    res = train(tr, va, TrainConfig(axis="x", cost=1, epochs=10))
    h = res.history
    assert res.best_val_cost < h["val_cost"][0]
    assert res.best_val_cost == min(h["val_cost"])
    save_model(tmp_path / "m", res)
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == [
        "config.json",
        "history.json",
        "weights.npz",
    ]
    with np.load(tmp_path / "m" / "weights.npz", allow_pickle=False) as z:
        assert all(z[k].dtype == np.float64 for k in z.files)
    m2, meta = load_model(tmp_path / "m")
    assert meta["n_parameters"] == 252 and meta["axis"] == "x" and meta["cost_function"] == 1
    F1, L1 = res.model.evaluate(va.moments, va.plane)
    F2, L2 = m2.evaluate(va.moments, va.plane)
    np.testing.assert_array_equal(F1, F2)
    np.testing.assert_array_equal(L1, L2)


@pytest.mark.parametrize("cost", [2, 3])
def test_other_costs_train(small_sets, cost):
    tr = prepare(load_dataset(small_sets["train"]), 1500)
    cfg = TrainConfig(axis="y", cost=cost, epochs=8, init="literature", structure_literature=LIT)
    res = train(tr, None, cfg)
    assert np.isfinite(res.best_val_cost)
    assert res.best_val_cost <= res.history["val_cost"][0]


def test_cli_train_and_evaluate_json(small_sets, tmp_path):
    app = typer.Typer()
    train_app, eval_app = typer.Typer(), typer.Typer()
    train_app.command("function")(train_function_command)
    eval_app.command("function")(evaluate_function_command)
    app.add_typer(train_app, name="train")
    app.add_typer(eval_app, name="evaluate")
    runner = CliRunner()
    out = tmp_path / "model"
    r = runner.invoke(
        app,
        [
            "train",
            "function",
            "--axis",
            "y",
            "--cost",
            "1",
            "--data",
            str(small_sets["train"]),
            "--val",
            str(small_sets["val"]),
            "--out",
            str(out),
            "--epochs",
            "2",
            "--quiet",
        ],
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
    r = runner.invoke(
        app, ["evaluate", "function", str(tmp_path / "nope"), "--data", str(small_sets["val"])]
    )
    assert r.exit_code == 2 and "not a function-feature model" in r.output


def test_function_feature_set_sweep_and_constrained_servo(tmp_path):
    from momentvs.learn.function.evaluate import constrained_servo, sweep, sweep_monotonicity
    from momentvs.learn.function.features import sweep_inputs
    from momentvs.servo.feature_sets import FEATURE_SETS
    from momentvs.setup.lab import desired_pose
    from momentvs.sim.truth import camera_from_target, exact_moments

    _, mom, plane = sweep_inputs(3, step_deg=5.0)
    paths = []
    for dof, axis in ((3, "x"), (4, "y")):
        m = FunctionFeature(FunctionStructure(literature=LIT)).init_literature(dof)
        paths.append(save_model(tmp_path / axis, m, TrainConfig(axis=axis)))
    model_x = load_model(paths[0])[0]
    s = sweep(model_x, 3, step_deg=1.0)
    np.testing.assert_allclose(s["function"], s["liu"], rtol=1e-10)
    mono = sweep_monotonicity(s["function"], s["offset_deg"])
    assert set(mono) >= {"slope_sign_changes", "spearman", "monotonic"}
    run = constrained_servo(model_x, 3, iterations=5)
    assert len(run["velocity"]) == 5 and np.all(
        np.asarray(run["velocity"])[:, [0, 1, 2, 4, 5]] == 0
    )
    fs = replace(FEATURE_SETS["function"], models=tuple(str(p) for p in paths))
    view = exact_moments(camera_from_target(desired_pose()))
    ref = fs.reference(view.moments, view.plane)
    s_, L_ = fs.measure(view.moments, ref)
    liu = FEATURE_SETS["liu"]
    s_l, L_l = liu.measure(view.moments, liu.reference(view.moments, view.plane))
    np.testing.assert_allclose(s_, s_l, rtol=1e-9)
    np.testing.assert_allclose(L_, L_l, rtol=1e-6, atol=1e-9)
    assert MOMENTS[0] == "00"


def test_fused_kernel_gradients_match_torch_autograd(small_sets):
    tr = prepare(load_dataset(small_sets["train"]), 400)
    for lit in ((), LIT):
        m = perturbed(FunctionStructure(scene_scales(tr.moments, tr.plane), literature=lit))
        inp = m.fast_inputs(tr.mu, tr.L_mu)
        g = torch.Generator().manual_seed(4)
        gF, gL, gB = (
            torch.randn(s, generator=g, dtype=torch.float64) for s in (400, (400, 6), 400)
        )
        out = []
        for fn in (m.fast_value_and_interaction, m.torch_value_and_interaction):
            m.zero_grad()
            F, L, B = fn(inp, denominator=True)
            ((F * gF).sum() + (L * gL).sum() + (B * gB).sum()).backward()
            out.append((F.detach(), L.detach(), [p.grad.clone() for p in m.parameters()]))
        (F1, L1, g1), (F2, L2, g2) = out
        np.testing.assert_allclose(F1, F2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(L1, L2, rtol=1e-8, atol=1e-9 * float(L2.abs().max()))
        for a, b in zip(g1, g2, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-8 * float(b.abs().max() + 1e-300))


def test_cost_ii_is_overflow_free_and_exact_below_the_cap():
    from momentvs.learn.function.features import penalty_ii

    w = CostWeights()
    d = torch.tensor([0.05, 1.0, 500.0, 1e5, 1e9], dtype=torch.float64, requires_grad=True)
    exact = penalty_ii(d.detach(), w)
    capped = penalty_ii(d, w, w.exp_cap)
    assert not torch.isfinite(exact[-1])  # eq. 4.15 itself overflows far from the band
    assert torch.all(torch.isfinite(capped))
    np.testing.assert_allclose(capped[:3].detach(), exact[:3], rtol=1e-12)
    capped.sum().backward()
    assert torch.all(torch.isfinite(d.grad)) and torch.all(d.grad > 0)


def test_cost_ii_from_a_cost_i_model_is_finite_and_decreasing(small_sets, tmp_path):
    tr = prepare(load_dataset(small_sets["train"]))
    res1 = train(tr, None, TrainConfig(axis="x", cost=1, epochs=3))
    save_model(tmp_path / "c1", res1)
    res2 = train(tr, None, TrainConfig(axis="x", cost=2, epochs=6, init_from=str(tmp_path / "c1")))
    h = np.asarray(res2.history["val_cost"])
    assert np.all(np.isfinite(h)) and res2.best_val_cost < h[0]
    with pytest.raises(Exception, match="structure"):
        train(
            tr,
            None,
            TrainConfig(cost=2, epochs=1, signed_powers=True, init_from=str(tmp_path / "c1")),
        )
