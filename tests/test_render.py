"""Renderer: exact coverage, exact moments, desired pose, profiles, errors; the render command."""

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from momentvs.camera import camera_preset
from momentvs.cli_render import render_command
from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.moments import mask_moments, polygon_moments
from momentvs.sim import load_target
from momentvs.sim.render import (
    DEFAULT_TARGET_POSE,
    Renderer,
    camera_from_target,
    coverage,
    desired_camera_pose,
    exact_moments,
    project_outline,
    render_frame,
)

K = camera_preset("d415-640x480")


def _random_polygon(rng, centre, rmax):
    n = int(rng.integers(3, 30))
    ang = (np.arange(n) + rng.uniform(0, 0.9, n)) * (2 * np.pi / n)
    r = rng.uniform(0.2 * rmax, rmax, n)
    return np.column_stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)])


def test_coverage_is_exact_area_and_local():
    rng = np.random.default_rng(0)
    for _ in range(50):
        poly = _random_polygon(rng, rng.uniform(60, 100, 2), 50)
        box = (0, 0, 200, 200)
        cov = coverage(poly, box)
        assert cov.min() >= 0 and cov.max() <= 1 + 1e-12
        assert np.isclose(cov.sum(), float(polygon_moments(poly).m00), rtol=1e-12)
        # the first moment too: coverage-weighted pixel centres = polygon centroid
        # (exact for the area-weighted integral only up to the in-pixel offsets: < 1e-2 px)
        cx = (cov.sum(axis=0) * np.arange(200)).sum() / cov.sum()
        assert abs(cx - float(polygon_moments(poly).xg)) < 0.02
        # a box cutting through the polygon gives the same pixels
        sub = coverage(poly, (50, 40, 130, 160))
        assert np.allclose(sub, cov[40:160, 50:130], atol=1e-12)


def test_coverage_pixel_aligned_square():
    sq = np.array([[1.5, 1.5], [4.5, 1.5], [4.5, 3.5], [1.5, 3.5]])  # pixels 2..4 x 2..3
    cov = coverage(sq, (0, 0, 7, 6))
    expect = np.zeros((6, 7))
    expect[2:4, 2:5] = 1
    assert np.allclose(cov, expect, atol=1e-12)
    half = coverage(sq + [0.5, 0.0], (0, 0, 7, 6))
    assert np.allclose(half[2:4, 2], 0.5) and np.allclose(half[2:4, 5], 0.5)


def test_desired_pose_centroid_at_principal_point():
    T = camera_from_target(desired_camera_pose())
    view = exact_moments(T, "pin")
    assert abs(float(view.moments.xg)) < 1e-12 and abs(float(view.moments.yg)) < 1e-12
    assert np.allclose(view.plane, [0, 0, 1 / 0.3], atol=1e-9)
    frame = Renderer("pin", K).render(T)
    t = load_target("pin")
    import cv2

    mask = cv2.inRange(frame, t.seg_lower, t.seg_upper)
    m = mask_moments(mask, K)
    assert abs(float(m.m00 / view.moments.m00) - 1) < 0.005
    assert abs(float(m.xg) * K.fx) < 0.05 and abs(float(m.yg) * K.fy) < 0.05


def test_camera_pose_and_transform_agree():
    pose = pose_from_thesis(320, 15, 280, 185, -4, 30)
    r = Renderer("bracket", K)
    a = r.render(camera_pose=pose)
    b = r.render(camera_from_target(pose, DEFAULT_TARGET_POSE))
    assert np.array_equal(a, b)
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8


@pytest.mark.parametrize("name", ["pin", "bracket", "arrow"])
def test_rendered_colours_follow_coverage(name):
    t = load_target(name)
    T = camera_from_target(pose_from_thesis(300, -10, 310, 190, 6, 40))
    frame = Renderer(t, K).render(T)
    uv = K.to_pixels(project_outline(T, t))
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 2
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 3
    cov = coverage(uv, (u0, v0, u1, v1))
    c = np.argmax(np.abs(np.subtract(t.colour, t.plate_colour)))  # most contrasted channel
    expect = t.plate_colour[c] + cov * (t.colour[c] - t.plate_colour[c])
    assert np.abs(frame[v0:v1, u0:u1, c] - expect).max() <= 1.0


def test_exact_moments_match_pixels_at_tilted_poses():
    r = Renderer("pin", K)
    t = load_target("pin")
    import cv2

    for pose in [(320, 10, 300, 184, 4, 30), (295, -15, 300, 176, -5, -120)]:
        T = camera_from_target(pose_from_thesis(*pose))
        view = exact_moments(T, t)
        m = mask_moments(cv2.inRange(r.render(T), t.seg_lower, t.seg_upper), K)
        assert abs(float(m.m00 / view.moments.m00) - 1) < 0.005
        assert abs(float(m.xg - view.moments.xg)) * K.fx < 0.15
        assert abs(float(m.yg - view.moments.yg)) * K.fy < 0.15
        # the plane passes through the target's origin: 1/Z at its image equals 1/Z there
        x, y = T[0, 3] / T[2, 3], T[1, 3] / T[2, 3]
        A, B, C = view.plane
        assert np.isclose(A * x + B * y + C, 1 / T[2, 3])


def test_behind_camera_is_a_clear_error():
    T = camera_from_target(pose_from_thesis(307.5, 0, 300, 0, 0, 0))  # looking up, away
    with pytest.raises(InputError, match="behind the camera"):
        exact_moments(T, "pin")
    with pytest.raises(InputError, match="behind the camera"):
        Renderer("pin", K).render(T)


def test_bad_inputs():
    r = Renderer("pin", K)
    with pytest.raises(InputError):
        r.render(np.eye(3))
    with pytest.raises(InputError, match="rotation"):
        r.render(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(InputError, match="profile"):
        Renderer("pin", K, profile="foggy")
    with pytest.raises(InputError, match="give T_cam_target or camera_pose"):
        r.render()


def test_out_of_view_gives_no_target():
    frame = Renderer("pin", K).render(camera_pose=pose_from_thesis(307.5, 400, 300, 180, 0, 0))
    t = load_target("pin")
    lo, hi = np.array(t.seg_lower), np.array(t.seg_upper)
    assert not np.any(np.all((frame >= lo) & (frame <= hi), axis=2))


def test_realistic_is_deterministic_and_differs_from_clean():
    T = camera_from_target(desired_camera_pose())
    a = Renderer("pin", K, "realistic", seed=7)
    b = Renderer("pin", K, "realistic", seed=7)
    fa = [a.render(T) for _ in range(3)]
    fb = [b.render(T) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb, strict=True))
    assert not np.array_equal(fa[0], fa[1])  # fresh noise every frame
    clean = render_frame(T, "pin", K)
    assert np.abs(fa[0].astype(int) - clean).mean() > 1.0
    assert not np.array_equal(Renderer("pin", K, "realistic", seed=8).render(T), fa[0])


def test_render_command(tmp_path):
    app = typer.Typer()
    app.command("render")(render_command)

    @app.callback()
    def _root():
        pass

    runner = CliRunner()
    out = tmp_path / "frame.png"
    res = runner.invoke(app, ["render", "--pose", "307.5,0,300,180,0,0", "-o", str(out)])
    assert res.exit_code == 0, res.output
    import cv2

    img = cv2.imread(str(out))
    assert img.shape == (480, 640, 3)
    args = ["render", "--pose", "307.5,0,300,180,0,0", "--profile", "realistic", "--seed", "1"]
    res = runner.invoke(
        app, args + ["--target", "arrow", "--camera", "d415-1280x720", "-o", str(out)]
    )
    assert res.exit_code == 0 and cv2.imread(str(out)).shape == (720, 1280, 3)
    for bad in (
        ["--pose", "1,2,3", "-o", str(out)],
        ["--pose", "307.5,0,300,0,0,0", "-o", str(out)],
        ["--pose", "307.5,0,300,180,0,0", "--camera", "nope", "-o", str(out)],
        ["--pose", "307.5,0,300,180,0,0", "--target", "nope", "-o", str(out)],
        ["--pose", "307.5,0,300,180,0,0", "-o", str(tmp_path / "x.txt")],
    ):
        res = runner.invoke(app, ["render", *bad])
        assert res.exit_code == 2, bad
        assert res.output.count("\n") == 1 and res.output.startswith("error: ")
        assert "Traceback" not in res.output


def test_fast_pieces_equal_the_reference_pieces():
    """The renderer's unclipped path (_pieces_inside) gives the coverage of the general one."""
    import cv2

    from momentvs.sim.render import _coverage_sums, _pieces, _pieces_inside

    rng = np.random.default_rng(3)
    for i in range(60):
        poly = _random_polygon(rng, rng.uniform(60, 100, 2), 50)
        if i % 3 == 1:
            poly = np.round(poly * 2) / 2  # vertices on grid lines and pixel centres
        elif i % 3 == 2:
            poly = np.round(poly)
        box = (0, 0, 200, 200)
        ref = _coverage_sums(poly, box, cv2.CV_64F, _pieces)
        fast = _coverage_sums(poly, box, cv2.CV_64F, _pieces_inside)
        assert np.abs(fast - ref).max() < 1e-9
        assert np.isclose(np.abs(fast).sum(), float(polygon_moments(poly).m00), rtol=1e-12)


def test_partly_visible_target_uses_the_clipping_path():
    r = Renderer("pin", K)
    t = load_target("pin")
    pose = pose_from_thesis(307.5, 95, 300, 180, 0, 0)  # the silhouette crosses the border
    T = camera_from_target(pose)
    frame = r.render(T)
    uv = K.to_pixels(project_outline(T, t))
    assert uv[:, 1].min() < 480 < uv[:, 1].max()
    cov = coverage(uv, (0, 0, 640, 480))
    c = np.argmax(np.abs(np.subtract(t.colour, t.plate_colour)))
    expect = t.plate_colour[c] + cov * (t.colour[c] - t.plate_colour[c])
    inside = cov > 1e-9
    assert np.abs(frame[..., c][inside] - expect[inside]).max() <= 1.0
