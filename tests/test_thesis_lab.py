"""The defaults reproduce what the thesis' lab did (5.6, Tables 5.10-5.14): `liu` converges
from A-E with the free camera and from A-C on the Denso with realistic frames (within 1 cm and
3 deg, the thesis' criterion); `chaumette` with the free camera ends at one of its two resting
points from A-E.

Since issue 16's DNN (chaumette's default plane, within 0.3 deg of the truth), chaumette rests
either at the goal or at its second resting point, 8.9-10.6 mm away as with the true plane
(README Servoing, docs/depth_plane.md); which one, from B and D, turns on the last bits of the
floating-point rounding (it differs between an Intel and an AMD CPU), so the test asks for
either: within 12 mm and 3 deg."""

import pytest

from momentvs.experiments.runs import SimConfig, run_sim
from momentvs.setup.lab import POSES_MM_DEG

FREE_EXACT = dict(robot="free", frames="exact", duration_s=70.0)
DENSO_REALISTIC = dict(robot="denso", frames="render", profile="realistic", duration_s=60.0)


@pytest.mark.parametrize(
    "method, pose, where",
    [("liu", p, FREE_EXACT) for p in "ABCDE"] + [("liu", p, DENSO_REALISTIC) for p in "ABC"],
)
def test_defaults_converge_where_the_thesis_lab_did(method, pose, where):
    s = run_sim(SimConfig(method=method, initial=POSES_MM_DEG[pose], **where)).summary
    assert s["converged"], (method, pose, s["final_error"], s["stop_reason"])
    assert s["stop_reason"] == "duration" and s["time_to_converge_s"] is not None


@pytest.mark.parametrize("pose", "ABCDE")
def test_chaumette_ends_at_one_of_its_resting_points(pose):
    s = run_sim(SimConfig(method="chaumette", initial=POSES_MM_DEG[pose], **FREE_EXACT)).summary
    fe = s["final_error"]
    mm = max(abs(fe[k]) for k in ("x_mm", "y_mm", "z_mm"))
    deg = max(abs(fe[k]) for k in ("rx_deg", "ry_deg", "rz_deg"))
    assert mm < 12.0 and deg < 3.0, (pose, fe, s["stop_reason"])
    assert s["stop_reason"] == "duration"
