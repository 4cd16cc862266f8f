"""Pinned figures of a few servo runs, computed by the pre-refactor code.

The numbers below are those of ``/tmp/golden/before/*.json``: the output of ``momentvs servo
sim ... --json`` of the code before the servo/experiments redesign (each case names its
command line), the golden capture ``/tmp/golden/capture.sh`` that the redesign was checked
against (file by file, bit for bit). Here they are compared to 1e-9 relative on the kind of
CPU they were pinned on (tests/pins.py; looser elsewhere, ``OFF_CPU_REL``), iterations and
settings exactly: a change of the loop, a feature set, the law, the
simulated robot or the image pipeline that moves a servo figure shows up here. Where a default
has changed since (liu's gains and plane, chaumette's interaction matrix), the case gives the
old setting explicitly, so the pin still checks the same computation.
"""

import math
from pathlib import Path

import pytest

from momentvs.experiments.runs import SimConfig, run_sim
from momentvs.setup.lab import POSES_MM_DEG

from .pins import PINNING_CPU, cpu_vendor

#: Relative tolerance on another kind of CPU than the pins' (tests/pins.py): last-bit rounding
#: of numba's and OpenBLAS's kernels, measured up to 1e-6 apart on an AMD EPYC; chaumette from
#: D does not converge (it crosses a saddle for 300 iterations) and amplifies the same rounding
#: to 16 % there, so off the pins' CPU only its outcome and its figures to 25 % are checked.
OFF_CPU_REL = {"chaumette_D_free_exact": 0.25}
OFF_CPU_REL_DEFAULT = 1e-5
#: The CPU vendor a case was pinned on, where it is not the pinning CPU of tests/pins.py.
PIN_CPU = {"dnn_A_denso_real": "AuthenticAMD"}

#: The model these runs were pinned with: the network shipped before issue 16 (without its
#: refine.json, so the loop runs the network alone, as it did then).
NETWORK_2025 = str(Path(__file__).parent / "data" / "dnn_network_2025")

CASES = [
    # momentvs servo sim --method liu --pose A --robot free --frames exact --duration 20 --json
    (
        "liu_A_free_exact",
        # the defaults of then, given explicitly since issue 18 changed liu's (see feature_sets)
        dict(
            method="liu",
            initial=POSES_MM_DEG["A"],
            robot="free",
            frames="exact",
            duration_s=20,
            gains=(0.9, 0.9, 1.0, 1.0, 1.0, 0.3),
            plane="desired",
        ),
        {
            "converged": True,
            "time_to_converge_s": 11.333333333333304,
            "iterations": 600,
            "stop_reason": "duration",
            "final_error": {
                "x_mm": 0.0660619792881012,
                "y_mm": 1.0110056581582216,
                "z_mm": 0.003595353729124451,
                "rx_deg": -0.19083190292758445,
                "ry_deg": -0.01217343946959204,
                "rz_deg": 0.02562217170421377,
            },
            "rms_pose_error": {
                "x": 7.733848758237266,
                "y": 25.417488298214494,
                "z": 17.42841810063545,
                "rx": 5.0199000561952305,
                "ry": 2.048945532910934,
                "rz": 3.8656608332832865,
            },
            "path_length_ratio": 1.96352813772591,
            "gains": [0.9, 0.9, 1.0, 1.0, 1.0, 0.3],
            "interaction": "current",
            "plane": "desired",
        },
    ),
    # momentvs servo sim --method tahri --pose B --robot denso --frames exact --duration 20 --json
    (
        "tahri_B_denso_exact",
        dict(
            method="tahri", initial=POSES_MM_DEG["B"], robot="denso", frames="exact", duration_s=20
        ),
        {
            "converged": True,
            "time_to_converge_s": 5.433333333333324,
            "iterations": 600,
            "stop_reason": "duration",
            "final_error": {
                "x_mm": -0.001094223759434687,
                "y_mm": 0.003172080610986206,
                "z_mm": -0.005337531370830373,
                "rx_deg": -0.0009436428723006429,
                "ry_deg": 0.00046327940924584254,
                "rz_deg": -0.00028256198572762514,
            },
            "rms_pose_error": {
                "x": 4.716004968762407,
                "y": 16.577422493488992,
                "z": 31.62693924639495,
                "rx": 5.321383450429684,
                "ry": 2.629313785399918,
                "rz": 2.3757169960407065,
            },
            "path_length_ratio": 1.03254837485616,
            "gains": [0.5, 0.5, 0.5, 0.5, 0.5, 0.5],
            "interaction": "desired",
            "plane": "desired",
        },
    ),
    # momentvs servo sim --method chaumette --pose D --robot free --frames exact --duration 10
    #   --json
    (
        "chaumette_D_free_exact",
        dict(
            method="chaumette",
            interaction="mean",  # the default of then (issue 18 changed it to the current L)
            initial=POSES_MM_DEG["D"],
            robot="free",
            frames="exact",
            duration_s=10,
            dnn_model=NETWORK_2025,  # its default plane is the DNN's: the model of then
        ),
        {
            "converged": False,
            "time_to_converge_s": None,
            "iterations": 300,
            "stop_reason": "duration",
            "final_error": {
                "x_mm": 0.43425485148662624,
                "y_mm": -16.736439656686017,
                "z_mm": -1.265691030163052,
                "rx_deg": 3.0248495378592395,
                "ry_deg": -0.05441979101962602,
                "rz_deg": -0.4040037000014536,
            },
            "rms_pose_error": {
                "x": 13.413253408743174,
                "y": 15.633513711439063,
                "z": 72.60322767378473,
                "rx": 3.8402621547794276,
                "ry": 1.6683380029421955,
                "rz": 7.816110580035832,
            },
            "path_length_ratio": 1.6593901639910176,
            "gains": [0.5, 0.5, 0.5, 0.5, 0.5, 0.5],
            "interaction": "mean",
            "plane": "dnn",
        },
    ),
    # momentvs servo sim --method pbvs --pose C --robot denso --frames render --duration 5 --json
    (
        "pbvs_C_denso_render",
        dict(
            method="pbvs",
            initial=POSES_MM_DEG["C"],
            robot="denso",
            frames="render",
            duration_s=5,
            profile="clean",  # the default of then (the defaults are realistic frames since)
        ),
        {
            "converged": True,
            "time_to_converge_s": 4.2999999999999945,
            "iterations": 150,
            "stop_reason": "duration",
            "final_error": {
                "x_mm": -4.5645394116824445,
                "y_mm": 5.792130823968966,
                "z_mm": -6.915734252894823,
                "rx_deg": -1.5676256795565564,
                "ry_deg": 0.38153814282759413,
                "rz_deg": -0.8252182571111746,
            },
            "rms_pose_error": {
                "x": 27.35494979164029,
                "y": 33.63780144551651,
                "z": 39.60063505910688,
                "rx": 9.071735017088779,
                "ry": 1.8878399070159972,
                "rz": 5.254576699479662,
            },
            "path_length_ratio": 0.922051223507187,
            "gains": [0.5, 0.5, 0.5, 0.5, 0.5, 0.5],
            "interaction": "current",
            "plane": "pose",
        },
    ),
    # momentvs servo sim --method dnn --pose A --robot denso --frames render --profile realistic
    #   --duration 5 --json; pinned again when the coverage image's colours became affine
    #   models (its moments moved by design), on an AMD EPYC (PIN_CPU)
    (
        "dnn_A_denso_real",
        dict(
            method="dnn",
            initial=POSES_MM_DEG["A"],
            robot="denso",
            frames="render",
            profile="realistic",
            duration_s=5,
            dnn_model=NETWORK_2025,
        ),
        {
            "converged": False,
            "time_to_converge_s": None,
            "iterations": 150,
            "stop_reason": "duration",
            "final_error": {
                "x_mm": -3.9018592477944036,
                "y_mm": -22.190853168575835,
                "z_mm": -62.20944772497494,
                "rx_deg": 5.0808229878040265,
                "ry_deg": 5.237386827634566,
                "rz_deg": 6.384007949302315,
            },
            "rms_pose_error": {
                "x": 5.1595686849752855,
                "y": 29.405253362170836,
                "z": 86.83847391974865,
                "rx": 9.125668010853758,
                "ry": 8.245391167094457,
                "rz": 10.975581941305489,
            },
            "path_length_ratio": 0.4463447652322978,
            "gains": [0.09, 0.09, 0.12, 0.1719, 0.1719, 0.1719],
            "interaction": "current",
            "plane": "pose",
        },
    ),
]


@pytest.mark.parametrize("name, cfg, pin", CASES, ids=[c[0] for c in CASES])
def test_servo_figures_are_pinned(name, cfg, pin):
    own_cpu = cpu_vendor() == PIN_CPU[name] if name in PIN_CPU else PINNING_CPU
    rel = 1e-9 if own_cpu else OFF_CPU_REL.get(name, OFF_CPU_REL_DEFAULT)

    def _close(a, b):
        return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)

    s = run_sim(SimConfig(**cfg)).summary
    assert s["iterations"] == pin["iterations"] and s["stop_reason"] == pin["stop_reason"]
    assert s["converged"] is pin["converged"]
    if pin["time_to_converge_s"] is None:
        assert s["time_to_converge_s"] is None
    else:
        assert _close(s["time_to_converge_s"], pin["time_to_converge_s"])
    for k, v in pin["final_error"].items():
        assert _close(s["final_error"][k], v), (k, s["final_error"][k], v)
    for d, v in pin["rms_pose_error"].items():
        assert _close(s["metrics"]["pose_error"][d]["rms"], v), (d, v)
    assert _close(s["path_length_ratio"], pin["path_length_ratio"])
    assert (s["gains"], s["interaction"], s["plane"]) == (
        pin["gains"],
        pin["interaction"],
        pin["plane"],
    )
