"""Experiments and their CLI: servo sim JSON, outputs, compare, Monte-Carlo, tuning."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app
from momentvs.errors import InputError
from momentvs.experiments.runs import (
    POSES_MM_DEG,
    SimConfig,
    load_tuned,
    random_initial_poses,
    run_sim,
    save_tuned,
    wilson_interval,
    with_tuned,
)
from momentvs.setup.reference import servo_metrics

runner = CliRunner()
FAST = ["--robot", "free", "--exact", "--rate", "10"]
DOFS = ("x", "y", "z", "rx", "ry", "rz")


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


def test_servo_sim_writes_outputs(tmp_path):
    r = runner.invoke(app, ["servo", "sim", "--pose", "B", "--duration", "3", "--robot", "denso",
                            "--rate", "10", "--out", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    for name in ("trajectory.png", "pose_error.png", "normalized_velocity.png", "centroid.png",
                 "log.csv", "summary.json"):  # fmt: skip
        assert (tmp_path / name).stat().st_size > 0, name
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["robot"] == "denso" and s["frames"] == "render" and s["iterations"] == 30
    assert len((tmp_path / "log.csv").read_text().splitlines()) == 32


def test_compare_tiny(tmp_path):
    r = runner.invoke(app, ["compare", "--methods", "liu,pbvs", "--poses", "A", "--duration", "2",
                            *FAST, "--out", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 0, r.output
    report = (tmp_path / "report.md").read_text()
    assert "Initial pose A" in report and "thesis Liu" in report
    assert (tmp_path / "trajectory_A.png").is_file()
    assert (tmp_path / "A_liu" / "pose_error.png").is_file()
    res = json.loads((tmp_path / "compare.json").read_text())
    assert set(res["runs"]["A"]) == {"liu", "pbvs"}
    # the thesis' Liu figure (shipped Table 5.12) sits beside ours
    assert servo_metrics()["A"]["pose_error"]["x"]["Liu"][0] == 30.883
    assert "30.883" in report
    row = res["tables"]["A"][0]
    assert (row["data"], row["dof"], row["stat"]) == ("pose_error", "x", "rms")
    assert row["thesis_liu"] == 30.883 and set(row["ours"]) == {"liu", "pbvs"}
    r = runner.invoke(app, ["compare", "--poses", "Z", *FAST])
    assert r.exit_code == 2 and r.stderr.startswith("error: ")


def test_monte_carlo_tiny():
    r = runner.invoke(app, ["compare", "--methods", "pbvs", "--random", "3", "--seed", "1",
                            "--duration", "8", *FAST, "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)["methods"]["pbvs"]
    assert res["runs"] + res["unreachable"] == 3
    lo, hi = res["success_ci95"]
    assert 0 <= lo <= res["success_rate"] <= hi <= 1


def test_wilson_interval():
    lo, hi = wilson_interval(5, 10)
    assert np.isclose(lo, 0.2366, atol=1e-4) and np.isclose(hi, 0.7634, atol=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and np.isclose(hi, 0.2775, atol=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_tune_gains_tiny():
    pytest.importorskip("optuna")
    args = ["--method", "pbvs", "--trials", "2", "--train", "1", "--test", "1"]
    r = runner.invoke(app, ["tune", "gains", *args, "--duration", "4", "--rate", "10", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout)
    assert len(res["best_gains"]) == 6 and set(res["held_out"]) == {"best", "default"}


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
                frames="render")  # fmt: skip
    cov = run_sim(SimConfig(**base, moments="coverage")).summary
    assert cov["converged"], cov["final_error"]
    assert max(abs(v) for v in cov["final_error"].values()) < 1.0  # mm and deg
