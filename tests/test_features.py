"""Moment features: interaction matrices vs finite differences, parallel forms, invariances."""

import cv2
import numpy as np
import pytest

from momentvs import FEATURE_NAMES, InputError, compute_features, polygon_moments
from momentvs.features import stack, wrap_angle

from .shapes import image_of, point_velocity, random_scenes, random_screws, random_star_polygons

H = 1e-6


def features_of(P, normals, names=FEATURE_NAMES, **kw):
    xy, plane = image_of(P, normals)
    return compute_features(polygon_moments(xy, order=5), plane, names, **kw)


def test_every_feature_matrix_matches_finite_differences_on_tilted_planes():
    n = 400
    P, normals = random_scenes(n, v=12, seed=21, tilt=0.7)
    screw = random_screws(n, seed=22)
    Pd = point_velocity(P, screw)
    F = features_of(P, normals, a_star=2e-3, z_star=0.4)
    Fp = features_of(P + H * Pd, normals, a_star=2e-3, z_star=0.4)
    Fm = features_of(P - H * Pd, normals, a_star=2e-3, z_star=0.4)
    for name in FEATURE_NAMES:
        delta = Fp[name].value - Fm[name].value
        if name == "alpha":
            delta = wrap_angle(delta)
        numeric = delta / (2 * H)
        predicted = np.einsum("nk,nk->n", F[name].L, screw)
        scale = np.linalg.norm(F[name].L, axis=-1) * np.linalg.norm(screw, axis=-1)
        err = np.abs(predicted - numeric) / scale
        assert np.all(np.isfinite(err)), name
        assert err.max() < 1e-4, f"{name}: worst relative error {err.max():.2e}"


def parallel_scene(n=30, seed=31):
    P, normals = random_scenes(n, v=10, seed=seed, tilt=0.0)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    return M, plane


def test_normalized_features_reduce_to_eq_2_38_when_parallel():
    M, plane = parallel_scene()
    Z = 1.0 / plane[:, 2]
    # an = Z* sqrt(a*/a) equals Z when a* Z*^2 = a Z^2, the premise of eq. 2.38
    for k in range(len(Z)):
        a_star = M.m00[k] * Z[k] ** 2
        F = compute_features(M[k], plane[k], ("an", "xn", "yn"), a_star=a_star, z_star=1.0)
        an, xg, yg = F["an"].value, M[k].xg, M[k].yg
        assert an == pytest.approx(Z[k], rel=1e-12)
        n20, n11, n02 = (M[k].nu[i, j] for i, j in ((2, 0), (1, 1), (0, 2)))
        e11 = 4 * n11 - xg * yg / 2
        e12, e21 = 4 * n20 - xg**2 / 2, 4 * n02 - yg**2 / 2
        np.testing.assert_allclose(
            F["xn"].L, [-1, 0, 0, an * e11, -an * (1 + e12), an * yg], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(
            F["yn"].L, [0, -1, 0, an * (1 + e21), -an * e11, -an * xg], rtol=1e-9, atol=1e-12
        )
        np.testing.assert_allclose(
            F["an"].L, [0, 0, -1, -an * 1.5 * yg, an * 1.5 * xg, 0], rtol=1e-9, atol=1e-12
        )


def test_alpha_reduces_to_eqs_2_41_2_42_when_parallel():
    M, plane = parallel_scene()
    L = compute_features(M, plane, ("alpha",))["alpha"].L
    mu = lambda i, j: M.mu[:, i, j]  # noqa: E731
    xg, yg = M.xg, M.yg
    delta = (mu(2, 0) - mu(0, 2)) ** 2 + 4 * mu(1, 1) ** 2
    a = mu(1, 1) * (mu(2, 0) + mu(0, 2)) / delta
    b = (2 * mu(1, 1) ** 2 + mu(0, 2) * (mu(0, 2) - mu(2, 0))) / delta
    c = (2 * mu(1, 1) ** 2 + mu(2, 0) * (mu(2, 0) - mu(0, 2))) / delta
    d = 5 * (mu(1, 2) * (mu(2, 0) - mu(0, 2)) + mu(1, 1) * (mu(0, 3) - mu(2, 1))) / delta
    e = 5 * (mu(2, 1) * (mu(0, 2) - mu(2, 0)) + mu(1, 1) * (mu(3, 0) - mu(1, 2))) / delta
    zero = np.zeros_like(a)
    expected = np.stack([zero, zero, zero, -b * xg + a * yg + d, a * xg - c * yg + e, zero - 1], -1)
    np.testing.assert_allclose(L, expected, rtol=1e-8, atol=1e-10)


INVARIANT_TO_TRANSLATION_ROTATION_SCALE = (
    [f"hu{k}" for k in range(1, 8)] + ["px", "py"] + [f"c{k}" for k in range(1, 5)]
)


def test_parallel_forms_of_invariants_eq_2_46_and_2_49():
    M, plane = parallel_scene()
    F = compute_features(M, plane)
    for name in INVARIANT_TO_TRANSLATION_ROTATION_SCALE:
        L = F[name].L
        scale = np.abs(L).max(axis=-1, keepdims=True)
        assert np.all(np.abs(L[:, [0, 1, 2, 5]]) <= 1e-9 * scale), name  # [0 0 0 lwx lwy 0]
    for name in ("sx_c", "sy_c", "sx_liu", "sy_liu"):  # eq. 2.49: [0 0 0 lwx lwy lwz]
        L = F[name].L
        scale = np.abs(L).max(axis=-1, keepdims=True)
        assert np.all(np.abs(L[:, :3]) <= 1e-9 * scale), name
        assert np.all(np.abs(L[:, 5]) > 1e-6 * scale[:, 0]), name  # not rotation invariant
    for name in ("I1", "I2", "I3"):  # invariant to translation and rotation, not to scale
        L = F[name].L
        scale = np.abs(L).max(axis=-1, keepdims=True)
        assert np.all(np.abs(L[:, [0, 1, 5]]) <= 1e-9 * scale), name
        assert np.all(np.abs(L[:, 2]) > 1e-3 * scale[:, 0]), name


def transformed(poly, angle=0.0, scale=1.0, shift=(0.0, 0.0)):
    c, s = np.cos(angle), np.sin(angle)
    return scale * poly @ np.array([[c, s], [-s, c]]) + np.asarray(shift)


def test_invariants_are_constant_under_the_motions_they_are_invariant_to():
    polys = random_star_polygons(10, 13, seed=41, radius=(0.02, 0.06))
    base = compute_features(polygon_moments(polys))
    rtr = compute_features(polygon_moments(transformed(polys, 0.9, 1.7, (0.1, -0.2))))
    tr = compute_features(polygon_moments(transformed(polys, 0.0, 1.0, (0.3, 0.1))))
    rot = compute_features(polygon_moments(transformed(polys, -2.2)))
    for name in INVARIANT_TO_TRANSLATION_ROTATION_SCALE + ["sx_liu", "sy_liu"]:
        if name in ("sx_liu", "sy_liu"):
            continue  # Liu's features are invariant to scale and translation, not to rotation
        np.testing.assert_allclose(rtr[name].value, base[name].value, rtol=1e-9, err_msg=name)
    for name in ("I1", "I2", "I3"):
        np.testing.assert_allclose(rot[name].value, base[name].value, rtol=1e-9, err_msg=name)
    for name in ("sx_liu", "sy_liu", "sx_c", "sy_c", "alpha", "I1", "I2", "I3"):
        np.testing.assert_allclose(tr[name].value, base[name].value, rtol=1e-9, err_msg=name)
    scaled = compute_features(polygon_moments(transformed(polys, 0.0, 2.3)))
    for name in ("sx_liu", "sy_liu", "sx_c", "sy_c", "sx_liu_large", "sy_liu_large"):
        np.testing.assert_allclose(scaled[name].value, base[name].value, rtol=1e-9, err_msg=name)


def test_alpha_follows_the_image_rotation_through_a_full_turn():
    (poly,) = random_star_polygons(1, 14, seed=51, radius=(0.02, 0.06))
    alpha0 = compute_features(polygon_moments(poly), names=["alpha"])["alpha"].value
    angles = np.linspace(-np.pi, np.pi, 73)
    polys = np.stack([transformed(poly, a) for a in angles])
    alpha = compute_features(polygon_moments(polys), names=["alpha"])["alpha"].value
    # rotating the points by +a rotates the principal axis by +a: unique modulo 2 pi
    np.testing.assert_allclose(wrap_angle(alpha - alpha0 - angles), 0, atol=1e-9)
    assert np.all((alpha > -np.pi) & (alpha <= np.pi))


def test_alpha_reference_picks_the_nearest_branch():
    (poly,) = random_star_polygons(1, 9, seed=52)
    M = polygon_moments(poly)
    free = compute_features(M, names=["alpha"])["alpha"].value
    near = compute_features(M, names=["alpha"], alpha_ref=free + np.pi - 0.3)["alpha"].value
    assert wrap_angle(near - free - np.pi) == pytest.approx(0, abs=1e-12)
    same = compute_features(M, names=["alpha"], alpha_ref=free + 0.3)["alpha"].value
    assert same == pytest.approx(free)


def test_hu_invariants_agree_with_opencv():
    polys = random_star_polygons(5, 15, seed=61, radius=(40, 120))
    for poly in polys:
        ours = compute_features(polygon_moments(poly), names=[f"hu{k}" for k in range(1, 8)])
        ref = cv2.HuMoments(cv2.moments(poly.astype(np.float32))).ravel()
        for k in range(7):
            assert ours[f"hu{k + 1}"].value == pytest.approx(ref[k], rel=2e-4, abs=1e-12)


def thesis_printed_I5(mu):
    """Eq. 5.4's I5 as printed (with 6 mu30 mu21^3): kept to show why we depart from it."""
    u30, u21, u12, u03 = mu[..., 3, 0], mu[..., 2, 1], mu[..., 1, 2], mu[..., 0, 3]
    return (
        -(u30**2) * u03**2
        + 6 * u30 * u21**3
        - 4 * u30 * u12**3
        - 4 * u21**3 * u03
        + 3 * u21**2 * u12**2
    )


def test_printed_eq_5_4_I5_is_not_rotation_invariant_but_ours_is():
    (poly,) = random_star_polygons(1, 11, seed=71)
    a, b = polygon_moments(poly), polygon_moments(transformed(poly, 0.7))
    printed = thesis_printed_I5(a.mu), thesis_printed_I5(b.mu)
    assert abs(printed[0] - printed[1]) > 1e-3 * abs(printed[0])
    fa, fb = compute_features(a, names=["c3", "c4"]), compute_features(b, names=["c3", "c4"])
    assert fa["c3"].value == pytest.approx(fb["c3"].value, rel=1e-9)
    assert fa["c4"].value == pytest.approx(fb["c4"].value, rel=1e-9)


def test_liu_features_vanish_for_a_centrally_symmetric_shape():
    (poly,) = random_star_polygons(1, 6, seed=81)
    symmetric = np.concatenate([poly, -poly])  # a centrally symmetric 12-gon (star-shaped)
    order = np.argsort(np.arctan2(symmetric[:, 1], symmetric[:, 0]))
    F = compute_features(polygon_moments(symmetric[order]), names=["sx_liu", "sy_liu", "px"])
    assert F["sx_liu"].value == pytest.approx(0.1, abs=1e-12)
    assert F["sy_liu"].value == pytest.approx(0.0, abs=1e-12)


def test_stack_and_batch_shapes():
    P, normals = random_scenes(6, v=8, seed=91)
    F = features_of(P, normals)
    s, L = stack(F, ["xg", "yg", "a", "sx_liu", "sy_liu", "alpha"])
    assert s.shape == (6, 6) and L.shape == (6, 6, 6)
    assert np.all(np.isfinite(L))


def test_feature_errors():
    M = polygon_moments(random_star_polygons(1, 8, seed=1)[0], order=3)
    with pytest.raises(InputError, match="order >= 4"):
        compute_features(M)
    assert set(compute_features(M, names=["xg", "a", "I3", "px"])) == {"xg", "a", "I3", "px"}
    M5 = polygon_moments(random_star_polygons(1, 8, seed=1)[0])
    with pytest.raises(InputError, match="unknown feature 'bogus'"):
        compute_features(M5, names=["bogus"])
    with pytest.raises(InputError, match="positive"):
        compute_features(M5, a_star=-1)


def test_long_batches_are_computed_in_blocks_with_identical_results(monkeypatch):
    import momentvs.features as features

    P, normals = random_scenes(50, v=8, seed=92)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy)
    whole = compute_features(M, plane, alpha_ref=np.zeros(50))
    monkeypatch.setattr(features, "_CHUNK", 7)
    blocks = compute_features(M, plane, alpha_ref=np.zeros(50))
    for name in FEATURE_NAMES:
        np.testing.assert_array_equal(blocks[name].value, whole[name].value)
        np.testing.assert_array_equal(blocks[name].L, whole[name].L)
