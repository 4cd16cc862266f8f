"""Experiments and their CLI: servo sim JSON, outputs, compare, Monte-Carlo, tuning."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app
from momentvs.errors import InputError
from momentvs.experiments.montecarlo import random_initial_poses, wilson_interval
from momentvs.experiments.runs import POSES_MM_DEG, SimConfig, build_loop, run_sim, with_tuned
from momentvs.experiments.tuned import load_tuned, save_tuned
from momentvs.servo.metrics import dof_metrics
from momentvs.setup.reference import servo_metrics
from momentvs.viz.cells import fmt_number

runner = CliRunner()
FAST = ["--robot", "free", "--exact", "--rate", "10"]
DOFS = ("x", "y", "z", "rx", "ry", "rz")
ERRS = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
VELS = ("vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s")


def _csv_metrics(path) -> dict:
    """Tables 5.12-5.14's metrics recomputed from a run's log.csv (pose error mm/deg,
    velocity mm/s and rad/s), and the last row's pose error."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    pe = np.array([[float(r[f"err_{k}"]) for k in ERRS] for r in rows])
    v = np.array([[float(r[k]) for k in VELS] for r in rows])
    v[:, :3] *= 1000.0
    out = {}
    for key, series in (("pose_error", pe), ("velocity", v)):
        m = dof_metrics(series)
        out[key] = {d: {k: float(m[k][i]) for k in ("rms", "max", "std")}
                    for i, d in enumerate(DOFS)}  # fmt: skip
    return out | {"final": dict(zip(ERRS, pe[-1], strict=True)), "rows": rows}


def _assert_metrics_close(a, b, rtol=1e-7):
    for key in ("pose_error", "velocity"):
        for d in DOFS:
            for stat in ("rms", "max", "std"):
                x, y = a[key][d][stat], b[key][d][stat]
                assert np.isclose(x, y, rtol=rtol, atol=1e-9), (key, d, stat, x, y)


def test_servo_sim_json_shape():
    r = runner.invoke(app, ["servo", "sim", "--method", "tahri", "--pose", "A",
                            "--duration", "20", *FAST, "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    for key in ("method", "converged", "time_to_converge_s", "final_error", "metrics",
                "path_length_ratio", "iterations"):  # fmt: skip
        assert key in s
    assert s["method"] == "tahri" and s["iterations"] == 200
    assert set(s["final_error"]) == {"x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"}
    for data in ("pose_error", "velocity"):
        assert set(s["metrics"][data]) == set(DOFS)
        for d in DOFS:
            assert set(s["metrics"][data][d]) == {"rms", "max", "std"}
    # Table 5.12's z error of pose A starts at -113.32 mm (desired - current)
    assert np.isclose(s["metrics"]["pose_error"]["z"]["max"], -113.32, atol=0.01)
    assert s["converged"] and 0 < s["time_to_converge_s"] < 20 and s["path_length_ratio"] >= 1


def test_servo_sim_bad_input_exits_2():
    for args in (["--pose", "Q"], ["--initial", "1,2,3"], ["--pose", "A", "--method", "bogus"],
                 ["--pose", "A", "--robot", "ur5"], [], ["--pose", "A", "--gains", "1,2"],
                 ["--pose", "A", "--initial", "1,2,3,4,5,6"]):  # fmt: skip
        r = runner.invoke(app, ["servo", "sim", *args])
        assert r.exit_code == 2, (args, r.output)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr


def test_servo_sim_denso_unreachable_is_input_error():
    with pytest.raises(InputError, match="unreachable"):
        run_sim(SimConfig(initial=(307.5, 0, 900, 180, 0, 0), robot="denso", frames="exact"))


def test_servo_sim_writes_outputs_that_agree_with_each_other(tmp_path):
    r = runner.invoke(app, ["servo", "sim", "--pose", "B", "--duration", "3", "--robot", "denso",
                            "--rate", "10", "--out", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    for name in ("trajectory.png", "pose_error.png", "normalized_velocity.png", "centroid.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["robot"] == "denso" and s["frames"] == "render" and s["iterations"] == 30
    # the summary's metrics and final error are those of the logged steps
    m = _csv_metrics(tmp_path / "log.csv")
    _assert_metrics_close(s["metrics"], m)
    for k in ERRS:
        assert np.isclose(s["final_error"][k], m["final"][k], rtol=1e-8, atol=1e-9), k
    rows = m["rows"]
    assert len(rows) == s["iterations"] + 1 and rows[-1]["verdict"] == "stop"
    assert np.isclose(float(rows[-1]["t_s"]) - float(rows[0]["t_s"]), s["duration_s"])
    # the first row is the initial pose B (Table 5.10), desired - current its error
    first = [float(rows[0][k]) for k in ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")]
    np.testing.assert_allclose(first, POSES_MM_DEG["B"], atol=1e-5)
    assert "wrote" in r.stdout and str(tmp_path / "log.csv") in r.stdout


def test_compare_report_numbers_are_the_runs_metrics(tmp_path):
    methods = ("liu", "pbvs")
    r = runner.invoke(app, ["compare", "--methods", ",".join(methods), "--poses", "A",
                            "--duration", "2", *FAST, "--out", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    report = (tmp_path / "report.md").read_text()
    res = json.loads((tmp_path / "compare.json").read_text())
    assert (tmp_path / "trajectory_A.png").read_bytes()[:4] == b"\x89PNG"
    thesis = servo_metrics()["A"]
    # every cell of the report's pose-A table: ours recomputed from each run's log.csv, the
    # thesis' Liu figure from the shipped Table 5.12
    ours = {m: _csv_metrics(tmp_path / f"A_{m}" / "log.csv") for m in methods}
    cells = {}
    for line in report.splitlines():
        parts = [p.strip() for p in line.strip("|").split("|")]
        if len(parts) == 8 and parts[0] in ("pose_error", "velocity"):
            cells[(parts[0], parts[1], parts[3])] = parts[4:7]
    assert len(cells) == 2 * 6 * 3
    for (data, dof, stat), (liu, pbvs, th) in cells.items():
        j = ("rms", "max", "std").index(stat)
        assert th == fmt_number(thesis[data][dof]["Liu"][j]), (data, dof, stat)
        for m, cell in zip(methods, (liu, pbvs), strict=True):
            assert cell == fmt_number(ours[m][data][dof][stat]), (m, data, dof, stat, cell)
    for m in methods:  # compare.json carries the same numbers unrounded
        _assert_metrics_close(res["runs"]["A"][m]["metrics"], ours[m])
        s = json.loads((tmp_path / f"A_{m}" / "summary.json").read_text())
        assert s["metrics"] == res["runs"]["A"][m]["metrics"]
    # the convergence line: state and final errors of each run's summary
    conv = next(line for line in report.splitlines() if line.startswith("| A |"))
    for m in methods:
        fe = res["runs"]["A"][m]["final_error"]
        et = max(abs(fe[k]) for k in ERRS[:3])
        assert f"final {et:.1f} mm" in conv
    r = runner.invoke(app, ["compare", "--poses", "Z", *FAST])
    assert r.exit_code == 2 and r.stderr.startswith("error: ")


def test_monte_carlo_counts_the_runs_it_made():
    r = runner.invoke(app, ["compare", "--methods", "pbvs", "--random", "3", "--seed", "1",
                            "--duration", "8", *FAST, "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)["methods"]["pbvs"]
    # the same runs one by one: the poses of seed 1, the k-th run with seed base + k
    base = SimConfig(method="pbvs", duration_s=8, rate_hz=10, robot="free", frames="exact")
    sums = [run_sim(replace(base, initial=p, seed=k)).summary
            for k, p in enumerate(random_initial_poses(3, 1))]  # fmt: skip
    ok = sum(s["converged"] for s in sums)
    assert (res["runs"], res["unreachable"], res["converged"]) == (3, 0, ok)
    assert res["success_rate"] == ok / 3
    assert res["success_ci95"] == list(wilson_interval(ok, 3))
    ttc = [s["time_to_converge_s"] for s in sums if s["converged"]]
    assert res["median_time_to_converge_s"] == (float(np.median(ttc)) if ttc else None)
    assert sum(res["stop_reasons"].values()) == 3


def test_wilson_interval():
    lo, hi = wilson_interval(5, 10)
    assert np.isclose(lo, 0.2366, atol=1e-4) and np.isclose(hi, 0.7634, atol=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and np.isclose(hi, 0.2775, atol=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_tune_gains_reports_what_its_gains_do():
    pytest.importorskip("optuna")
    from momentvs.experiments.tuning import evaluate_gains

    args = ["--method", "pbvs", "--trials", "2", "--train", "1", "--test", "1"]
    r = runner.invoke(app, ["tune", "gains", *args, "--duration", "4", "--rate", "10", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert all(0.05 <= g <= 2.0 for g in res["best_gains"]) and len(res["best_gains"]) == 6
    # the first trial is the defaults (clipped to the range): the best is at least as good
    base = SimConfig(method="pbvs", duration_s=4, rate_hz=10, robot="free", frames="exact")
    poses = random_initial_poses(2, 0)
    train, test = poses[:1], poses[1:]
    assert res["train_score"] == evaluate_gains(res["best_gains"], train, base)["score"]
    assert res["train_score"] <= evaluate_gains(res["default_gains"], train, base)["score"]
    assert res["held_out"]["best"] == evaluate_gains(res["best_gains"], test, base)
    assert res["held_out"]["default"] == evaluate_gains(res["default_gains"], test, base)


def test_tune_gains_with_named_poses_trains_on_them_too(tmp_path):
    pytest.importorskip("optuna")
    from momentvs.experiments.tuning import evaluate_gains

    f = tmp_path / "tuned.json"
    args = ["--method", "pbvs", "--trials", "2", "--train", "1", "--test", "1", "--duration", "3"]
    args += ["--rate", "10", "--named-poses", "--save-tuned", str(f), "--json", "--workers", "2"]
    r = runner.invoke(app, ["tune", "gains", *args])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert res["named_poses"] == list(POSES_MM_DEG)
    # the training score is over A-E and the one random pose, the held-out pose as without
    base = SimConfig(method="pbvs", duration_s=3, rate_hz=10, robot="free", frames="exact")
    poses = random_initial_poses(2, 0)
    train = [tuple(POSES_MM_DEG[k]) for k in POSES_MM_DEG] + poses[:1]
    assert res["train_score"] == evaluate_gains(res["best_gains"], train, base)["score"]
    assert res["held_out"]["best"] == evaluate_gains(res["best_gains"], poses[1:], base)
    assert load_tuned(f)["pbvs"]["search"]["named_poses"] == list(POSES_MM_DEG)
    bad = runner.invoke(app, ["tune", "gains", "--method", "pbvs", "--workers", "0"])
    assert bad.exit_code != 0 and "--workers must be >= 1, got 0" in bad.output


def test_tune_gains_saves_a_tuned_file_that_servo_sim_reads(tmp_path):
    pytest.importorskip("optuna")
    f = tmp_path / "tuned.json"
    args = ["--method", "liu", "--trials", "2", "--train", "1", "--test", "1", "--duration", "3"]
    args += ["--rate", "10", "--interaction", "desired", "--plane", "dnn"]
    r = runner.invoke(app, ["tune", "gains", *args, "--save-tuned", str(f), "--json"])
    assert r.exit_code == 0, r.output
    best = json.loads(r.stdout)["best_gains"]
    entry = load_tuned(f)["liu"]
    assert np.allclose(entry["gains"], best, atol=1e-4)
    assert entry["interaction"] == "desired" and entry["plane"] == "dnn"
    cfg = with_tuned(SimConfig(method="liu", duration_s=1, rate_hz=10, robot="free",
                               frames="exact", tuned=True), f)  # fmt: skip
    assert cfg.gains == tuple(entry["gains"]) and cfg.interaction == "desired"
    # the run reads them as stated: its law holds the file's gains and interaction, its L the
    # DNN's plane, and it runs as the same settings given by hand (and unlike the defaults)
    loop, ctx = build_loop(cfg)
    np.testing.assert_array_equal(loop.law.gains, entry["gains"])
    assert loop.law.interaction == "desired" and loop.feature_set.plane_name == "dnn"
    s_tuned = run_sim(cfg).summary
    by_hand = SimConfig(method="liu", duration_s=1, rate_hz=10, robot="free", frames="exact",
                        gains=tuple(entry["gains"]), interaction="desired",
                        plane="dnn")  # fmt: skip
    s_hand = run_sim(by_hand).summary
    s_default = run_sim(replace(by_hand, gains=None, interaction=None, plane=None)).summary
    assert s_tuned["gains"] == entry["gains"] and s_tuned["plane"] == "dnn"
    for k in ("final_error", "metrics", "time_to_converge_s", "iterations", "gains"):
        assert s_tuned[k] == s_hand[k], k
    assert s_tuned["final_error"] != s_default["final_error"]
    # explicit settings win over the tuned ones
    cfg2 = with_tuned(SimConfig(method="liu", interaction="mean", gains=(0.5,)), f)
    assert cfg2.interaction == "mean" and cfg2.gains == (0.5,)
    with pytest.raises(InputError, match="no tuned gains for method 'tahri'"):
        with_tuned(SimConfig(method="tahri"), f)
    with pytest.raises(InputError, match="cannot read tuned gains"):
        load_tuned(tmp_path / "missing.json")
    # a second method is merged, the first kept
    res = json.loads(r.stdout) | {"method": "tahri", "features": ["xn"] * 6}
    save_tuned(res, f)
    assert set(load_tuned(f)) == {"liu", "tahri"}


def test_shipped_tuned_gains_cover_the_classical_sets():
    tuned = load_tuned()
    for m in ("liu", "tahri", "chaumette", "pbvs"):
        assert len(tuned[m]["gains"]) == 6 and all(g > 0 for g in tuned[m]["gains"])
    r = runner.invoke(app, ["servo", "sim", "--method", "liu", "--pose", "A", "--gains", "tuned",
                            "--duration", "2", *FAST, "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert np.allclose(s["gains"], tuned["liu"]["gains"])
    assert s["interaction"] == tuned["liu"]["interaction"]


def test_plane_option_is_checked_and_reported():
    with pytest.raises(InputError, match="unknown plane"):
        SimConfig(plane="guess").check()
    with pytest.raises(InputError, match="moments must be binary or coverage"):
        SimConfig(moments="soft").check()
    base = dict(method="chaumette", initial=POSES_MM_DEG["C"], duration_s=1, rate_hz=10,
                robot="free", frames="exact")  # fmt: skip
    assert run_sim(SimConfig(**base)).summary["plane"] == "dnn"  # chaumette's default
    assert run_sim(SimConfig(**base, plane="true")).summary["plane"] == "true"
    assert run_sim(SimConfig(**(base | {"method": "pbvs"}))).summary["plane"] == "pose"


def test_chaumette_needs_an_estimated_plane_from_pose_c():
    """With the desired plane in its L, chaumette diverges from C; with the DNN's plane
    estimate of each view (its default) it converges (free camera, exact moments)."""
    base = dict(method="chaumette", initial=POSES_MM_DEG["C"], duration_s=20, robot="free",
                frames="exact")  # fmt: skip
    assert run_sim(SimConfig(**base)).summary["converged"]
    assert not run_sim(SimConfig(**base, plane="desired")).summary["converged"]


def test_random_initial_poses_come_from_the_data_set_distribution():
    from momentvs.datasets.sampler import PoseSampler
    from momentvs.geometry import pose_from_thesis

    poses = random_initial_poses(20, seed=3)
    assert poses == random_initial_poses(20, seed=3) and poses != random_initial_poses(20, 4)
    T = np.stack([pose_from_thesis(*p) for p in poses])
    assert np.all(PoseSampler().contains(T, tol=1e-6))


def test_poses_table_5_10():
    assert POSES_MM_DEG["A"] == (314.05, 37.05, 413.32, 166.21, -11.40, -16.25)
    assert set(servo_metrics()) == {"A", "B", "C"}


def test_coverage_moments_let_tahri_converge_on_clean_frames():
    """With the binary mask tahri settles ~60 mm / 12 deg off from B on clean frames (a false
    equilibrium of its nearly tilt-blind c1, c2); coverage moments remove it."""
    base = dict(method="tahri", initial=POSES_MM_DEG["B"], duration_s=15, robot="free",
                frames="render", profile="clean")  # fmt: skip
    cov = run_sim(SimConfig(**base, moments="coverage")).summary
    assert cov["converged"], cov["final_error"]
    assert max(abs(v) for v in cov["final_error"].values()) < 1.0  # mm and deg
