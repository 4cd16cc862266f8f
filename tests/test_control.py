"""Control law (eq. 2.7), feature sets and their convergence on the exact-moments path."""

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis, rotation_log, se3_exp, so3_exp
from momentvs.servo.feature_sets import (
    LIU_GAINS,
    TABLE_5_11_LIU_GAINS,
    get_feature_set,
)
from momentvs.servo.interface import View
from momentvs.servo.law import AdaptiveGain, IBVSLaw, feature_error, pinv, saturate
from momentvs.servo.metrics import converged, pose_error_mm_deg
from momentvs.servo.moment_sets import DESIRED_PLANE, TRUE_PLANE
from momentvs.servo.pose_sets import theta_u_interaction
from momentvs.setup.lab import desired_pose, thesis_decay_rates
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


def _area_errors(gains, ticks=12, dz_mm=20.0, rate=30.0):
    """Liu's area error, tick by tick, of a free camera servoed at ``rate`` from the desired
    pose moved back by ``dz_mm`` (exact moments, no saturation: the law as it is)."""
    fs, ref = _desired("liu")
    law = IBVSLaw(gains, fs.interaction, angles=fs.angles)
    T = pose_from_thesis(*(DESIRED_MM_DEG + [0, 0, dz_mm, 0, 0, 0]))
    errs = []
    for _ in range(ticks):
        view = exact_moments(camera_from_target(T), TARGET)
        s, L = fs.measure(View(view.moments, view.plane), ref)
        e = fs.error(s, ref)
        errs.append(e[2])
        T = T @ se3_exp(law.velocity(e, L, ref.L) / rate)
    return np.array(errs)


def test_liu_gains_are_the_rates_the_thesis_lab_reached():
    """Table 5.11's Liu gains read as rates: 150 1/s on the area is past what a 30 Hz loop can
    follow (the sampled map e <- (1 - g dt) e has |1 - 150/30| = 4 > 1), so they cannot be
    what the lab ran. The defaults are the decay rates Tables 5.12-5.14 imply, each within
    10 % of the range its DOF's monotone decays give, and give each tick the decay promised."""
    assert get_feature_set("liu").gains == LIU_GAINS
    rates = thesis_decay_rates()
    by_dof = {d: [r[d] for r in rates.values() if d in r] for d in ("x", "z", "rx", "rz")}
    # xg, yg <- x; a <- z; sx, sy <- rx; alpha <- rz (Table 5.11 prints 0.3, in radians)
    for gain, dof in zip(
        (LIU_GAINS[0], LIU_GAINS[2], LIU_GAINS[3], LIU_GAINS[5]), by_dof, strict=True
    ):
        lo, hi = min(by_dof[dof]), max(by_dof[dof])
        assert 0.9 * lo <= gain <= 1.1 * hi, (dof, gain, by_dof[dof])
    assert LIU_GAINS[5] == TABLE_5_11_LIU_GAINS[5]
    raw = _area_errors(TABLE_5_11_LIU_GAINS, ticks=4, dz_mm=1.0)
    ratio = raw[1:] / raw[:-1]
    assert np.all(ratio < -3.0), ratio  # flips sign and grows each tick: divergence
    lab = _area_errors(LIU_GAINS, dz_mm=1.0)
    ratio = lab[1:] / lab[:-1]
    # no overshoot, and the decay per tick the rate promises, 1 - g dt
    assert np.all((ratio > 0) & (ratio < 1))
    np.testing.assert_allclose(ratio, 1.0 - LIU_GAINS[2] / 30.0, atol=3e-3)
    with pytest.raises(InputError):
        get_feature_set("bogus")


# --- structure at the desired pose ------------------------------------------------------------
def _desired(name, plane=None):
    fs = get_feature_set(name, plane, object_points=TARGET.outline_points())
    T = camera_from_target(T_DESIRED)
    view = exact_moments(T, TARGET)
    return fs, fs.reference(View(view.moments, view.plane, T_cam_target=T))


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
    s, L = fs.measure(View(points=project_outline(ref.T_cam_target, TARGET)), ref)
    assert np.allclose(s, 0, atol=1e-7) and np.allclose(L, np.eye(6), atol=1e-7)
    tu = np.array([0.3, -0.2, 0.5])
    assert np.allclose(rotation_log(so3_exp(tu)), tu)
    # L_theta-u maps w to d(theta u)/dt (finite differences, body-frame rotation R exp(w dt))
    w, h = np.array([0.1, 0.4, -0.2]), 1e-6
    num = (rotation_log(so3_exp(tu) @ so3_exp(w * h)) - tu) / h
    assert np.allclose(theta_u_interaction(tu) @ w, num, atol=1e-5)


AXES = ([1.0, 0, 0], [0, 0, 1.0], [-1.0, 2, 3], [0.3, -0.9, 0.01], [1e-7, 1.0, -1e-7])


@pytest.mark.parametrize("d", [np.inf, 1.0, 0.1, 1e-3, 1e-6, 1e-9, 1e-12, 0.0])
def test_rotation_log_round_trips_near_pi(d):
    """theta-u of so3_exp(theta u) for theta = pi - d, to 1e-14 (the old arccos log of the
    servo set lost ~1e-6 near pi, the IK's returned a vector 1.41 times too long)."""
    theta = 0.5 if d == np.inf else np.pi - d
    for a in AXES:
        tu = theta * np.asarray(a) / np.linalg.norm(a)
        R = so3_exp(tu)
        r = rotation_log(R)
        assert np.linalg.norm(r) <= np.pi + 1e-15
        np.testing.assert_allclose(so3_exp(r), R, atol=1e-15)
        err = np.linalg.norm(r - tu) if d > 0 else min(np.linalg.norm(r - tu),
                                                         np.linalg.norm(r + tu))  # fmt: skip
        assert err < 1e-14, (d, a, err)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-9, 1e-7, 1e-4, 0.7, np.pi / 2])
def test_rotation_log_near_zero_and_both_users(theta):
    import importlib

    ik = importlib.import_module("momentvs.robot.ik")
    for a in AXES:
        tu = theta * np.asarray(a) / np.linalg.norm(a)
        np.testing.assert_allclose(rotation_log(so3_exp(tu)), tu, rtol=1e-12, atol=1e-20)
    assert ik.rotation_log is rotation_log  # the IK's error screw uses the one log
    e, _, err_rad = ik.pose_error(np.eye(4), np.diag([1.0, -1.0, -1.0, 1.0]))  # a half turn
    assert np.isclose(err_rad, np.pi) and np.allclose(np.abs(e[3:]), [np.pi, 0, 0])


def test_true_plane_needs_the_views_plane_desired_plane_does_not():
    fs, ref = _desired("liu", TRUE_PLANE)
    assert fs.plane_name == "true" and "plane" in fs.needs
    view = exact_moments(camera_from_target(T_DESIRED), TARGET)
    with pytest.raises(InputError, match="true plane"):
        fs.measure(View(view.moments), ref)
    s, _ = fs.measure(View(view.moments, view.plane), ref)
    assert np.allclose(s, ref.s)
    # away from the desired pose the plane changes L, not s
    T = camera_from_target(pose_from_thesis(*(DESIRED_MM_DEG + [10, 0, 30, 8, -6, 0])))
    v2 = exact_moments(T, TARGET)
    s_t, L_t = fs.measure(View(v2.moments, v2.plane), ref)
    s_d, L_d = fs.with_plane(DESIRED_PLANE).measure(View(v2.moments), ref)
    np.testing.assert_array_equal(s_t, s_d)
    assert not np.allclose(L_t, L_d)


# --- convergence on the exact path, free camera at 30 Hz ------------------------------------
def _servo(name, offset_mm_deg, steps, dt=1 / 30):
    fs, ref = _desired(name)
    law = IBVSLaw(fs.gains, fs.interaction, angles=fs.angles, max_linear=0.1, max_angular=0.5)
    T = pose_from_thesis(*(DESIRED_MM_DEG + offset_mm_deg))
    for k in range(steps):
        T_ct = camera_from_target(T)
        view = exact_moments(T_ct, TARGET)
        s, L = fs.measure(View(view.moments, view.plane, project_outline(T_ct, TARGET)), ref)
        T = T @ se3_exp(law(s, ref.s, L, ref.L) * dt)
        e = pose_error_mm_deg(T, T_DESIRED)[0]
        if converged(e, tol_mm=1.0, tol_deg=0.1):
            return k + 1, e
    return steps, e


# measured steps to 1 mm / 0.1 deg from (20, -20, 20 mm, 5, -5, 5 deg): liu 1734 (the lab's
# slow rates, 0.07 1/s on the centroid and area: ln(20) / 0.07 = 43 s = 1280 steps at least),
# tahri 237, chaumette (current L) 256, pbvs ~ 235; the budgets leave about 25 % margin
@pytest.mark.parametrize(
    "name, budget", [("liu", 2200), ("tahri", 320), ("chaumette", 320), ("pbvs", 320)]
)
def test_converges_from_small_offset(name, budget):
    offset = np.array([20.0, -20.0, 20.0, 5.0, -5.0, 5.0])
    steps, e = _servo(name, offset, budget)
    assert steps < budget, (name, e)
    assert converged(e, tol_mm=1.0, tol_deg=0.1)


def test_dnn_plane_estimator_is_close_to_the_true_plane():
    from momentvs.datasets.sampler import PoseSampler
    from momentvs.experiments.methods import dnn_plane

    est = dnn_plane()
    T, _ = PoseSampler().sample(40, np.random.default_rng(5))
    ang, dz, flat = [], [], []
    for Ti in T:
        view = exact_moments(camera_from_target(Ti))
        p, q = est(View(view.moments), None), view.plane
        ang.append(np.degrees(np.arccos(min(1.0, p @ q / np.linalg.norm(p) / np.linalg.norm(q)))))
        dz.append(abs(1.0 / p[2] - 1.0 / q[2]) * 1e3)
        flat.append(np.degrees(np.arccos(min(1.0, q[2] / np.linalg.norm(q)))))
    # measured: 0.29 deg and 0.75 mm median over 500 views
    assert np.median(ang) < 1.0 and np.median(dz) < 3.0
    # the desired-pose plane (parallel to the image) is far worse on the same views
    assert np.median(flat) > 5 * np.median(ang)
