"""Renderer: exact coverage, exact moments, desired pose, profiles, errors; the render command."""

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.camera import camera_preset
from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.moments import mask_moments, polygon_moments
from momentvs.setup.lab import TARGET_POSE, desired_pose
from momentvs.sim import load_target
from momentvs.sim.coverage import coverage
from momentvs.sim.render import Renderer, render_frame
from momentvs.sim.truth import camera_from_target, exact_moments, project_outline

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
    T = camera_from_target(desired_pose())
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
    b = r.render(camera_from_target(pose, TARGET_POSE))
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
    T = camera_from_target(desired_pose())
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
    from momentvs.cli import app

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

    from momentvs.sim.coverage import _coverage_sums, _pieces, _pieces_inside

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


# --- compiled kernels (momentvs.sim.raster) against the numpy reference (momentvs.sim.coverage) --


def _frame_buffers(h=240, w=320):
    from momentvs.sim.render import Renderer as _R  # noqa: F401  (same buffers as the renderer)

    acc = np.zeros((h, w + 1))
    flags = np.zeros((h, (w + 8) // 8 * 8), np.uint8)
    out = np.zeros((h, w, 3), np.uint8)
    flat = out.reshape(-1)
    return acc, flags, out, flat


def _test_polygons(rng, n=120, h=240, w=320):
    for i in range(n):
        poly = _random_polygon(rng, rng.uniform(-30, [w + 30, h + 30]), rng.uniform(1, 120))
        if i % 4 == 1:
            poly = np.round(poly * 2) / 2  # vertices on grid lines and pixel centres
        elif i % 4 == 2:
            poly = np.round(poly)
        elif i % 4 == 3:
            poly = poly[::-1].copy()  # the other orientation
        yield poly


def test_kernel_coverage_equals_the_numpy_reference():
    from momentvs.sim import raster

    rng = np.random.default_rng(11)
    for poly in _test_polygons(rng):
        for box in [(0, 0, 320, 240), (40, 30, 130, 200), (100, 0, 101, 240)]:
            ref = coverage(poly, box)
            assert np.abs(raster.coverage(poly, *box) - ref).max() < 1e-9


def test_kernel_projection_equals_the_numpy_reference():
    """raster.project: the silhouette, the near-clipped plate and both boxes of coverage.project."""
    from momentvs.sim import raster
    from momentvs.sim.coverage import project

    rng = np.random.default_rng(14)
    B, J = TARGET_POSE, np.eye(4)
    for name in ("pin", "bracket"):
        r = Renderer(name, K)
        pts, n = r._points_h, r._n_outline
        uv, puv, boxes = np.empty((n, 2)), np.empty((2 * (len(pts) - n), 2)), np.empty(8, np.int64)
        for _ in range(40):
            x, y, rx, ry = rng.uniform(-80, 80, 2).tolist() + rng.uniform(-20, 20, 2).tolist()
            z = rng.choice([300.0, 120.0, 40.0, -100.0])  # clipped plates; behind the camera
            C = pose_from_thesis(307.5 + x, y, z, 180 + rx, ry, rng.uniform(-180, 180))
            ok, k, far = raster.project(
                pts, n, K.matrix, C, B, J, 1e-3, 640, 480, 3, uv, puv, boxes
            )
            ref = project(pts, n, K.matrix, camera_from_target(C, B) @ J, 1e-3, 640, 480, 3)
            assert ok == (ref is not None)
            if ok:
                ruv, rpuv, tbox, pbox, rfar = ref
                assert k == len(rpuv) and far == rfar
                assert np.allclose(uv, ruv, rtol=0, atol=1e-8)
                assert np.allclose(puv[:k], rpuv, rtol=1e-9, atol=1e-8)
                assert tuple(boxes[:4]) == tbox and (k == 0 or tuple(boxes[4:]) == pbox)


def test_rotation_vector_transform_equals_so3_exp():
    """The renderer's plain-float Rodrigues (geometry's fast path) is so3_exp to rounding."""
    from momentvs.geometry import rotation_vector_transform, so3_exp

    rng = np.random.default_rng(15)
    for scale in (0.0, 1e-12, 1e-6, 1e-3, 1.0, 3.0):
        for _ in range(20):
            w, t = rng.normal(0, scale, 3), rng.normal(0, 1, 3)
            T = rotation_vector_transform(*w.tolist(), t.tolist())
            assert np.allclose(T[:3, :3], so3_exp(w), rtol=0, atol=1e-15)
            assert np.array_equal(T[:3, 3], t) and np.array_equal(T[3], [0, 0, 0, 1])


def test_kernel_draw_is_the_rounded_coverage_blend():
    """draw() writes lut[rint(255 coverage)] where that is > 0 and leaves the rest alone."""
    from momentvs.sim import raster
    from momentvs.sim.coverage import pixel_box as box_of

    acc, flags, out, flat = _frame_buffers()
    words, words8 = flat.view(np.uint64), flags.view(np.uint64)
    rng = np.random.default_rng(12)
    levels = np.arange(256)
    lut = np.stack([levels, 255 - levels, levels // 2], axis=1).astype(np.uint8)
    for poly in _test_polygons(rng):
        box = box_of((*poly.min(axis=0), *poly.max(axis=0)), 320, 240, 1)
        if box[2] <= box[0] or box[3] <= box[1]:
            continue
        out[:] = (0, 9, 9)
        raster.draw(poly, *box, acc, flags, words8, lut, flat, words)
        x = 255 * coverage(poly, box)
        k = np.rint(x).astype(int)
        expect = np.zeros(out.shape, int) + (0, 9, 9)
        region = expect[box[1] : box[3], box[0] : box[2]]
        region[k > 0] = lut[k[k > 0]]
        got = out.astype(int)
        # exact, but where 255 coverage sits on a rounding tie (the sums' last bit decides)
        tie = np.zeros(out.shape[:2], bool)
        tie[box[1] : box[3], box[0] : box[2]] = np.abs(x - np.floor(x) - 0.5) < 1e-9
        assert np.array_equal(got[~tie], expect[~tie])
        assert np.abs(got[tie, 0] - expect[tie, 0]).max(initial=0) <= 1
        assert not acc.any() and not flags.any()  # the buffers are left clean


def test_fast_render_equals_the_numpy_path():
    """The compiled path (projection, boxes, rasterization) renders what the numpy path does."""
    import momentvs.sim.render as R

    poses = [(307.5, 0, 300, 180, 0, 0), (320, 15, 280, 185, -4, 30), (307.5, 95, 300, 180, 0, 0)]
    poses += [(300, -10, 310, 190, 6, 40), (307.5, 0, 60, 180, 0, 0)]  # close: plate clipped
    for name in ("pin", "bracket", "arrow"):
        r = Renderer(name, K)
        for pose in poses:
            P = pose_from_thesis(*pose)
            fast = r.render(camera_pose=P)
            R._KERNELS[:] = [None]
            try:
                ref = r.render(camera_pose=P)
            finally:
                R._KERNELS[:] = []
            diff = np.abs(fast.astype(int) - ref)
            assert diff.max() <= 1 and (diff > 0).mean() < 1e-4, (name, pose)
    # a non-contiguous out buffer (rows of a wider image) takes the numpy path
    buf = np.zeros((480, 700, 3), np.uint8)[:, :640]
    T = camera_from_target(desired_pose())
    assert np.abs(r.render(T, out=buf).astype(int) - r.render(T)).max() <= 1


def test_realistic_fast_path_keeps_the_profile():
    """Realistic frames: shaded, noisy plate around a freshly drawn, blurred, noisy target."""
    T = camera_from_target(desired_pose())
    r = Renderer("pin", K, "realistic", seed=3)
    frames = [r.render(T) for _ in range(4)]
    t = load_target("pin")
    clean = Renderer("pin", K).render(T).astype(int)
    mask = cv2_in_range(clean, t)
    for f in frames:
        d = f.astype(int) - clean
        assert 0.5 < np.abs(d[mask]).mean() < 12  # noise, lighting, blur on the target
        plate = np.all(clean == t.plate_colour, axis=2)
        assert d[plate].std() > 1.5  # sensor noise on the plate as well
    assert not np.array_equal(frames[0][mask], frames[1][mask])  # fresh noise on the target


def cv2_in_range(frame, t):
    import cv2

    return cv2.inRange(frame.astype(np.uint8), t.seg_lower, t.seg_upper) > 0


@pytest.mark.parametrize("profile", ["clean", "realistic"])
def test_incremental_rendering_equals_full_frames(profile):
    """Resetting only the region the last frame drew gives the same frames, through target
    loss, a plate leaving the view and a buffer it did not draw last."""
    full = Renderer("pin", "d415-640x480", profile, seed=3)
    inc = Renderer("pin", "d415-640x480", profile, seed=3)
    buf = np.empty(full.shape, np.uint8)
    poses = [(307.5 + 60 * np.sin(k), 40 * np.cos(2 * k), 280 + 8 * k, 180 + k, -k, 20 * k)
             for k in range(6)]  # fmt: skip
    poses += [(307.5, 600, 300, 180, 0, 0), (330, -20, 250, 185, 5, 40), (300, 0, 160, 180, 0, 0)]
    for i, pose in enumerate(poses):
        T = pose_from_thesis(*pose)
        a = full.render(camera_pose=T)
        if i == 7:  # another buffer: drawn in full, then incremental again on it
            other = np.zeros_like(buf)
            b = inc.render(camera_pose=T, out=other, incremental=True)
        else:
            b = inc.render(camera_pose=T, out=buf, incremental=True)
        assert np.array_equal(a, b), pose


def _dataset_poses(n, seed):
    from momentvs.datasets.sampler import PoseSampler

    T, _ = PoseSampler(load_target("pin"), K).sample(n, np.random.default_rng(seed))
    return T


@pytest.mark.parametrize("profile", ["clean", "realistic"])
def test_clipped_frames_equal_whole_frames_in_the_clip(profile):
    """``clip_margin`` draws only the silhouette's box grown by the margin, inside the plate or
    across its edge, with the pixels (and the random numbers) of the whole frame."""
    whole = Renderer("pin", K, profile, seed=5)
    clipped = Renderer("pin", K, profile, seed=5)
    a = np.empty(whole.shape, np.uint8)
    b = np.zeros(whole.shape, np.uint8)
    inside = across = 0
    for T in _dataset_poses(150, 3):
        whole.render(camera_pose=T, out=a, incremental=True)
        clipped.render(camera_pose=T, out=b, clip_margin=12)
        box = clipped.last_clip
        assert box is not None and clipped.last_box == whole.last_box
        u0, v0, u1, v1 = box
        assert u0 <= max(whole.last_box[0] - 12, 0) and v1 >= min(whole.last_box[3] + 12, 480)
        assert np.array_equal(a[v0:v1, u0:u1], b[v0:v1, u0:u1])
        plate = clipped.target.plate_colour
        ends = ((v0, u0), (v0, u1 - 1), (v1 - 1, u0), (v1 - 1, u1 - 1))
        corners = [tuple(a[v, u]) for v, u in ends]
        if profile == "clean" and all(c == plate for c in corners):
            inside += 1
        elif profile == "clean":
            across += 1
    assert np.array_equal(whole.rng.random(3), clipped.rng.random(3))  # same random numbers
    if profile == "clean":
        assert inside > 20 and across > 20  # both ways of drawing the clip were tested


def test_clip_falls_back_to_the_whole_frame_and_incremental_after_a_clip():
    r = Renderer("pin", K)
    ref = Renderer("pin", K)
    buf = np.empty(r.shape, np.uint8)
    T = camera_from_target(desired_pose())
    r.render(T, out=buf, clip_margin=8)
    assert r.last_clip is not None
    away = pose_from_thesis(307.5, 600, 300, 180, 0, 0)  # the target out of view: drawn whole
    frame = r.render(camera_pose=away, out=buf, incremental=True, clip_margin=8)
    assert r.last_clip is None and np.array_equal(frame, ref.render(camera_pose=away))
    r.render(T, out=buf, clip_margin=8)
    frame = r.render(T, out=buf, incremental=True)  # the buffer no longer holds a whole frame
    assert np.array_equal(frame, ref.render(T))


def test_plate_spans_kernel_equals_numpy_and_does_not_depend_on_the_box():
    from momentvs.sim import raster
    from momentvs.sim.coverage import convex_spans as reference_spans

    rng = np.random.default_rng(7)
    for _ in range(60):
        n = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        c, rad = rng.uniform(-100, 400, 2), rng.uniform(5, 300)
        poly = np.column_stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)])
        full = np.empty((240, 2), np.int64)
        raster.convex_spans(poly, n, 0, 0, 320, 240, full)
        assert np.array_equal(full, reference_spans(poly, (0, 0, 320, 240)))
        u0, v0 = int(rng.integers(0, 200)), int(rng.integers(0, 150))
        u1, v1 = u0 + int(rng.integers(1, 120)), v0 + int(rng.integers(1, 90))
        sub = np.empty((v1 - v0, 2), np.int64)
        raster.convex_spans(poly, n, u0, v0, u1, v1, sub)
        expect = np.clip(full[v0:v1], u0, u1)
        expect[expect[:, 1] <= expect[:, 0]] = u0
        got = sub.copy()
        got[got[:, 1] <= got[:, 0]] = u0
        assert np.array_equal(got, expect)
        # every centre inside the spans is inside the polygon, every centre outside is outside
        vv, uu = np.mgrid[0:240, 0:320]
        inside = (uu >= full[vv, 0]) & (uu < full[vv, 1])
        e = np.roll(poly, -1, axis=0) - poly
        side = e[:, 0] * (vv[..., None] - poly[:, 1]) - e[:, 1] * (uu[..., None] - poly[:, 0])
        strict = np.all(side > 1e-9, axis=-1) | np.all(side < -1e-9, axis=-1)
        outside = np.any(side > 1e-9, axis=-1) & np.any(side < -1e-9, axis=-1)
        assert not np.any(strict & ~inside) and not np.any(outside & inside)


def test_a_plate_that_is_not_convex_is_drawn_whole():
    from momentvs.sim.targets import Target

    square = [[-50, -50], [-10, -50], [-10, -10], [-50, -10]]
    ell = [[-60, -60], [60, -60], [60, 0], [0, 0], [0, 60], [-60, 60]]  # the square sits in it
    t = Target.from_dict({"outline_mm": square, "colour": [200, 30, 30],
                          "plate": {"outline_mm": ell, "colour": [235, 235, 230]}})  # fmt: skip
    a, b = Renderer(t, K), Renderer(t, K)
    T = camera_from_target(desired_pose())
    frame = a.render(T, clip_margin=8)
    assert a.last_clip is None and np.array_equal(frame, b.render(T))
