"""The thesis' reference tables ship with the package: a copy of `src/` alone (no `../shared`
beside it, as a wheel or a clone elsewhere) prints the thesis' figures beside ours."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from momentvs.errors import InputError
from momentvs.setup import lab, reference

SRC = Path(__file__).resolve().parents[1] / "src"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "thesis_tables.json"


def test_shipped_tables_are_the_project_reference():
    if not SHARED.is_file():
        pytest.skip("no ../shared/reference beside this checkout")
    assert reference.thesis_tables() == json.loads(SHARED.read_text())


def test_lab_constants_come_from_the_tables():
    t510 = reference.table("table_5_10_poses")
    assert lab.POSES_MM_DEG["C"] == tuple(t510["C"]) == (368.71, -74.09, 386.8, 200.14, -3.59, 12.0)
    assert lab.DESIRED_MM_DEG == (307.5, 0.0, 300.0, 180.0, 0.0, 0.0)
    # Table 3.2 in mm -> the sampler's box in m, the same floats as the literals
    assert lab.BOX_M == ((0.2075, 0.4075), (-0.15, 0.15), (0.15, 0.5))
    assert set(reference.servo_metrics()) == {"A", "B", "C"}
    with pytest.raises(InputError, match="no table 'table_9_9'"):
        reference.table("table_9_9")
    with pytest.raises(InputError, match="cannot read thesis tables"):
        reference.thesis_tables("/nonexistent/tables.json")


def test_a_copy_of_src_alone_prints_the_thesis_figures(tmp_path):
    shutil.copytree(SRC / "momentvs", tmp_path / "src" / "momentvs",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "src"))
    cmd = [
        sys.executable,
        "-c",
        "from momentvs.cli import app; app()",
        "compare",
        "--methods",
        "pbvs",
        "--poses",
        "A",
        "--duration",
        "1",
        "--robot",
        "free",
        "--exact",
        "--json",
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    rows = out["tables"]["A"]
    thesis = {(r["data"], r["dof"], r["stat"]): r["thesis_liu"] for r in rows}
    # Table 5.12, pose A, Liu: x RMS 30.883 mm
    assert thesis[("pose_error", "x", "rms")] == 30.883
    assert all(v is not None for v in thesis.values())
    check = [sys.executable, "-c", "import momentvs.setup.reference as r; print(r.TABLES_PATH)"]
    where = subprocess.run(check, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert where.stdout.strip().startswith(str(tmp_path))  # the copy's own data, not ours


def test_dnn_report_takes_the_thesis_averages_from_table_5_9():
    from momentvs.learn.dnn.evaluate import report_lines
    from momentvs.learn.dnn.inputs import POSE_NAMES

    t59 = reference.dnn_reference()["table_5_9"]
    res = {
        "n": 10,
        "mae": {k: 1.0 for k in POSE_NAMES},
        "scaled_mae": {k: 1e-3 for k in POSE_NAMES},
        "average_mae": {"translation_mm": 1.0, "rotation_deg": 1.0},
        "average_scaled_mae": 1e-3,
        "interaction_matrix": [[0.0] * 6] * 6,
        "interaction_matrix_joint": [[0.0] * 6] * 6,
    }
    text = "\n".join(report_lines(res, {"table_5_9": t59}))
    assert "(thesis 5.82)" in text and "(thesis 1.37)" in text  # (7.45+5.83+4.18)/3, ...
    assert "(thesis n/a)" in "\n".join(report_lines(res, None))
