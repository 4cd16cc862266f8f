"""Image pipeline (thesis 3.1.5) and validity (3.4): verdicts, accuracy, tracking, errors."""

import cv2
import numpy as np
import pytest

from momentvs.camera import Intrinsics, camera_preset
from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.moments import mask_moments
from momentvs.setup.lab import desired_pose
from momentvs.sim.render import Renderer
from momentvs.sim.truth import camera_from_target, exact_moments
from momentvs.vision.pipeline import ImagePipeline, PipelineConfig, Verdict

K = camera_preset("d415-640x480")
RED = (200, 30, 35)
WHITE = (235, 235, 230)


def _frame(*rects, background=WHITE):
    """A 640x480 frame of ``background`` with red rectangles (u0, v0, u1, v1) inclusive."""
    f = np.empty((480, 640, 3), np.uint8)
    f[:] = background
    for u0, v0, u1, v1 in rects:
        cv2.rectangle(f, (u0, v0), (u1, v1), RED, cv2.FILLED)
    return f


@pytest.fixture
def pipe():
    return ImagePipeline(PipelineConfig.for_target("pin"), K)


def test_clean_frame_is_valid_and_accurate(pipe):
    T = camera_from_target(desired_pose())
    res = pipe.process(Renderer("pin", K).render(T))
    assert res.valid and res.reason is Verdict.OK and res.n_blobs == 1
    exact = exact_moments(T, "pin").moments
    assert abs(float(res.moments.m00 / exact.m00) - 1) < 0.005
    assert abs(float(res.moments.xg - exact.xg)) * K.fx < 0.05
    assert abs(float(res.moments.yg - exact.yg)) * K.fy < 0.05
    # the mask is the full-frame target mask, and its moments are the result's
    mask = res.mask
    assert mask.shape == (480, 640) and mask.dtype == bool
    assert np.allclose(mask_moments(mask, K).m, res.moments.m, rtol=1e-9, atol=1e-15)


def test_accuracy_over_poses(pipe):
    r = Renderer("pin", K)
    rng = np.random.default_rng(5)
    errs = []
    for _ in range(12):
        pose = (
            307.5 + rng.uniform(-25, 25),
            rng.uniform(-25, 25),
            300,
            180 + rng.uniform(-8, 8),
            rng.uniform(-8, 8),
            rng.uniform(-180, 180),
        )
        T = camera_from_target(pose_from_thesis(*pose))
        res = pipe.process(r.render(T), full_frame=True)
        assert res.valid
        ex = exact_moments(T, "pin").moments
        errs.append(
            [
                float(res.moments.m00 / ex.m00) - 1,
                float(res.moments.xg - ex.xg) * K.fx,
                float(res.moments.yg - ex.yg) * K.fy,
            ]
        )
    errs = np.array(errs)
    assert np.abs(errs[:, 0]).max() < 0.005
    assert np.abs(errs[:, 1:]).max() < 0.15  # binarization of straight edges: ~0.03 px rms
    assert np.sqrt(np.mean(errs[:, 1:] ** 2)) < 0.05


@pytest.mark.parametrize(
    "frame, verdict",
    [
        (np.zeros((480, 640, 3), np.uint8), Verdict.TARGET_LOST),  # all black
        (_frame(), Verdict.TARGET_LOST),  # plate only
        (_frame((300, 200, 315, 215)), Verdict.TARGET_LOST),  # 16x16 = 256 px < 500
        (_frame((100, 100, 200, 200), (400, 250, 500, 350)), Verdict.SEVERAL_BLOBS),
        (_frame((0, 200, 100, 300)), Verdict.AT_BORDER),  # touching the left border
        (_frame((300, 400, 400, 479)), Verdict.AT_BORDER),  # touching the bottom border
        (_frame((9, 100, 100, 200)), Verdict.AT_BORDER),  # 9 px from the border
        (_frame((10, 10, 100, 100)), Verdict.OK),  # exactly 10 px: allowed
        (_frame((200, 150, 300, 250), (500, 50, 505, 55)), Verdict.OK),  # speck ignored
    ],
)
def test_verdicts_on_crafted_frames(pipe, frame, verdict):
    res = pipe.process(frame)
    assert res.reason is verdict
    assert res.valid == (verdict is Verdict.OK)
    assert (res.moments is not None) == res.valid


def test_speck_does_not_enter_the_moments(pipe):
    alone = pipe.process(_frame((200, 150, 300, 250)), full_frame=True)
    with_speck = pipe.process(_frame((200, 150, 300, 250), (500, 50, 505, 55)), full_frame=True)
    assert np.allclose(alone.moments.m, with_speck.moments.m, rtol=1e-12)
    # a rectangle of 101 x 101 pixels: its exact area in the normalized plane
    assert np.isclose(float(alone.moments.m00), 101 * 101 / (K.fx * K.fy))


def test_border_margin_and_area_are_configurable():
    cfg = PipelineConfig.for_target("pin", border_margin_px=0, min_area_px=100)
    p = ImagePipeline(cfg, K)
    assert p.process(_frame((0, 200, 100, 300))).valid
    assert p.process(_frame((300, 200, 315, 215))).valid


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((480, 640, 3), np.float32), "uint8"),
        (np.zeros((480, 640), np.uint8), r"\(H, W, 3\)"),
        (np.zeros((480, 640, 4), np.uint8), r"\(H, W, 3\)"),
        (np.zeros((720, 1280, 3), np.uint8), "intrinsics"),
        ([[1, 2, 3]], "numpy array"),
    ],
)
def test_bad_frames_raise_input_error(pipe, bad, message):
    with pytest.raises(InputError, match=message):
        pipe.process(bad)


def test_bad_config():
    with pytest.raises(InputError):
        PipelineConfig(lower=(10, 10, 10), upper=(5, 255, 255))
    with pytest.raises(InputError):
        PipelineConfig(pixel="corner")
    with pytest.raises(InputError):
        ImagePipeline(intrinsics="no-camera")


def _trajectory(n=30):
    t = np.linspace(0, 1, n)
    return [
        (307.5 + 40 * np.sin(3 * s), 30 * np.sin(5 * s), 300 - 60 * s, 180 + 5 * s, -4 * s, 90 * s)
        for s in t
    ]


def test_tracking_equals_full_frame():
    r = Renderer("pin", K)
    tracked = ImagePipeline(PipelineConfig.for_target("pin", tracking=True), K)
    full = ImagePipeline(PipelineConfig.for_target("pin", tracking=False), K)
    n_tracked = 0
    poses = _trajectory()
    poses.insert(10, (307.5, 400, 300, 180, 0, 0))  # target lost for one frame
    poses.insert(20, (200, -80, 300, 180, 0, 0))  # a jump: outside the ROI
    for pose in poses:
        frame = r.render(camera_pose=pose_from_thesis(*pose))
        a, b = tracked.process(frame), full.process(frame)
        assert a.reason is b.reason and a.bbox == b.bbox and a.n_blobs == b.n_blobs
        if a.valid:
            assert np.allclose(a.moments.m, b.moments.m, rtol=1e-12, atol=1e-18)
            assert np.allclose(a.moments.mu, b.moments.mu, rtol=1e-9, atol=1e-18)
            assert np.array_equal(a.mask, b.mask)
        n_tracked += a.tracked
        assert not b.tracked
    assert n_tracked >= len(poses) - 6
    assert tracked.process(frame, full_frame=True).tracked is False


def test_tracking_at_1280x720_and_full_frame_every():
    K720 = camera_preset("d415-1280x720")
    r = Renderer("pin", K720)
    cfg = PipelineConfig.for_target("pin", full_frame_every=3)
    p = ImagePipeline(cfg, K720)
    flags = [
        p.process(r.render(camera_pose=pose_from_thesis(*q))).tracked for q in _trajectory(80)[:9]
    ]
    assert flags == [False, True, True, False, True, True, False, True, True]


@pytest.mark.parametrize("name", ["pin", "bracket", "arrow"])
def test_realistic_profile_still_segments(name):
    r = Renderer(name, K, profile="realistic", seed=11)
    p = ImagePipeline(PipelineConfig.for_target(name), K)
    for pose in [
        (307.5, 0, 300, 180, 0, 0),
        (320, 10, 270, 183, 3, 60),
        (290, -20, 450, 176, 0, 0),
    ]:
        T = camera_from_target(pose_from_thesis(*pose))
        res = p.process(r.render(T), full_frame=True)
        assert res.valid, (name, pose, res.reason)
        ex = exact_moments(T, name).moments
        assert abs(float(res.moments.m00 / ex.m00) - 1) < 0.03
        assert abs(float(res.moments.xg - ex.xg)) * K.fx < 1.0  # pose jitter 0.1 mm
        assert abs(float(res.moments.yg - ex.yg)) * K.fy < 1.0


def test_stages_of_figure_3_2(pipe):
    frame = Renderer("pin", K).render(camera_from_target(desired_pose()))
    st = pipe.stages(frame)
    assert list(st) == ["original", "segmented", "eroded", "dilated", "gray", "thresholded"]
    res = pipe.process(frame)
    assert np.array_equal(st["thresholded"] > 0, res.mask)


def test_intrinsics_without_size_accept_any_frame():
    p = ImagePipeline(intrinsics=Intrinsics(600, 600, 320, 240))
    assert p.process(np.zeros((100, 120, 3), np.uint8)).reason is Verdict.TARGET_LOST


def test_gray_threshold_step_applies():
    frame = _frame((200, 150, 300, 250))
    assert ImagePipeline(PipelineConfig.for_target("pin"), K).process(frame).valid
    # red (200, 30, 35) has mean 88: a threshold above it removes the target (eq. 3.1)
    dark = ImagePipeline(PipelineConfig.for_target("pin", gray_threshold=100), K)
    assert dark.process(frame).reason is Verdict.TARGET_LOST
    keep = ImagePipeline(PipelineConfig.for_target("pin", gray_threshold=80), K)
    res = keep.process(frame)
    assert res.valid and np.isclose(float(res.moments.m00), 101 * 101 / (K.fx * K.fy))


@pytest.mark.parametrize("pixel", ["area", "point"])
def test_mask_moments_from_runs_equal_the_pixel_sums(pixel):
    """mask_moments reads row runs; a direct sum over the pixels gives the same moments."""
    rng = np.random.default_rng(2)
    intr = Intrinsics(612.4, 610.6, 40.3, 37.8)
    for _ in range(10):
        mask = (rng.random((70, 90)) < 0.6).astype(np.uint8) * rng.integers(1, 256)
        mask[:, :3] = 0
        mask[rng.integers(0, 70), :] = 7  # a full row, another nonzero value
        v, u = np.nonzero(mask)
        x, y = (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy
        hx, hy = 1 / intr.fx, 1 / intr.fy
        ref = np.zeros((6, 6))
        for i in range(6):
            for j in range(6 - i):
                if pixel == "area":
                    fx_ = ((x + hx / 2) ** (i + 1) - (x - hx / 2) ** (i + 1)) / (i + 1)
                    fy_ = ((y + hy / 2) ** (j + 1) - (y - hy / 2) ** (j + 1)) / (j + 1)
                else:
                    fx_, fy_ = x**i * hx, y**j * hy
                ref[i, j] = np.sum(fx_ * fy_)
        got = mask_moments(mask, intr, pixel=pixel)
        np.testing.assert_allclose(got.m, ref, rtol=1e-10, atol=1e-13 * np.abs(ref).max())
        np.testing.assert_allclose(mask_moments(mask > 0, intr, pixel=pixel).m, got.m, rtol=0)


@pytest.mark.parametrize("pixel", ["area", "point"])
def test_block_moments_kernel_equals_mask_moments(pixel):
    """The pipeline's compiled step 6 against mask_moments, on widths with and without words."""
    from momentvs.vision.kernels import block_moments

    rng = np.random.default_rng(4)
    intr = Intrinsics(612.4, 610.6, 320.3, 237.8)
    for t in range(60):
        h, w8 = int(rng.integers(1, 50)), 8 * int(rng.integers(1, 10))
        width = int(rng.integers(1, w8 + 1))
        blk = np.zeros((h, w8), np.uint8)
        if t % 2:
            blk[:, :width] = (rng.random((h, width)) < 0.6) * 255
        else:
            for v in range(h):
                a, b = sorted(rng.integers(0, width + 1, 2))
                blk[v, a:b] = 255
        if not blk.any():
            continue
        u0, v0 = int(rng.integers(0, 300)), int(rng.integers(0, 200))
        local = Intrinsics(intr.fx, intr.fy, intr.cx - u0, intr.cy - v0)
        ref = mask_moments(blk[:, :width], local, pixel=pixel)
        for words in (blk.view(np.uint64), np.zeros((0, 0), np.uint64)):
            out = np.empty((2, 6, 6))
            args = (u0 + width / 2, v0 + h / 2, intr.fx, intr.fy, intr.cx, intr.cy)
            block_moments(blk, words, width, u0, v0, *args, pixel == "point", out)
            np.testing.assert_allclose(out[0], ref.m, rtol=1e-10, atol=1e-16)
            np.testing.assert_allclose(out[1], ref.mu, rtol=1e-8, atol=1e-14 * abs(ref.mu).max())


def test_tracking_equals_full_frame_realistic_and_moving():
    """Tracking (tight ROI, fallbacks) gives the full-frame results on realistic frames too."""
    r = Renderer("pin", K, "realistic", seed=2)
    tracked = ImagePipeline(PipelineConfig.for_target("pin"), K)
    full = ImagePipeline(PipelineConfig.for_target("pin", tracking=False), K)
    n = 0
    for s in np.linspace(0, 1, 40):
        pose = (307.5 + 30 * np.sin(4 * s), 20 * np.sin(6 * s), 300 - 40 * s, 180, 3 * s, 120 * s)
        frame = r.render(camera_pose=pose_from_thesis(*pose))
        a, b = tracked.process(frame), full.process(frame)
        assert a.reason is b.reason and a.bbox == b.bbox
        assert np.allclose(a.moments.m, b.moments.m, rtol=1e-12, atol=1e-18)
        assert np.array_equal(a.mask, b.mask)
        n += a.tracked
    assert n >= 30


def test_coverage_moments_are_sub_pixel_accurate_on_clean_frames():
    r = Renderer("pin", K)
    binary = ImagePipeline(PipelineConfig.for_target("pin"), K)
    cover = ImagePipeline(PipelineConfig.for_target("pin", moments="coverage"), K)
    rng = np.random.default_rng(8)
    err_b, err_c = [], []
    for _ in range(10):
        pose = (307.5 + rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(250, 400),
                180 + rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(-180, 180))  # fmt: skip
        T = camera_from_target(pose_from_thesis(*pose))
        frame = r.render(T)
        ex = exact_moments(T, "pin").moments
        for pipe, errs in ((binary, err_b), (cover, err_c)):
            m = pipe.process(frame, full_frame=True).moments
            errs.append([float(m.m00 / ex.m00) - 1, float(m.xg - ex.xg) * K.fx,
                         float(m.yg - ex.yg) * K.fy,
                         float(m.mu[2, 0] / ex.mu[2, 0]) - 1])  # fmt: skip
    err_b, err_c = np.abs(err_b), np.abs(err_c)
    # measured: centroid max 0.0004 px (binary 0.09 px), m00 within 1e-5
    assert err_c[:, 1:3].max() < 0.005 and err_c[:, 0].max() < 1e-4
    assert err_c[:, 1:3].max() < 0.1 * err_b[:, 1:3].max()
    assert np.median(err_c[:, 3]) < 0.2 * np.median(err_b[:, 3])


def test_coverage_moments_track_like_full_frames_and_fall_back_without_contrast():
    r = Renderer("pin", K, "realistic", seed=4)
    cfg = dict(moments="coverage")
    tracked = ImagePipeline(PipelineConfig.for_target("pin", tracking=True, **cfg), K)
    full = ImagePipeline(PipelineConfig.for_target("pin", tracking=False, **cfg), K)
    for pose in _trajectory(12):
        frame = r.render(camera_pose=pose_from_thesis(*pose))
        a, b = tracked.process(frame), full.process(frame)
        assert a.reason is b.reason
        if a.valid:
            assert np.allclose(a.moments.m, b.moments.m, rtol=1e-9, atol=1e-18)
    # blurred edges: the coverage moments differ from the mask's, unless target and plate
    # colours are too close (< 10 levels apart) to read a share from: then the mask is used
    rng_cfg = dict(lower=(198, 20, 20), upper=(255, 34, 36))
    for plate, same in (((235, 235, 230), False), ((195, 35, 38), True)):
        frame = cv2.GaussianBlur(_frame((200, 150, 300, 250), background=plate), (5, 5), 1.0)
        frame[155:245, 205:295] = RED  # keep the interior in range
        ra = ImagePipeline(PipelineConfig(**rng_cfg, **cfg), K).process(frame)
        rb = ImagePipeline(PipelineConfig(**rng_cfg), K).process(frame)
        assert ra.valid and rb.valid
        assert np.allclose(ra.moments.m, rb.moments.m, rtol=1e-12) is same, plate
    with pytest.raises(InputError, match="moments must be"):
        PipelineConfig(moments="soft")


def _graded_frame(poly, gradient):
    """A frame of the polygon ``poly`` (pixels) by its exact area coverage, the marker's and the
    plate's colours both scaled by ``1 + gradient . (u - 320, v - 240)`` (a lighting gradient)."""
    from momentvs.sim.coverage import coverage

    cov = coverage(poly, (0, 0, 640, 480))
    v, u = np.mgrid[0:480, 0:640]
    light = 1.0 + gradient[0] * (u - 320) + gradient[1] * (v - 240)
    t, p = np.array(RED, float), np.array((40, 60, 150), float)
    img = (cov[..., None] * t + (1 - cov[..., None]) * p) * light[..., None]
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_affine_coverage_colours_keep_the_edge_under_a_lighting_gradient():
    poly = np.array([[250.3, 180.6], [400.2, 200.1], [380.7, 330.4], [300.1, 300.9],
                     [262.8, 320.2]])  # fmt: skip
    from momentvs.moments import polygon_moments

    ex = polygon_moments((poly - (K.cx, K.cy)) / (K.fx, K.fy), order=5)
    cfg = dict(lower=(150, 15, 20), upper=(255, 45, 55), moments="coverage")
    errs = {}
    for colours in ("affine", "mean"):
        pipe = ImagePipeline(PipelineConfig(**cfg, coverage_colour=colours), K)
        for g in ((0.0, 0.0), (0.0012, -0.0009)):
            m = pipe.process(_graded_frame(poly, g), full_frame=True).moments
            errs[colours, g[0] > 0] = (abs(m.m00 / ex.m00 - 1),
                                       np.hypot((m.xg - ex.xg) * K.fx, (m.yg - ex.yg) * K.fy))
    # uniform light: both read the edge to the colours' rounding; a gradient of 18 % across
    # the marker moves the mean colours' edge (measured: centroid 0.083 px, area 0.11 %) and
    # not the affine models' (0.0002 px, 1e-5)
    for colours in ("affine", "mean"):
        assert errs[colours, False][0] < 1e-5 and errs[colours, False][1] < 0.001
    assert errs["affine", True][0] < 5e-5 and errs["affine", True][1] < 0.002
    assert errs["mean", True][1] > 0.05 and errs["mean", True][0] > 5e-4
    with pytest.raises(InputError, match="coverage_colour must be"):
        PipelineConfig(coverage_colour="local")


def test_colour_fit_equals_its_numpy_reference_and_drops_a_gradient_it_cannot_see():
    from momentvs.vision.kernels import colour_fit
    from momentvs.vision.pipeline import MIN_SPREAD, _colour_model

    rng = np.random.default_rng(3)
    colour = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    colour[..., 0] = np.clip(np.arange(40) * 5 + 10, 0, 255)  # a gradient in u on red
    blob, line = np.zeros((30, 40), np.uint8), np.zeros((30, 40), np.uint8)
    blob[5:25, 3:30] = 1
    line[12, 4:36] = 1  # all in a row: no gradient in v can be read, so none at all
    for mask in (blob, line):
        out = np.empty((3, 4))
        colour_fit(colour, mask, MIN_SPREAD, out)
        mean, grad, centre = _colour_model(colour, mask)
        np.testing.assert_allclose(out[:, 0], mean, rtol=1e-12)
        np.testing.assert_allclose(out[:, 1:3], grad, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose((out[0, 3], out[1, 3]), centre, rtol=1e-12)
        assert out[2, 3] == mask.sum()
    assert abs(_colour_model(colour, blob)[1][0, 0] - 5.0) < 1e-9  # the red gradient, exactly
    assert not _colour_model(colour, line)[1].any()


@pytest.mark.parametrize("profile", ["clean", "realistic"])
@pytest.mark.parametrize("pixel", ["area", "point"])
@pytest.mark.parametrize("colours", ["affine", "mean"])
def test_compiled_coverage_moments_equal_the_numpy_reference(profile, pixel, colours,
                                                             monkeypatch):  # fmt: skip
    import momentvs.vision.pipeline as vision

    frame = Renderer("pin", K, profile, seed=6).render(
        camera_pose=pose_from_thesis(320, 20, 350, 175, 4, 30)
    )
    pipe = ImagePipeline(PipelineConfig.for_target("pin", moments="coverage", pixel=pixel,
                                                   coverage_colour=colours), K)  # fmt: skip
    compiled = pipe.process(frame, full_frame=True).moments
    monkeypatch.setattr(vision, "_COVERAGE", [None])
    reference = pipe.process(frame, full_frame=True).moments
    # the numpy path reads the shares in float32
    assert np.allclose(compiled.m, reference.m, rtol=1e-7, atol=0)
    assert np.allclose(compiled.mu, reference.mu, rtol=1e-6, atol=1e-16)


@pytest.mark.parametrize("profile", ["clean", "realistic"])
def test_a_roi_hint_gives_the_full_frame_result(profile):
    r = Renderer("pin", K, profile, seed=2)
    pipe = ImagePipeline(PipelineConfig.for_target("pin", tracking=False), K)
    rng = np.random.default_rng(4)
    for _ in range(8):
        pose = (307.5 + rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(200, 450),
                180 + rng.uniform(-10, 10), rng.uniform(-10, 10),
                rng.uniform(-180, 180))  # fmt: skip
        frame = r.render(camera_pose=pose_from_thesis(*pose))
        hints = [r.last_box, (0, 0, 40, 40)]  # the silhouette's box, and a wrong one
        full = pipe.process(frame, full_frame=True)
        for hint in hints:
            res = pipe.process(frame, hint=hint)
            assert res.reason is full.reason and res.bbox == full.bbox
            if full.valid:
                assert np.allclose(res.moments.m, full.moments.m, rtol=1e-12, atol=1e-18)


def test_hint_only_returns_none_instead_of_the_full_frame():
    r = Renderer("pin", K)
    pipe = ImagePipeline(PipelineConfig.for_target("pin", tracking=False), K)
    frame = r.render(camera_pose=pose_from_thesis(307.5, 10, 300, 180, 2, 30))
    good = pipe.process(frame, hint=r.last_box, hint_only=True)
    assert good is not None and good.valid and good.tracked
    assert pipe.process(frame, hint=(0, 0, 40, 40), hint_only=True) is None
    assert pipe.process(frame, hint=(5, 5, 5, 5), hint_only=True) is None  # an empty hint
    assert pipe.process(frame, hint=(0, 0, 40, 40)).valid  # without hint_only: the full frame
