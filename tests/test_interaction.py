"""Interaction matrices of m_ij and mu_ij against finite differences of camera motion (eq. 2.10)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from momentvs import InputError, point_moments, polygon_moments
from momentvs.interaction import (
    interaction_central,
    interaction_central_chain,
    interaction_raw,
)
from momentvs.moments import order_mask

from .shapes import image_of, point_velocity, random_scenes, random_screws, random_star_polygons

H = 1e-6  # central differences: truncation O(H^2), rounding O(eps / H)


def finite_difference(moments_of, P, screw):
    """d/dt of moments_of(P) when the camera moves with ``screw``: points move as eq. 2.10."""
    Pd = point_velocity(P, screw)
    return (moments_of(P + H * Pd) - moments_of(P - H * Pd)) / (2 * H)


def relative_error(analytic, numeric, axes):
    scale = np.maximum(np.abs(analytic).max(axis=axes, keepdims=True), 1e-300)
    return np.abs(analytic - numeric) / scale


@pytest.mark.parametrize("kind", ["m", "mu", "mu_chain"])
def test_region_moment_interaction_matrices_match_finite_differences(kind):
    P, normals = random_scenes(300, v=11, seed=1)
    screw = random_screws(300, seed=2)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=6)
    L = {
        "m": interaction_raw,
        "mu": interaction_central,
        "mu_chain": interaction_central_chain,
    }[kind](M, plane)
    predicted = np.einsum("nijk,nk->nij", L, screw)

    def moments_of(Q):
        Mq = polygon_moments(image_of(Q, normals)[0], order=6)
        return (Mq.m if kind == "m" else Mq.mu)[:, :6, :6]

    numeric = finite_difference(moments_of, P, screw)
    valid = order_mask(5)
    err = relative_error(predicted, numeric, axes=(1, 2))[:, valid]
    assert err.max() < 1e-4, f"worst relative error {err.max():.2e}"
    assert np.median(err) < 1e-8


def test_point_set_interaction_matrices_match_finite_differences():
    P, normals = random_scenes(200, v=9, seed=4)
    screw = random_screws(200, seed=5)
    xy, plane = image_of(P, normals)
    M = point_moments(xy, order=5)
    for fn, attr in ((interaction_raw, "m"), (interaction_central, "mu")):
        predicted = np.einsum("nijk,nk->nij", fn(M, plane), screw)
        numeric = finite_difference(
            lambda Q, a=attr: getattr(point_moments(image_of(Q, normals)[0], 5), a)[:, :5, :5],
            P,
            screw,
        )
        err = relative_error(predicted, numeric, axes=(1, 2))[:, order_mask(4)]
        assert err.max() < 1e-4, f"{attr}: worst relative error {err.max():.2e}"


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    vertices=st.integers(3, 24),
    tilt=st.floats(0.0, 1.0),
)
def test_property_any_polygon_any_pose(seed, vertices, tilt):
    P, normals = random_scenes(1, v=vertices, seed=seed, tilt=tilt)
    screw = random_screws(1, seed=seed + 7)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    predicted = np.einsum("nijk,nk->nij", interaction_central(M, plane), screw)
    numeric = finite_difference(
        lambda Q: polygon_moments(image_of(Q, normals)[0], 5).mu[:, :5, :5], P, screw
    )
    err = relative_error(predicted, numeric, axes=(1, 2))[:, order_mask(4)]
    assert err.max() < 1e-4


def test_eq_2_35_equals_the_chain_rule_for_regions():
    P, normals = random_scenes(50, v=8, seed=9, tilt=1.0)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy, order=5)
    a, b = interaction_central(M, plane), interaction_central_chain(M, plane)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(a).max())


def test_parallel_plane_centroid_and_area_forms_eq_2_37():
    P, normals = random_scenes(20, v=9, seed=11, tilt=0.0)  # tilt 0: plane parallel to image
    xy, plane = image_of(P, normals)
    assert np.allclose(plane[:, :2], 0, atol=1e-12)
    M = polygon_moments(xy, order=3)
    L = interaction_raw(M, plane)
    C = plane[:, 2]
    a, xg, yg = M.m00, M.xg, M.yg
    n20, n11, n02 = (M.mu[:, i, j] / a for i, j in ((2, 0), (1, 1), (0, 2)))
    L_a = np.stack([0 * a, 0 * a, 2 * a * C, 3 * a * yg, -3 * a * xg, 0 * a], -1)
    np.testing.assert_allclose(L[:, 0, 0], L_a, atol=1e-12 * np.abs(L_a).max())
    L_xg = (L[:, 1, 0] - xg[:, None] * L[:, 0, 0]) / a[:, None]
    eps1, eps2 = xg * yg + 4 * n11, xg**2 + 4 * n20
    expected = np.stack([-C, 0 * C, C * xg, eps1, -(1 + eps2), yg], -1)
    np.testing.assert_allclose(L_xg, expected, rtol=1e-9, atol=1e-12)
    L_yg = (L[:, 0, 1] - yg[:, None] * L[:, 0, 0]) / a[:, None]
    eps3 = yg**2 + 4 * n02
    expected = np.stack([0 * C, -C, C * yg, 1 + eps3, -eps1, -xg], -1)
    np.testing.assert_allclose(L_yg, expected, rtol=1e-9, atol=1e-12)


def test_batch_and_plane_broadcasting_and_errors():
    P, normals = random_scenes(4, v=7, seed=3)
    xy, plane = image_of(P, normals)
    M = polygon_moments(xy.reshape(2, 2, 7, 2), order=4)
    L = interaction_central(M, plane.reshape(2, 2, 3))
    assert L.shape == (2, 2, 4, 4, 6)
    single = interaction_central(polygon_moments(xy[3], order=4), plane[3])
    np.testing.assert_allclose(L[1, 1], single, rtol=1e-12, atol=1e-20)
    shared = interaction_raw(M, (0.0, 0.0, 2.0))
    assert shared.shape == (2, 2, 4, 4, 6)
    with pytest.raises(InputError, match=r"\(A, B, C\)"):
        interaction_raw(M, (1.0, 2.0))
    with pytest.raises(InputError, match="does not match"):
        interaction_raw(M, np.ones((3, 3)))
    with pytest.raises(InputError, match="NaN"):
        interaction_raw(M, (np.nan, 0, 1))


@pytest.mark.parametrize("order", [2, 4, 5])
def test_compiled_single_view_interaction_equals_numpy(order):
    from momentvs.interaction import central_interaction_t, raw_interaction_t
    from momentvs.interaction_kernel import compute

    rng = np.random.default_rng(order)
    for poly in random_star_polygons(5, 11, seed=order):
        mo = polygon_moments(0.2 * poly + rng.normal(0, 0.1, 2), order=order)
        plane = rng.normal(0, 1, 3) + (0, 0, 3)
        raw, mu = compute(mo.m, mo.mu, plane, order)
        assert np.allclose(raw, raw_interaction_t(mo, plane), rtol=1e-12, atol=1e-300)
        assert np.allclose(mu, central_interaction_t(mo, plane), rtol=1e-12, atol=1e-300)
