"""Moments from polygons, masks and point sets: closed forms, cross-checks, failure modes."""

from math import pi

import cv2
import numpy as np
import pytest

from momentvs import InputError, Intrinsics, mask_moments, point_moments, polygon_moments
from momentvs.moments import moments_from_raw, order_mask, translate_moments

from .shapes import random_star_polygons, rasterize


def rectangle(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def test_rectangle_raw_and_central_closed_form():
    x0, y0, x1, y1 = -0.03, 0.01, 0.07, 0.05
    M = polygon_moments(rectangle(x0, y0, x1, y1), order=5)
    w, h = x1 - x0, y1 - y0
    for p in range(6):
        for q in range(6 - p):
            raw = (
                (x1 ** (p + 1) - x0 ** (p + 1))
                / (p + 1)
                * (y1 ** (q + 1) - y0 ** (q + 1))
                / (q + 1)
            )
            assert M.m[p, q] == pytest.approx(raw, rel=1e-12, abs=1e-22)
            even = p % 2 == 0 and q % 2 == 0
            central = (
                w ** (p + 1) * h ** (q + 1) / ((p + 1) * (q + 1) * 2 ** (p + q)) if even else 0
            )
            assert M.mu[p, q] == pytest.approx(central, rel=1e-10, abs=1e-22)
    assert np.all(M.m[~order_mask(5)] == 0)


def test_triangle_closed_form():
    v = np.array([[0.1, -0.02], [0.04, 0.09], [-0.05, 0.01]])
    M = polygon_moments(v, order=3)
    e1, e2 = v[1] - v[0], v[2] - v[0]
    area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    g = v.mean(axis=0)
    assert M.m00 == pytest.approx(area, rel=1e-13)
    assert (M.xg, M.yg) == pytest.approx(tuple(g), rel=1e-13)
    # second moments about the centroid: (area / 12) sum_i (v_i - g)(v_i - g)^T
    d = v - g
    assert M.mu[2, 0] == pytest.approx(area / 12 * np.sum(d[:, 0] ** 2), rel=1e-12)
    assert M.mu[1, 1] == pytest.approx(area / 12 * np.sum(d[:, 0] * d[:, 1]), rel=1e-12)
    assert M.mu[0, 2] == pytest.approx(area / 12 * np.sum(d[:, 1] ** 2), rel=1e-12)
    # third moments about the centroid: (area / 30) sum_i d_i^3 for a triangle
    assert M.mu[3, 0] == pytest.approx(area / 30 * np.sum(d[:, 0] ** 3), rel=1e-10)


def test_disc_limit_of_regular_polygon():
    r, n = 0.08, 20000
    t = np.linspace(0, 2 * pi, n, endpoint=False)
    M = polygon_moments(np.stack([r * np.cos(t), r * np.sin(t)], -1) + [0.2, -0.1], order=6)
    exact_area = 0.5 * n * r**2 * np.sin(2 * pi / n)  # the polygon's own area, exactly
    assert M.m00 == pytest.approx(exact_area, rel=1e-12)
    assert M.m00 == pytest.approx(pi * r**2, rel=1e-7)
    assert M.mu[2, 0] == pytest.approx(pi * r**4 / 4, rel=1e-7)
    assert M.mu[0, 2] == pytest.approx(pi * r**4 / 4, rel=1e-7)
    assert M.mu[4, 0] == pytest.approx(pi * r**6 / 8, rel=1e-7)
    assert M.mu[2, 2] == pytest.approx(pi * r**6 / 24, rel=1e-7)
    assert abs(M.mu[1, 1]) < 1e-12 * r**4 and abs(M.mu[3, 0]) < 1e-12 * r**5


def test_orientation_and_start_vertex_do_not_matter():
    (poly,) = random_star_polygons(1, 11, seed=3)
    ref = polygon_moments(poly)
    for variant in (poly[::-1], np.roll(poly, 4, axis=0), np.roll(poly[::-1], 2, axis=0)):
        M = polygon_moments(variant)
        np.testing.assert_allclose(M.m, ref.m, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(M.mu, ref.mu, rtol=1e-12, atol=1e-20)


def test_translation_of_vertices_matches_translate_moments():
    (poly,) = random_star_polygons(1, 9, seed=5)
    M = polygon_moments(poly, order=5)
    t = np.array([0.3, -0.2])
    Mt = polygon_moments(poly + t, order=5)
    np.testing.assert_allclose(Mt.mu, M.mu, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(translate_moments(M.m, *t, 5), Mt.m, rtol=1e-10, atol=1e-18)


def test_central_moments_stay_accurate_far_from_the_origin():
    (poly,) = random_star_polygons(1, 12, seed=8, radius=(1e-3, 2e-3))
    near = polygon_moments(poly)
    far = polygon_moments(poly + [5.0, -7.0])
    np.testing.assert_allclose(far.mu[3], near.mu[3], rtol=1e-6)  # mu3j of a 2 mm blob at 8.6 m


def test_batched_shapes_and_ragged_input():
    polys = random_star_polygons(6, 10, seed=1).reshape(2, 3, 10, 2)
    M = polygon_moments(polys, order=4)
    assert M.m.shape == (2, 3, 5, 5) and M.mu.shape == (2, 3, 5, 5)
    single = polygon_moments(polys[1, 2], order=4)
    np.testing.assert_allclose(M.m[1, 2], single.m, rtol=1e-13)
    ragged = [random_star_polygons(1, n, seed=n)[0] for n in (3, 8, 20)]
    R = polygon_moments(ragged, order=4)
    for k, p in enumerate(ragged):
        np.testing.assert_allclose(R.m[k], polygon_moments(p, order=4).m, rtol=1e-12, atol=1e-20)
    assert len(R) == 3 and R[1].m.shape == (5, 5)


def test_degenerate_polygons_are_rejected_with_a_clear_message():
    with pytest.raises(InputError, match="at least 3 vertices"):
        polygon_moments([[0, 0], [1, 0]])
    with pytest.raises(InputError, match="zero area"):
        polygon_moments([[0, 0], [1, 1], [2, 2], [3, 3]])
    with pytest.raises(InputError, match="self-intersecting"):
        polygon_moments([[0, 0], [1, 1], [1, 0], [0, 1]])  # a bow tie
    with pytest.raises(InputError, match="NaN or inf"):
        polygon_moments([[0, 0], [1, np.nan], [0, 1]])
    with pytest.raises(InputError, match=r"shape \(\.\.\., V, 2\)"):
        polygon_moments(np.zeros((4, 3)))
    with pytest.raises(InputError, match="polygon 1: self-intersecting"):
        polygon_moments([rectangle(0, 0, 1, 1), [[0, 0], [1, 1], [1, 0], [0, 1]]])
    with pytest.raises(InputError, match="order"):
        polygon_moments(rectangle(0, 0, 1, 1), order=0)


def test_touching_and_folded_polygons_are_not_simple():
    # a vertex touching another edge
    with pytest.raises(InputError, match="self-intersecting"):
        polygon_moments([[0, 0], [4, 0], [4, 4], [2, 0.0], [0, 4]])
    # an edge folding back on its predecessor (a zero-width spike)
    with pytest.raises(InputError, match="self-intersecting"):
        polygon_moments([[0, 0], [4, 0], [6, 0], [5, 0], [4, 4]])
    # repeated consecutive vertices are harmless
    M = polygon_moments([[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]])
    assert M.m00 == pytest.approx(1.0)


def test_mask_matches_cv2_moments_in_pixel_coordinates():
    (poly,) = random_star_polygons(1, 13, seed=2, radius=(40, 90))
    mask = rasterize(poly + [160, 120], 320, 240)
    pixels = Intrinsics(1.0, 1.0, 0.0, 0.0)  # x = u, y = v
    M = mask_moments(mask, pixels, order=3, pixel="point")
    ref = cv2.moments(mask.astype(np.uint8), binaryImage=True)
    for p in range(4):
        for q in range(4 - p):
            assert M.m[p, q] == pytest.approx(ref[f"m{p}{q}"], rel=1e-9)
            if p + q >= 2:
                assert M.mu[p, q] == pytest.approx(ref[f"mu{p}{q}"], rel=1e-8, abs=1e-6)


def test_area_pixels_add_the_pixel_inertia_to_point_pixels():
    (poly,) = random_star_polygons(1, 10, seed=4, radius=(30, 60))
    mask = rasterize(poly + [100, 80], 200, 160)
    intr = Intrinsics(600.0, 610.0, 97.0, 83.0)
    pt = mask_moments(mask, intr, pixel="point")
    ar = mask_moments(mask, intr, pixel="area")
    assert ar.m00 == pytest.approx(pt.m00, rel=1e-13)
    assert (ar.xg, ar.yg) == pytest.approx((pt.xg, pt.yg), rel=1e-12)
    assert ar.mu[2, 0] == pytest.approx(pt.mu[2, 0] + pt.m00 / (12 * intr.fx**2), rel=1e-12)
    assert ar.mu[0, 2] == pytest.approx(pt.mu[0, 2] + pt.m00 / (12 * intr.fy**2), rel=1e-12)


def test_mask_agrees_with_polygon_within_rasterization_error():
    """A 640x480 D415 view of a ~150 px polygon rasterized at pixel centres (no anti-aliasing).

    Over 30 shapes we measured m00 within 0.07 % (median 0.014 %) and the centroid within
    0.08 px (median 0.015 px); the test allows 0.1 % and 0.1 px.
    """
    intr = Intrinsics(612.4, 610.6, 314.3, 237.8, 640, 480)
    for seed in range(30):
        (poly_px,) = random_star_polygons(1, 12, seed=seed, radius=(50, 90))
        poly_px = poly_px + [330, 250]
        mask = rasterize(poly_px, 640, 480)
        Mm = mask_moments(mask, intr)
        Mp = polygon_moments(intr.to_normalized(poly_px))
        assert Mm.m00 == pytest.approx(Mp.m00, rel=1e-3)
        assert abs(Mm.xg - Mp.xg) * intr.fx < 0.1 and abs(Mm.yg - Mp.yg) * intr.fy < 0.1
        np.testing.assert_allclose(Mm.mu[2], Mp.mu[2], rtol=1e-2, atol=1e-3 * abs(Mp.mu[2]).max())


def test_mask_variants_and_errors():
    intr = Intrinsics(500.0, 500.0, 50.0, 40.0)
    mask = np.zeros((80, 100), bool)
    mask[10:30, 20:60] = True
    ref = mask_moments(mask, intr)
    for variant in (mask.astype(np.uint8) * 255, mask.astype(float), mask.astype(np.int32)):
        np.testing.assert_allclose(mask_moments(variant, intr).m, ref.m, rtol=1e-14)
    both = mask_moments(np.stack([mask, mask[::-1]]), intr)
    assert both.m.shape == (2, 6, 6)
    np.testing.assert_allclose(both.m[0], ref.m)
    # exact rectangle of pixel squares: u in [19.5, 59.5], v in [9.5, 29.5]
    x0, x1 = (19.5 - 50) / 500, (59.5 - 50) / 500
    y0, y1 = (9.5 - 40) / 500, (29.5 - 40) / 500
    assert ref.m00 == pytest.approx((x1 - x0) * (y1 - y0), rel=1e-12)
    assert ref.m[2, 1] == pytest.approx((x1**3 - x0**3) / 3 * (y1**2 - y0**2) / 2, rel=1e-10)
    with pytest.raises(InputError, match="empty mask"):
        mask_moments(np.zeros((10, 10), bool), intr)
    with pytest.raises(InputError, match="2-D"):
        mask_moments(np.zeros(10, bool), intr)
    with pytest.raises(InputError, match="NaN"):
        mask_moments(np.full((4, 4), np.nan), intr)
    with pytest.raises(InputError, match="intrinsics"):
        mask_moments(mask, None)
    with pytest.raises(InputError, match="positive"):
        Intrinsics(0.0, 1.0, 0.0, 0.0)


def test_point_moments_are_plain_sums():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(4, 7, 2)) * 0.1 + 0.3
    M = point_moments(pts, order=4)
    assert M.discrete and M.m.shape == (4, 5, 5)
    x, y = pts[..., 0], pts[..., 1]
    assert M.m[2, 3, 1] == pytest.approx(np.sum(x[2] ** 3 * y[2]), rel=1e-12)
    xg, yg = x.mean(-1), y.mean(-1)
    mu22 = np.sum((x - xg[:, None]) ** 2 * (y - yg[:, None]) ** 2, axis=-1)
    np.testing.assert_allclose(M.mu[..., 2, 2], mu22, rtol=1e-12)
    assert np.all(M.m00 == 7)
    with pytest.raises(InputError, match="empty point set"):
        point_moments(np.zeros((0, 2)))
    with pytest.raises(InputError, match="NaN"):
        point_moments([[0.0, np.inf]])


def test_moments_from_raw_round_trip():
    (poly,) = random_star_polygons(1, 9, seed=9)
    M = polygon_moments(poly, order=4)
    R = moments_from_raw(M.m)
    np.testing.assert_allclose(R.mu, M.mu, rtol=1e-8, atol=1e-16)
    with pytest.raises(InputError, match="m00"):
        moments_from_raw(np.zeros((3, 3)))


def test_as_dict_names():
    M = polygon_moments(rectangle(0, 0, 2, 1), order=2)
    d = M.as_dict()
    assert d["m00"] == pytest.approx(2.0) and d["m10"] == pytest.approx(2.0)
    assert d["mu20"] == pytest.approx(2.0**3 / 12) and d["n20"] == pytest.approx(4 / 12)
    assert set(d) >= {"m00", "m10", "m01", "m20", "m11", "m02", "mu11"}


def brute_force_simple(poly):
    """Reference: no two non-adjacent edges share a point, adjacent ones do not fold back."""
    from momentvs.moments import _segments_cross

    v = len(poly)
    edges = [(poly[k], poly[(k + 1) % v]) for k in range(v)]
    for i in range(v):
        for j in range(i + 1, v):
            (a, b), (c, d) = edges[i], edges[j]
            if j == i + 1 or (i == 0 and j == v - 1):
                u, w = b - a, d - c
                if u[0] * w[1] - u[1] * w[0] == 0 and np.dot(u, w) < 0:
                    return False
                continue
            if _segments_cross(a, b, c, d):
                return False
    return True


@pytest.mark.parametrize("dense_max", [48, 2])  # the sign-test path and the sweep path
def test_simplicity_check_agrees_with_brute_force(monkeypatch, dense_max):
    import momentvs.moments as moments

    monkeypatch.setattr(moments, "_DENSE_PAIRS_MAX_V", dense_max)
    rng = np.random.default_rng(7)
    polys = [rng.integers(0, 6, (rng.integers(4, 9), 2)).astype(float) for _ in range(300)]
    polys += [random_star_polygons(1, 12, seed=s)[0] for s in range(20)]
    u_shape = np.array([[0, 0], [3, 0], [3, 2], [2, 2], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    polys += [u_shape, u_shape[::-1]]
    checked = 0
    for poly in polys:
        if np.any(np.all(poly == np.roll(poly, -1, axis=0), axis=1)):
            continue  # repeated consecutive vertices: the reference does not compact them
        defects = moments._simple_polygon_defects(poly[None], np.array([len(poly)]))
        assert (defects[0] < 0) == brute_force_simple(poly), poly.tolist()
        checked += 1
    assert checked > 200
    assert moments._simple_polygon_defects(u_shape[None], np.array([8]))[0] == -1


def test_few_polygon_quadrature_path_equals_the_batched_recursion(monkeypatch):
    import momentvs.moments as moments

    polys = random_star_polygons(5, 17, seed=12, radius=(0.01, 0.2)) + [0.3, -0.1]
    few = polygon_moments(polys, order=6)
    monkeypatch.setattr(moments, "_FEW", 0)
    many = polygon_moments(polys, order=6)
    np.testing.assert_allclose(few.m, many.m, rtol=1e-12, atol=1e-22)
    np.testing.assert_allclose(few.mu, many.mu, rtol=1e-11, atol=1e-24)


def test_coverage_moments_of_a_binary_mask_equal_mask_moments():
    from momentvs.moments import coverage_moments

    K = Intrinsics(600.0, 610.0, 40.3, 31.7)
    rng = np.random.default_rng(2)
    mask = np.zeros((60, 80), np.uint8)
    mask[10:50, 15:70] = 1
    mask[rng.random(mask.shape) < 0.1] = 0
    for pixel in ("area", "point"):
        a = coverage_moments(mask.astype(float), K, pixel=pixel)
        b = mask_moments(mask, K, pixel=pixel)
        assert np.allclose(a.m, b.m, rtol=1e-10, atol=1e-18)
        assert np.allclose(a.mu, b.mu, rtol=1e-9, atol=1e-20)


def test_coverage_moments_of_an_antialiased_polygon_beat_its_binary_mask():
    from momentvs.moments import coverage_moments
    from momentvs.sim.coverage import coverage

    K = Intrinsics(600.0, 600.0, 80.0, 60.0)
    uv = np.array([[20.3, 15.1], [130.7, 22.4], [118.2, 101.9], [62.5, 70.3], [31.9, 95.6]])
    cov = coverage(uv, (0, 0, 160, 120))
    exact = polygon_moments((uv - [K.cx, K.cy]) / K.fx, order=4)
    soft = coverage_moments(cov, K, order=4)
    hard = mask_moments(cov >= 0.5, K, order=4)
    for name in ("m00", "xg", "yg"):
        e_soft = abs(getattr(soft, name) - getattr(exact, name))
        e_hard = abs(getattr(hard, name) - getattr(exact, name))
        assert e_soft < 0.05 * e_hard, (name, e_soft, e_hard)
    for i, j in ((2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)):
        n = i + j
        scale = max(abs(exact.mu[p, n - p]) for p in range(n + 1))  # the order's magnitude
        e_soft = abs(soft.mu[i, j] - exact.mu[i, j]) / scale
        e_hard = abs(hard.mu[i, j] - exact.mu[i, j]) / scale
        # partly covered pixels spread their share over the whole pixel: a bias ~ 1e-4 of the
        # order's magnitude here, where a binary mask errs by up to a few 1e-4 either way
        assert e_soft < 5e-4, (i, j, e_soft, e_hard)


def test_coverage_moments_reject_bad_weights():
    from momentvs.moments import coverage_moments

    K = Intrinsics(600.0, 600.0, 5.0, 5.0)
    for bad, msg in ((np.zeros((4, 4)), "empty"), (-np.ones((4, 4)), ">= 0"),
                     (np.full((4, 4), np.nan), "NaN"), (np.ones(4), "2-D")):  # fmt: skip
        with pytest.raises(InputError, match=msg):
            coverage_moments(bad, K)
