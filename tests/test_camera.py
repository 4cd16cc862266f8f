"""Pinhole camera: projection against OpenCV, conversions, presets, planes, visibility."""

import cv2
import numpy as np
import pytest

from momentvs import CAMERA_PRESETS, InputError, Intrinsics, camera_preset
from momentvs.camera import (
    parse_intrinsics,
    plane_coefficients,
    project,
    project_to_pixels,
    visible,
)


def test_projection_matches_opencv_project_points():
    rng = np.random.default_rng(0)
    intr = camera_preset("d415-1280x720")
    pts_obj = rng.uniform(-0.1, 0.1, (50, 3))
    rvec = np.array([0.2, -0.3, 0.1])
    tvec = np.array([0.02, -0.01, 0.5])
    ref, _ = cv2.projectPoints(pts_obj, rvec, tvec, intr.matrix, np.zeros(5))
    R, _ = cv2.Rodrigues(rvec)
    ours = project_to_pixels(pts_obj @ R.T + tvec, intr)
    np.testing.assert_allclose(ours, ref[:, 0, :], atol=1e-9)


def test_pixel_normalized_round_trip_and_presets():
    intr = Intrinsics(600.0, 610.0, 320.5, 240.25, 640, 480)
    uv = np.array([[0.0, 0.0], [639.0, 479.0], [320.5, 240.25]])
    xy = intr.to_normalized(uv)
    np.testing.assert_allclose(xy[2], [0, 0])
    np.testing.assert_allclose(intr.to_pixels(xy), uv)
    assert intr.pixel_area == pytest.approx(1 / (600 * 610))
    assert set(CAMERA_PRESETS) == {"d415-640x480", "d415-1280x720", "d415-1920x1080"}
    assert camera_preset("d415-640x480").fx == pytest.approx(612.4)
    with pytest.raises(InputError, match="known presets"):
        camera_preset("d435")
    assert parse_intrinsics("1, 2, 3, 4") == Intrinsics(1.0, 2.0, 3.0, 4.0)
    with pytest.raises(InputError, match="four numbers"):
        parse_intrinsics("1,2,x,4")


def test_plane_coefficients_give_inverse_depth():
    rng = np.random.default_rng(1)
    normal = np.array([0.2, -0.3, 0.93])
    normal /= np.linalg.norm(normal)
    origin = np.array([0.05, 0.02, 0.4])
    # points on the plane through origin with that normal
    basis = np.linalg.svd(normal[None])[2][1:]
    P = origin + rng.uniform(-0.1, 0.1, (20, 2)) @ basis
    A, B, C = plane_coefficients(normal, origin)
    xy = project(P)
    np.testing.assert_allclose(A * xy[:, 0] + B * xy[:, 1] + C, 1 / P[:, 2], rtol=1e-12)
    with pytest.raises(InputError, match="camera centre"):
        plane_coefficients(normal, np.zeros(3))


def test_visibility():
    intr = camera_preset("d415-640x480")
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.5], [0.0, 0.38, 1.0]])
    assert visible(pts, intr).tolist() == [True, False, False, True]
    assert visible(pts, intr, margin_px=20).tolist() == [True, False, False, False]
    with pytest.raises(InputError, match="image size"):
        visible(pts, Intrinsics(1.0, 1.0, 0.0, 0.0))
    with pytest.raises(InputError, match="behind"):
        project(pts)


def test_resolve_intrinsics_takes_presets_and_instances_and_refuses_others():
    from momentvs.camera import resolve_intrinsics

    K = camera_preset("d415-640x480")
    assert resolve_intrinsics("d415-640x480") == K and resolve_intrinsics(K) is K
    bare = Intrinsics(600.0, 600.0, 320.0, 240.0)
    assert resolve_intrinsics(bare) is bare
    with pytest.raises(InputError, match="width and height"):
        resolve_intrinsics(bare, need_size=True)
    with pytest.raises(InputError, match="Intrinsics instance or a camera preset"):
        resolve_intrinsics((600, 600, 320, 240))
