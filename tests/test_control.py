"""Control law (eq. 2.7), feature sets and their convergence on the exact-moments path."""

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis, se3_exp, so3_exp
from momentvs.servo.feature_sets import (
    LIU_GAINS,
    TABLE_5_11_LIU_GAINS,
    get_feature_set,
    rotation_log,
    theta_u_interaction,
)
from momentvs.servo.law import AdaptiveGain, IBVSLaw, feature_error, pinv, saturate
from momentvs.servo.metrics import converged, pose_error_mm_deg
from momentvs.setup.lab import desired_pose
from momentvs.sim.targets import load_target
from momentvs.sim.truth import camera_from_target, exact_moments, project_outline

TARGET = load_target("pin")
T_DESIRED = desired_pose()
DESIRED_MM_DEG = np.array([307.5, 0.0, 300.0, 180.0, 0.0, 0.0])


# --- law -------------------------------------------------------------------------------------
def test_pinv_matches_moore_penrose_and_thresholds():
    rng = np.random.default_rng(1)
    L = rng.normal(size=(8, 6))
    assert np.allclose(pinv(L), np.linalg.pinv(L))
    assert np.allclose(pinv(L[:6]) @ L[:6], np.eye(6))
    # a rank-5 matrix plus a tiny direction: the threshold drops it, no threshold blows it up
    U, _, Vt = np.linalg.svd(L, full_matrices=False)
    sig = np.array([5, 4, 3, 2, 1, 1e-9])
    Ls = (U * sig) @ Vt
    assert np.linalg.norm(pinv(Ls, rcond=1e-6)) < 2.0
    assert np.linalg.norm(pinv(Ls, rcond=0.0)) > 1e8
    # damping: sigma / (sigma^2 + mu^2)
    P = pinv(Ls, rcond=0.0, damping=0.5)
    s_inv = np.linalg.svd(P, compute_uv=False)
    expect = np.sort(sig / (sig**2 + 0.25))[::-1]
    assert np.allclose(s_inv, expect)


def test_saturation_keeps_direction():
    v = np.array([0.3, -0.4, 0.0, 0.1, 0.0, 0.0])
    out = saturate(v, max_linear=0.1, max_angular=1.0)
    assert np.isclose(np.linalg.norm(out[:3]), 0.1)
    assert np.allclose(np.cross(out[:3], v[:3]), 0) and np.allclose(out / out[0], v / v[0])
    out = saturate(v, max_linear=1.0, max_angular=0.02)  # angular limit scales the screw too
    assert np.isclose(np.linalg.norm(out[3:]), 0.02) and np.allclose(out, v * 0.2)
    assert np.allclose(saturate(v), v)


def test_angle_error_wrapped():
    e = feature_error([0.0, 3.1], [0.0, -3.1], angles=[False, True])
    assert np.isclose(e[1], 6.2 - 2 * np.pi)
    e = feature_error([3.1], [-3.1])  # not an angle: plain difference
    assert np.isclose(e[0], 6.2)
    assert np.isclose(feature_error([np.pi], [0.0], [True])[0], np.pi)  # (-pi, pi]
    assert np.isclose(feature_error([-np.pi], [0.0], [True])[0], np.pi)


def test_law_gains_interaction_choices_and_errors():
    rng = np.random.default_rng(2)
    L, Ls = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    s, s_star = rng.normal(size=6), rng.normal(size=6)
    g = np.array([1, 2, 3, 4, 5, 6.0])
    e = s - s_star
    for choice, M in (("current", L), ("desired", Ls), ("mean", 0.5 * (L + Ls))):
        v = IBVSLaw(g, choice)(s, s_star, L, Ls)
        assert np.allclose(v, -np.linalg.solve(M, g * e))
    # to first order, de/dt = L v = -g e: each error decays at its own rate
    assert np.allclose(L @ IBVSLaw(g)(s, s_star, L), -g * e)
    with pytest.raises(InputError):
        IBVSLaw(g, "mean")(s, s_star, L)  # needs L*
    with pytest.raises(InputError):
        IBVSLaw(g)(s, s_star, L[:5])
    with pytest.raises(InputError):
        IBVSLaw(g[:5])(s, s_star, L)
    with pytest.raises(InputError):
        IBVSLaw(g)(np.r_[s[:5], np.nan], s_star, L)
    with pytest.raises(InputError):
        IBVSLaw(g, "nearest")


def test_adaptive_gain():
    ag = AdaptiveGain(l0=4.0, linf=0.4, slope0=30.0)
    assert np.isclose(ag(0.0), 4.0) and np.isclose(ag(1e3), 0.4)
    h = 1e-7
    assert np.isclose((ag(h) - ag(0.0)) / h, -30.0, rtol=1e-4)
    L = np.eye(6)
    e = np.full(6, 0.5)
    v = IBVSLaw(1.0, adaptive=ag)(e, np.zeros(6), L)
    assert np.allclose(v, -e * ag(0.5) / 4.0)
    with pytest.raises(InputError):
        AdaptiveGain(0.1, 1.0, 1.0)


def test_table_5_11_defaults():
    assert TABLE_5_11_LIU_GAINS == (0.9, 0.9, 150.0, 30.0, 60.0, 0.3)
    assert LIU_GAINS == (0.9, 0.9, 1.0, 1.0, 1.0, 0.3)
    assert get_feature_set("liu").gains == LIU_GAINS
    with pytest.raises(InputError):
        get_feature_set("bogus")


# --- structure at the desired pose ------------------------------------------------------------
def _desired(name, plane_source=None):
    fs = get_feature_set(name, plane_source)
    T = camera_from_target(T_DESIRED)
    if name == "pbvs":
        return fs, fs.reference(T)
    view = exact_moments(T, TARGET)
    return fs, fs.reference(view.moments, view.plane)


def test_liu_structure_at_desired_pose():
    _, ref = _desired("liu")
    L = ref.L / np.abs(ref.L).max(axis=1, keepdims=True)  # row-relative
    z = 0.3
    assert np.isclose(ref.L[0, 0], -1 / z) and np.isclose(ref.L[1, 1], -1 / z)
    assert np.allclose(L[0, [1, 2, 5]], 0, atol=1e-9) and abs(L[0, 3]) < 1e-3  # xg: vx, wy
    assert np.allclose(L[1, [0, 2, 5]], 0, atol=1e-9) and abs(L[1, 4]) < 1e-3  # yg: vy, wx
    assert np.allclose(L[2, [0, 1, 3, 4, 5]], 0, atol=1e-9)  # a: vz only, 2a/Z
    assert np.isclose(ref.L[2, 2], 2 * ref.a_star / z)
    assert np.allclose(ref.L[5, :3], 0, atol=1e-9) and np.isclose(ref.L[5, 5], -1)  # alpha
    # Liu's sx, sy: no translation terms, but (measured) they are not invariant to wz
    assert np.allclose(L[3:5, :3], 0, atol=1e-9)
    assert abs(L[3, 5]) > 0.5


@pytest.mark.parametrize("name", ["tahri", "chaumette"])
def test_invariants_structure_at_desired_pose(name):
    _, ref = _desired(name)
    L = ref.L / np.abs(ref.L).max(axis=1, keepdims=True)
    # rotation features: only wx, wy entries
    assert np.allclose(L[3:5, [0, 1, 2, 5]], 0, atol=1e-9)
    assert np.allclose(ref.L[5, :3], 0, atol=1e-9) and np.isclose(ref.L[5, 5], -1)
    assert np.linalg.cond(ref.L) < 1e4
    if name == "tahri":  # xn, yn, an: -I on the translation block (eq. 2.38)
        assert np.allclose(ref.L[:3, :3], -np.eye(3), atol=1e-9)
        assert np.allclose(ref.L[2, 3:], 0, atol=1e-9)
        # measured: the c1, c2 wx/wy block is well conditioned (row-normalized cond ~ 5.8)
        B = ref.L[3:5, 3:5] / np.linalg.norm(ref.L[3:5, 3:5], axis=1, keepdims=True)
        assert np.linalg.cond(B) < 8


def test_pbvs_at_desired_pose_and_theta_u():
    fs, ref = _desired("pbvs")
    s, L = fs.measure(project_outline(ref.T_cam_target, TARGET), ref, TARGET.outline_points())
    assert np.allclose(s, 0, atol=1e-7) and np.allclose(L, np.eye(6), atol=1e-7)
    tu = np.array([0.3, -0.2, 0.5])
    assert np.allclose(rotation_log(so3_exp(tu)), tu)
    # L_theta-u maps w to d(theta u)/dt (finite differences, body-frame rotation R exp(w dt))
    w, h = np.array([0.1, 0.4, -0.2]), 1e-6
    num = (rotation_log(so3_exp(tu) @ so3_exp(w * h)) - tu) / h
    assert np.allclose(theta_u_interaction(tu) @ w, num, atol=1e-5)


def test_plane_source_estimated_needs_plane():
    fs, ref = _desired("liu", "estimated")
    view = exact_moments(camera_from_target(T_DESIRED), TARGET)
    with pytest.raises(InputError):
        fs.measure(view.moments, ref)
    s, _ = fs.measure(view.moments, ref, view.plane)
    assert np.allclose(s, ref.s)


# --- convergence on the exact path, free camera at 30 Hz ------------------------------------
def _servo(name, offset_mm_deg, steps, dt=1 / 30):
    fs, ref = _desired(name)
    law = IBVSLaw(fs.gains, fs.interaction, angles=fs.angles, max_linear=0.1, max_angular=0.5)
    T = pose_from_thesis(*(DESIRED_MM_DEG + offset_mm_deg))
    for k in range(steps):
        T_ct = camera_from_target(T)
        if name == "pbvs":
            pts = project_outline(T_ct, TARGET)
            s, L = fs.measure(pts, ref, TARGET.outline_points())
        else:
            view = exact_moments(T_ct, TARGET)
            s, L = fs.measure(view.moments, ref, view.plane)
        T = T @ se3_exp(law(s, ref.s, L, ref.L) * dt)
        e = pose_error_mm_deg(T, T_DESIRED)[0]
        if converged(e, tol_mm=1.0, tol_deg=0.1):
            return k + 1, e
    return steps, e


# measured steps to 1 mm / 0.1 deg from (20, -20, 20 mm, 5, -5, 5 deg): liu 604, tahri 237,
# chaumette (mean L) 239, pbvs ~ 235; the budgets leave about 30 % margin
@pytest.mark.parametrize(
    "name, budget", [("liu", 800), ("tahri", 320), ("chaumette", 320), ("pbvs", 320)]
)
def test_converges_from_small_offset(name, budget):
    offset = np.array([20.0, -20.0, 20.0, 5.0, -5.0, 5.0])
    steps, e = _servo(name, offset, budget)
    assert steps < budget, (name, e)
    assert converged(e, tol_mm=1.0, tol_deg=0.1)


def test_dnn_plane_estimator_is_close_to_the_true_plane():
    from momentvs.datasets.sampler import PoseSampler
    from momentvs.servo.feature_sets import DNNPlaneEstimator
    from momentvs.sim.truth import camera_from_target, exact_moments

    est = DNNPlaneEstimator()
    T, _ = PoseSampler().sample(40, np.random.default_rng(5))
    ang, dz, flat = [], [], []
    for Ti in T:
        view = exact_moments(camera_from_target(Ti))
        p, q = est(view.moments), view.plane
        ang.append(np.degrees(np.arccos(min(1.0, p @ q / np.linalg.norm(p) / np.linalg.norm(q)))))
        dz.append(abs(1.0 / p[2] - 1.0 / q[2]) * 1e3)
        flat.append(np.degrees(np.arccos(min(1.0, q[2] / np.linalg.norm(q)))))
    # measured: 0.29 deg and 0.75 mm median over 500 views
    assert np.median(ang) < 1.0 and np.median(dz) < 3.0
    # the desired-pose plane (parallel to the image) is far worse on the same views
    assert np.median(flat) > 5 * np.median(ang)
