"""Metrics of thesis 5.6 against hand-computed values."""

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.servo.metrics import (
    converged,
    dof_metrics,
    metrics_table,
    normalized_velocity,
    order_of_magnitude,
    path_length_ratio,
    pose_error_mm_deg,
    time_to_converge,
)


def test_rms_max_std_by_hand():
    x = np.array([[1.0, -3.0], [-2.0, 1.0], [2.0, 2.0], [3.0, 0.0]])
    m = dof_metrics(x)
    assert np.allclose(m["rms"], [np.sqrt(18 / 4), np.sqrt(14 / 4)])
    assert np.allclose(m["max"], [3.0, -3.0])  # signed value of largest magnitude
    # means 1 and 0; population variances (0+9+1+4)/4 and (9+1+4+0)/4
    assert np.allclose(m["std"], [np.sqrt(14 / 4), np.sqrt(14 / 4)])
    table = metrics_table(np.tile(x, 3), np.tile(x, 3))
    assert table["pose_error"]["y"] == pytest.approx([np.sqrt(14 / 4), -3.0, np.sqrt(14 / 4)])
    assert set(table["velocity"]) == {"x", "y", "z", "rx", "ry", "rz"}


def test_order_and_normalized_velocity_eqs_5_7_5_8():
    assert np.allclose(order_of_magnitude([0.0, 14.897, -0.026, 1.0, 999.0]), [1, 10, 0.01, 1, 100])
    v = np.array([[14.9, -0.026, 0.0, 2.0, 0, 0], [7.0, 0.013, 5.0, 1.0, 0, 0]])
    vn = normalized_velocity(v)
    assert np.allclose(vn[0, :3], [1.49, -2.6, 0.0]) and np.allclose(vn[1, :3], [0.7, 1.3, 5.0])


def test_pose_error_thesis_sign_and_units():
    T_star = pose_from_thesis(307.5, 0, 300, 180, 0, 0)
    T_a = pose_from_thesis(314.05, 37.05, 413.32, 166.21, -11.40, -16.25)  # Table 5.10 pose A
    e = pose_error_mm_deg(T_a, T_star)[0]
    # Table 5.12 (DNN) Max of z, rx, rz: -113.316, 13.790, 16.246 -- the starting errors
    assert e == pytest.approx([-6.55, -37.05, -113.32, 13.79, 11.40, 16.25], abs=1e-6)
    T_b = pose_from_thesis(308.93, -57.99, 434.48, 200.75, -8.26, 10.25)
    assert pose_error_mm_deg(T_b, T_star)[0, 3] == pytest.approx(-20.75)  # wrapped, not 339.25


def test_convergence_and_time():
    e = np.zeros((5, 6))
    e[:, 0] = [30, 12, 9, 11, 5]  # mm: leaves 1 cm again at t = 3
    e[:, 4] = [10, 2, 2, 2, 2.9]  # deg
    assert list(converged(e)) == [False, False, True, False, True]
    assert time_to_converge(np.arange(5) * 0.5, e) == 2.0
    e[-1, 5] = -3.5
    assert time_to_converge(np.arange(5) * 0.5, e) is None
    with pytest.raises(InputError):
        time_to_converge(np.arange(4), e)


def test_path_length_ratio():
    p = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0]], dtype=float)
    assert path_length_ratio(p) == pytest.approx(7 / 5)
    assert path_length_ratio(p, goal=[6, 0, 0]) == pytest.approx(7 / 6)
    assert path_length_ratio(np.zeros((3, 3))) == 1.0
    with pytest.raises(InputError):
        path_length_ratio(p[:, :2])


def test_plots_write_pngs(tmp_path):
    from momentvs.viz import plots

    t = np.linspace(0, 1, 20)
    pos = np.column_stack([t, t**2, 1 - t]) * 0.1
    e = np.column_stack([np.cos(t)] * 6)
    files = [
        plots.plot_trajectory(tmp_path / "traj.png", {"liu": pos}, goal_m=pos[-1]),
        plots.plot_pose_error(tmp_path / "err.png", t, e),
        plots.plot_normalized_velocity(tmp_path / "vel.png", t, e + 0.1),
        plots.plot_centroid_path(tmp_path / "c.png", pos[:, :2], desired=(0, 0)),
    ]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_core_does_not_import_matplotlib():
    import subprocess
    import sys

    code = "import sys, momentvs.servo.loop; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
