"""The image pipeline of thesis 3.1.5: RGB frame -> binary mask -> image moments, with validity.

Steps (thesis 3.1.5, Fig. 3.2), all in OpenCV:

1. segmentation by an RGB range (``cv2.inRange``, 3.1.1), or with
   ``PipelineConfig(segmentation="auto")`` by a threshold read off each frame (an Otsu threshold
   of the distance to the marker's colour, :mod:`momentvs.vision.segmentation`; then steps 4-5
   apply only for a ``gray_threshold`` above 0);
2. erosion and 3. dilation with a 3x3 structuring element (an opening, 3.1.2);
4. grayscale: the mean of R, G and B (3.1.3) of the segmented colour image;
5. threshold g = f > T (eq. 3.1, 3.1.4), the binary mask;
6. moments of the mask in normalized image coordinates (:func:`~momentvs.moments.mask_moments`
   with ``pixel="area"``: each pixel is the square it covers), about the image centre - the
   principal point - rather than the image corner (the thesis' Taylor shift of step 6).

Beyond the thesis, ``PipelineConfig(moments="coverage")`` keeps steps 1-5 for detection and
validity but takes the moments of a coverage image: pixels well inside the mask count 1,
pixels more than 2 px outside 0, and each pixel of the 2 px band either side of the mask's edge
counts its share of the target, read from its colour between the target's and the plate's
there (both measured in the frame: affine models, a mean colour and its gradient across the
block, fitted to the pixels inside the eroded mask and on a ring 3 px out, so that a lighting
gradient across the target does not move its edge; with the mean colours alone it did, by a
bias of the moments that a pose estimate reads as a tilt: figures/coverage_colour.py).
On anti-aliased frames that is 1-2 orders of magnitude closer to the exact region moments than
the binary mask (:func:`~momentvs.moments.coverage_moments`).

With a camera that has lens distortion (:class:`~momentvs.camera.Intrinsics` ``distortion``),
step 6 removes it: the moments are those of the ideal pinhole image, in normalized
coordinates, from the mask or the coverage image weighted by the undistortion map
(``PipelineConfig(undistort="map")``, the default) or from their undistorted boundary
(``"contour"``); ``"none"`` ignores the distortion (:mod:`momentvs.vision.undistort`).

A frame is valid (thesis 3.4) when exactly one contour is larger than ``min_area_px`` (500) and
its bounding box is at least ``border_margin_px`` (10) from every image border, and, under
uncontrolled light, when the target is lit evenly enough for its mask to be the marker's
(:mod:`momentvs.vision.lighting`: always with ``segmentation="auto"``, with the RGB range when
``light_check=True``; else ``TARGET_LOST``); otherwise the result carries a :class:`Verdict`
saying why and no moments - :meth:`ImagePipeline.process` never raises for a frame's content,
only for a wrong array (dtype, shape).

Only the pixels near the target are processed after segmentation: the mask's bounding box (plus
two pixels, which keeps the opening exact), and in tracking mode only a region of interest
around the last detection is segmented at all. Tracking falls back to the full frame whenever
the ROI result is not valid or in-range pixels come near the ROI's edge, so a tracked result
equals the full-frame one (to floating-point rounding in the moments); a second blob that
appears wholly outside the ROI is seen at the next full-frame pass (``full_frame_every``).
With ``segmentation="auto"`` an ROI's Otsu level differs from the frame's, but the edge is cut
where the colours measured next to it say (:mod:`momentvs.vision.segmentation`, step 4): the
tracked moments agree with the full frame's to about 1e-4 of their value (tested to 1e-3).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from momentvs.camera import Intrinsics, resolve_intrinsics
from momentvs.compiled import lazy_kernel
from momentvs.errors import InputError
from momentvs.moments import Moments, coverage_moments, mask_moments
from momentvs.vision.lighting import mask_lit
from momentvs.vision.segmentation import SEGMENTATIONS, auto_mask
from momentvs.vision.undistort import UNDISTORT_METHODS, undistorted_moments

__all__ = ["ImagePipeline", "PipelineConfig", "Verdict", "VisionResult"]

MOMENT_MODES = ("binary", "coverage")
COVERAGE_COLOURS = ("affine", "mean")
_BAND = np.ones((5, 5), np.uint8)  # the coverage band: 2 px either side of the mask's edge
_RING = np.ones((7, 7), np.uint8)  # the plate colour is read 3 px outside the mask
#: Coverage colour models: a class of pixels whose positions spread less than this (the
#: determinant of their covariance, px^4) keeps its mean colour without a gradient.
MIN_SPREAD = 4.0
_PAD = 2  # pixels around the in-range pixels that keep erosion + dilation (3x3) exact


class Verdict(enum.Enum):
    """Why a frame is (not) usable (thesis 3.4)."""

    OK = "ok"
    TARGET_LOST = "target_lost"  # no contour above the minimum area
    SEVERAL_BLOBS = "several_blobs"  # more than one contour above the minimum area
    AT_BORDER = "at_border"  # the bounding box is closer to a border than the margin


@dataclass(frozen=True)
class PipelineConfig:
    """Parameters of the pipeline (thesis 3.1.5 and 3.4).

    Attributes
    ----------
    lower, upper : (r, g, b)
        RGB range of the target colour (inclusive), step 1. The default suits the shipped
        ``pin`` target (red on a white plate); :meth:`for_target` takes a target's range.
    kernel_size : int
        Side of the square structuring element of erosion and dilation (3 in the thesis).
    gray_threshold : int
        T of eq. 3.1 on the grey (mean RGB) image of the segmented frame; pixels with grey
        value > T are kept. When the mean of ``lower`` exceeds T, steps 4-5 cannot remove a
        pixel (the opening lies inside the segmentation) and are skipped.
    min_area_px : float
        A contour counts as the target when its area exceeds this (500 px in the thesis).
    border_margin_px : int
        Smallest allowed distance of the bounding box from the image borders (10 px).
    order : int
        Highest moment order.
    pixel : "area" or "point"
        Pixel model of :func:`~momentvs.moments.mask_moments`.
    moments : "binary" or "coverage"
        Step 6 on the binary mask (thesis) or on the coverage image of the module docstring.
    coverage_colour : "affine" or "mean"
        The coverage image's target and plate colours: affine models across the block (a
        lighting gradient does not move the edge) or their mean colours (this package before
        figures/coverage_colour.py measured the difference).
    undistort : "map", "contour" or "none"
        How step 6 removes a camera's lens distortion (:mod:`momentvs.vision.undistort`);
        without distortion it does nothing.
    tracking : bool
        Process a region of interest around the last detection.
    roi_margin_px : int
        ROI = last bounding box grown by ``max(roi_margin_px, roi_margin_frac * size)`` plus
        twice the last frame-to-frame shift of the box (10 % of its size after a fresh
        detection), so that a fast target stays inside.
    roi_margin_frac : float
    roi_edge_px : int
        Fall back to the full frame when in-range pixels come this close to an ROI edge that
        is not an image border.
    full_frame_every : int
        In tracking mode, process the full frame every N frames anyway (0: never).
    segmentation : "range" or "auto"
        Step 1 by the RGB range ``lower``..``upper`` (thesis) or from the frame itself
        (:mod:`momentvs.vision.segmentation`).
    colour, plate_colour : (r, g, b) or None
        The marker's and the plate's colours, for ``segmentation="auto"`` (:meth:`for_target`
        sets them; without ``colour`` the marker is what differs from the plate's colour, or
        from the frame's dominant colour).
    light_check : bool
        With the RGB range, check that the target is lit evenly and that the range cuts its
        edge near half coverage (:func:`~momentvs.vision.lighting.mask_lit`; hard light,
        the ``space`` render profile), else ``TARGET_LOST``. ``segmentation="auto"`` always
        checks its blobs.
    """

    lower: tuple[int, int, int] = (140, 15, 17)
    upper: tuple[int, int, int] = (255, 132, 132)
    kernel_size: int = 3
    gray_threshold: int = 0
    min_area_px: float = 500.0
    border_margin_px: int = 10
    order: int = 5
    pixel: str = "area"
    moments: str = "binary"
    coverage_colour: str = "affine"
    undistort: str = "map"
    tracking: bool = True
    roi_margin_px: int = 8
    roi_margin_frac: float = 0.05
    roi_edge_px: int = 3
    full_frame_every: int = 0
    segmentation: str = "range"
    colour: tuple[int, int, int] | None = None
    plate_colour: tuple[int, int, int] | None = None
    light_check: bool = False

    def __post_init__(self):
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if len(v) != 3 or not all(0 <= int(c) <= 255 for c in v):
                raise InputError(f"{name} must be three values in 0..255, got {v!r}")
        if any(int(a) > int(b) for a, b in zip(self.lower, self.upper, strict=True)):
            raise InputError(f"lower {self.lower} exceeds upper {self.upper}")
        if self.kernel_size < 1:
            raise InputError(f"kernel_size must be >= 1, got {self.kernel_size}")
        if not 0 <= self.gray_threshold < 255:
            raise InputError(f"gray_threshold must be in 0..254, got {self.gray_threshold}")
        if self.pixel not in ("area", "point"):
            raise InputError(f"pixel must be 'area' or 'point', got {self.pixel!r}")
        if self.moments not in MOMENT_MODES:
            raise InputError(f"moments must be 'binary' or 'coverage', got {self.moments!r}")
        if self.coverage_colour not in COVERAGE_COLOURS:
            raise InputError(f"coverage_colour must be 'affine' or 'mean', got "
                             f"{self.coverage_colour!r}")  # fmt: skip
        if self.undistort not in UNDISTORT_METHODS:
            raise InputError(
                f"undistort must be 'map', 'contour' or 'none', got {self.undistort!r}"
            )
        if self.min_area_px < 0 or self.border_margin_px < 0 or self.roi_edge_px < 0:
            raise InputError("min_area_px, border_margin_px and roi_edge_px must be >= 0")
        if not isinstance(self.light_check, bool):
            raise InputError(f"light_check must be True or False, got {self.light_check!r}")
        if self.segmentation not in SEGMENTATIONS:
            raise InputError(f"segmentation must be 'range' or 'auto', got {self.segmentation!r}")
        for name in ("colour", "plate_colour"):
            v = getattr(self, name)
            if v is not None and (len(v) != 3 or not all(0 <= int(c) <= 255 for c in v)):
                raise InputError(f"{name} must be three values in 0..255, got {v!r}")

    @classmethod
    def for_target(cls, target, **changes) -> PipelineConfig:
        """A configuration with the RGB range and the colours of a
        :class:`~momentvs.sim.targets.Target` (a name or file for ``load_target``);
        ``changes`` override any field."""
        from momentvs.sim.targets import load_target

        t = load_target(target)
        own = dict(lower=t.seg_lower, upper=t.seg_upper, colour=t.colour,
                   plate_colour=t.plate_colour)  # fmt: skip
        return cls(**(own | changes))


@dataclass(frozen=True, eq=False)
class VisionResult:
    """What the pipeline found in one frame.

    ``valid`` is True only for :attr:`Verdict.OK`; then ``moments`` holds the moments of the
    target's mask in normalized coordinates, otherwise None. ``bbox`` = (u, v, w, h) of the
    largest contour in full-frame pixels (None if there is none), ``area_px`` its contour area,
    ``n_blobs`` the number of contours above the minimum area, ``roi`` = (u0, v0, u1, v1) the
    region that was segmented, ``tracked`` whether that was a tracking ROI.
    """

    reason: Verdict
    moments: Moments | None
    bbox: tuple[int, int, int, int] | None
    area_px: float
    n_blobs: int
    roi: tuple[int, int, int, int]
    tracked: bool
    frame_shape: tuple[int, int]
    _mask: np.ndarray | None = field(default=None, repr=False, compare=False)
    _mask_origin: tuple[int, int] = field(default=(0, 0), repr=False, compare=False)

    @property
    def valid(self) -> bool:
        return self.reason is Verdict.OK

    @property
    def mask(self) -> np.ndarray:
        """The binary mask of the target (bool, full frame), empty unless valid."""
        full = np.zeros(self.frame_shape, dtype=bool)
        if self._mask is not None:
            u, v = self._mask_origin
            h, w = self._mask.shape
            full[v : v + h, u : u + w] = self._mask > 0
        return full


_NO_WORDS = np.zeros((0, 0), np.uint64)
_KERNEL: list = []


def _block_moments():
    """:func:`momentvs.vision.kernels.block_moments`, imported (with numba) on first use; None
    without numba."""
    return lazy_kernel(_KERNEL, "momentvs.vision.kernels", "block_moments")


_COVERAGE: list = []


def _coverage_kernel():
    """:func:`momentvs.vision.kernels.coverage_block_moments` (numba, on first use), or None."""
    return lazy_kernel(_COVERAGE, "momentvs.vision.kernels", "coverage_block_moments")


def _colour_model(colour, mask, min_spread=MIN_SPREAD):
    """(mean colour (3,), gradient (3, 2) per pixel in u and v, mean position (2,)) of the
    pixels where ``mask`` is set: the least-squares affine model of
    :func:`momentvs.vision.kernels.colour_fit` (its numpy reference; no gradient where the
    positions' covariance has a determinant of at most ``min_spread``)."""
    v, u = np.nonzero(mask)
    c = colour[v, u].astype(float)
    pos = np.stack([u, v], 1).astype(float)
    mean, centre = c.mean(0), pos.mean(0)
    cov = np.cov(pos.T, bias=True) if len(pos) > 1 else np.zeros((2, 2))
    grad = np.zeros((3, 2))
    if np.linalg.det(cov) > min_spread:
        grad = np.linalg.solve(cov, ((pos - centre).T @ (c - mean) / len(c))).T
    return mean, grad, centre


def _colour_at(model, uu, vv):
    """The colour (h, w, 3) of an affine ``model`` (:func:`_colour_model`) at pixels uu, vv."""
    mean, grad, (u0, v0) = model
    return mean + (uu - u0)[..., None] * grad[:, 0] + (vv - v0)[..., None] * grad[:, 1]


class ImagePipeline:
    """Segmentation -> erosion -> dilation -> grayscale -> threshold -> moments (thesis 3.1.5).

    Parameters
    ----------
    config : PipelineConfig, optional
    intrinsics : Intrinsics or str
        Camera intrinsics or a preset name; frames must match its ``width`` x ``height`` when
        those are set.

    Examples
    --------
    >>> pipe = ImagePipeline(intrinsics="d415-640x480")          # doctest: +SKIP
    >>> res = pipe.process(frame)                                 # doctest: +SKIP
    >>> res.valid, res.reason, res.moments.xg                     # doctest: +SKIP
    """

    def __init__(self, config: PipelineConfig | None = None, intrinsics="d415-640x480"):
        self.config = PipelineConfig() if config is None else config
        if not isinstance(self.config, PipelineConfig):
            raise InputError("config must be a PipelineConfig")
        self.intrinsics = resolve_intrinsics(intrinsics)
        # step 6 through the lens: the moments of the ideal image (module docstring)
        self._lens = self.intrinsics.distorted and self.config.undistort != "none"
        # the colour models' spread limit: none reached with the mean colours (no gradient)
        self._spread = MIN_SPREAD if self.config.coverage_colour == "affine" else math.inf
        if self._lens and (self.intrinsics.width is None or self.intrinsics.height is None):
            raise InputError("a camera with lens distortion needs its image size (width, height)")
        k = self.config.kernel_size
        self._kernel = np.ones((k, k), np.uint8)
        self._pad = max(_PAD, k - 1)
        self._lower = np.array(self.config.lower, np.uint8)
        self._upper = np.array(self.config.upper, np.uint8)
        self._gray = np.full((1, 3), 1.0 / 3.0)
        # every pixel of the opening passed step 1, so its grey value (rounded mean of R, G, B)
        # is at least mean(lower): steps 4-5 are then the identity and are skipped
        self._gray_is_identity = sum(int(c) for c in self.config.lower) >= 3 * (
            self.config.gray_threshold + 1
        )
        self._auto = self.config.segmentation == "auto"
        if self._auto:  # the Otsu mask replaces steps 4-5 unless a threshold is asked for
            self._gray_is_identity = self.config.gray_threshold == 0
        self.reset()

    def reset(self) -> None:
        """Forget the last detection (the next frame is processed in full)."""
        self._last_bbox: tuple[int, int, int, int] | None = None
        self._motion: int | None = None  # how far the box moved between the last two frames
        self._since_full = 0

    # -- checks --------------------------------------------------------------------------------

    def _check(self, rgb) -> np.ndarray:
        if not isinstance(rgb, np.ndarray):
            raise InputError(f"frame must be a numpy array, got {type(rgb).__name__}")
        if rgb.dtype != np.uint8:
            raise InputError(f"frame must be uint8 RGB, got dtype {rgb.dtype}")
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise InputError(f"frame must have shape (H, W, 3), got {rgb.shape}")
        K = self.intrinsics
        if K.width is not None and K.height is not None:
            if rgb.shape[:2] != (K.height, K.width):
                raise InputError(
                    f"frame is {rgb.shape[1]}x{rgb.shape[0]} but the intrinsics are for "
                    f"{K.width}x{K.height}"
                )
        if rgb.shape[0] == 0 or rgb.shape[1] == 0:
            raise InputError("frame is empty")
        if not rgb.flags.c_contiguous:
            rgb = np.ascontiguousarray(rgb)
        return rgb

    # -- processing ----------------------------------------------------------------------------

    def process(self, rgb, full_frame: bool = False, hint=None,
                hint_only: bool = False) -> VisionResult | None:  # fmt: skip
        """Run the pipeline on one RGB uint8 frame (H, W, 3); see the module docstring.

        ``full_frame=True`` ignores the tracking ROI for this frame. ``hint`` (u0, v0, u1, v1):
        where the target is expected in this frame (e.g. the renderer's silhouette box), used
        as the tracking ROI instead of the last detection, with the same guarantee: the result
        equals the full frame's (the full frame is processed when in-range pixels reach the
        ROI's edge or the ROI result is not valid). ``hint_only``: return None instead of
        processing the full frame then (for frames drawn only near the target,
        ``Renderer.render(clip_margin=...)``).
        """
        rgb = self._check(rgb)
        cfg = self.config
        h, w = rgb.shape[:2]
        if hint is not None and not full_frame:
            u0, v0, u1, v1 = (int(x) for x in hint)
            if u1 > u0 and v1 > v0:
                g = cfg.roi_margin_px
                roi = (max(u0 - g, 0), max(v0 - g, 0), min(u1 + g, w), min(v1 + g, h))
                res = self._run(rgb, roi, tracked=True)
                if res is not None:
                    return self._remember(res)
            if hint_only:
                return None
        use_roi = (
            cfg.tracking
            and not full_frame
            and self._last_bbox is not None
            and not (cfg.full_frame_every and self._since_full + 1 >= cfg.full_frame_every)
        )
        if use_roi:
            bu, bv, bw, bh = self._last_bbox
            size = max(bw, bh)
            motion = self._motion if self._motion is not None else 0.1 * size
            grow = int(max(cfg.roi_margin_px, cfg.roi_margin_frac * size) + 2 * motion)
            roi = (
                max(bu - grow, 0),
                max(bv - grow, 0),
                min(bu + bw + grow, w),
                min(bv + bh + grow, h),
            )
            res = self._run(rgb, roi, tracked=True)
            if res is not None:
                self._since_full += 1
                return self._remember(res)
        res = self._run(rgb, (0, 0, w, h), tracked=False)
        self._since_full = 0
        return self._remember(res)

    def _remember(self, res: VisionResult) -> VisionResult:
        last, new = self._last_bbox, res.bbox if res.valid else None
        if last is None or new is None:
            self._motion = None
        else:  # the largest shift of an edge of the box
            lu, lv, lw, lh = last
            nu, nv, nw, nh = new
            self._motion = max(
                abs(lu - nu), abs(lv - nv), abs(lu + lw - nu - nw), abs(lv + lh - nv - nh)
            )
        self._last_bbox = new
        return res

    def _run(self, rgb, roi, tracked: bool) -> VisionResult | None:
        """Segment ``roi`` (u0, v0, u1, v1); None when a tracking ROI cannot be trusted."""
        cfg = self.config
        h, w = rgb.shape[:2]
        u0, v0, u1, v1 = roi
        seg = self._segment(rgb[v0:v1, u0:u1], (rgb, u0, v0))  # step 1
        bu, bv, bw, bh = cv2.boundingRect(seg)
        if tracked:
            e = cfg.roi_edge_px
            near = (
                bw == 0
                or (u0 > 0 and bu < e)
                or (v0 > 0 and bv < e)
                or (u1 < w and bu + bw > (u1 - u0) - e)
                or (v1 < h and bv + bh > (v1 - v0) - e)
            )
            if near:
                return None
        if bw == 0:
            return VisionResult(Verdict.TARGET_LOST, None, None, 0.0, 0, roi, tracked, (h, w))
        p = self._pad
        a0, b0 = max(bu - p, 0), max(bv - p, 0)
        a1, b1 = min(bu + bw + p, u1 - u0), min(bv + bh + p, v1 - v0)
        # a width of a multiple of 8 (where the ROI allows) lets step 6 read 8 pixels at once
        grow = -(a1 - a0) % 8
        right = min(grow, (u1 - u0) - a1)
        a1 += right
        a0 -= min(grow - right, a0)
        # steps 2, 3: erosion then dilation (3x3), outside the block nothing is in range
        binary = cv2.morphologyEx(seg[b0:b1, a0:a1], cv2.MORPH_OPEN, self._kernel)
        ou, ov = u0 + a0, v0 + b0  # frame coordinates of the processed block
        if not self._gray_is_identity:
            colour = rgb[ov : ov + (b1 - b0), ou : ou + (a1 - a0)]
            segmented = cv2.bitwise_and(colour, colour, mask=binary)
            gray = cv2.transform(segmented, self._gray)  # step 4: mean of R, G, B
            _, binary = cv2.threshold(gray, cfg.gray_threshold, 255, cv2.THRESH_BINARY)  # step 5
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if len(contours) == 1:
            largest, area = 0, cv2.contourArea(contours[0])
            n = int(area > cfg.min_area_px)
        elif contours:
            areas = [cv2.contourArea(c) for c in contours]
            largest = max(range(len(areas)), key=areas.__getitem__)
            area = areas[largest]
            n = sum(a > cfg.min_area_px for a in areas)
        else:
            largest, area, n = -1, 0.0, 0
        bbox = None
        if largest >= 0:
            cu, cv_, cw, ch = cv2.boundingRect(contours[largest])
            bbox = (cu + ou, cv_ + ov, cw, ch)
        if n == 0:
            verdict = Verdict.TARGET_LOST
        elif n > 1:
            verdict = Verdict.SEVERAL_BLOBS
        else:
            m = cfg.border_margin_px
            bu_, bv_, bw_, bh_ = bbox
            inside = bu_ >= m and bv_ >= m and bu_ + bw_ <= w - m and bv_ + bh_ <= h - m
            verdict = Verdict.OK if inside else Verdict.AT_BORDER
        if tracked and verdict is not Verdict.OK:
            return None  # let the full frame decide
        if verdict is not Verdict.OK:
            return VisionResult(verdict, None, bbox, float(area), n, roi, tracked, (h, w))
        if len(contours) > 1:  # keep the target only (holes stay holes)
            only = np.zeros_like(binary)
            cv2.drawContours(only, contours, largest, 255, cv2.FILLED)
            binary = cv2.bitwise_and(binary, only)
        if cfg.light_check and not self._auto:  # unevenly lit: not the marker's mask
            if not mask_lit(rgb, binary, ou, ov, cfg.colour, cfg.plate_colour, cfg.lower,
                            cfg.upper):  # fmt: skip
                if tracked:
                    return None
                return VisionResult(Verdict.TARGET_LOST, None, bbox, float(area), n, roi,
                                    tracked, (h, w))  # fmt: skip
        centre = (u0 + bu + 0.5 * (bw - 1), v0 + bv + 0.5 * (bh - 1))
        moments = None
        if cfg.moments == "coverage":
            moments = self._coverage_moments(rgb, binary, ou, ov)
        if moments is None:
            moments = self._moments(binary, ou, ov, centre)  # step 6
        return VisionResult(
            verdict, moments, bbox, float(area), n, roi, tracked, (h, w), binary, (ou, ov)
        )

    def _segment(self, rgb, context=None) -> np.ndarray:
        """Step 1 on a region: the 0/255 mask of the RGB range, or of ``segmentation="auto"``
        (whose lighting checks read the plate around a blob in ``context`` = (frame, u0, v0),
        the frame the region lies in at (u0, v0))."""
        if not self._auto:
            return cv2.inRange(rgb, self._lower, self._upper)
        cfg = self.config
        return auto_mask(rgb, cfg.colour, cfg.plate_colour, min_pixels=cfg.min_area_px,
                         context=context)  # fmt: skip

    def _moments(self, binary: np.ndarray, ou: int, ov: int, centre) -> Moments:
        """Moments of the 0/255 block ``binary`` at (ou, ov) in the frame (normalized coordinates).

        Those of :func:`~momentvs.moments.mask_moments` (eqs. 2.15-2.16), by the compiled run
        kernel :func:`momentvs.vision.kernels.block_moments` (sums about ``centre``, in pixels),
        or by ``mask_moments`` itself where numba is missing.
        """
        K, cfg = self.intrinsics, self.config
        if self._lens:
            return undistorted_moments(binary, ou, ov, K, cfg.undistort, cfg.order, cfg.pixel,
                                       binary=True)  # fmt: skip
        kernel = _block_moments()
        if kernel is None:  # pragma: no cover - numba is a dependency
            local = Intrinsics(K.fx, K.fy, K.cx - ou, K.cy - ov)
            return mask_moments(binary, local, order=cfg.order, pixel=cfg.pixel)
        hb, wb = binary.shape
        words = binary.view(np.uint64) if wb % 8 == 0 else _NO_WORDS
        out = np.empty((2, cfg.order + 1, cfg.order + 1))
        kernel(
            binary, words, wb, ou, ov, centre[0], centre[1], K.fx, K.fy, K.cx, K.cy,
            cfg.pixel == "point", out,
        )  # fmt: skip
        return Moments(out[0], out[1], cfg.order, False)

    def _coverage_moments(self, rgb, binary: np.ndarray, ou: int, ov: int) -> Moments | None:
        """Moments of the coverage image around ``binary`` (module docstring); None when the
        target and plate colours cannot be told apart (then the binary mask is used)."""
        K, cfg = self.intrinsics, self.config
        h, w = rgb.shape[:2]
        hb, wb = binary.shape
        r = 3  # the ring's distance: the block grows by r where the frame allows
        x0, y0 = max(ou - r, 0), max(ov - r, 0)
        x1, y1 = min(ou + wb + r, w), min(ov + hb + r, h)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        mask[ov - y0 : ov - y0 + hb, ou - x0 : ou - x0 + wb] = binary
        colour = rgb[y0:y1, x0:x1]
        inner = cv2.erode(mask, _BAND)
        outer = cv2.dilate(mask, _BAND)
        ring = cv2.subtract(cv2.dilate(mask, _RING), outer)
        kernel = None if self._lens else _coverage_kernel()
        if kernel is not None:  # one compiled pass; the numpy lines below are its reference
            out = np.empty((2, cfg.order + 1, cfg.order + 1))
            centre = (x0 + 0.5 * (x1 - x0 - 1), y0 + 0.5 * (y1 - y0 - 1))
            ok = kernel(
                colour, inner, outer, ring, x0, y0, centre[0], centre[1], K.fx, K.fy, K.cx, K.cy,
                cfg.pixel == "point", self._spread, out,
            )  # fmt: skip
            return Moments(out[0], out[1], cfg.order, False) if ok else None
        if not (cv2.countNonZero(inner) and cv2.countNonZero(ring)):
            return None
        t, p = (_colour_model(colour, m, self._spread) for m in (inner, ring))
        d = t[0] - p[0]
        dd = float(d @ d)
        if dd < 100.0:  # under 10 levels of contrast: a colour share means nothing
            return None
        # share = (c - p).d / |d|^2 with the local models of t and p (the mean colours where
        # they come within 10 levels of each other), clipped to [0, 1]
        vv, uu = np.mgrid[0 : y1 - y0, 0 : x1 - x0]
        tl, pl = _colour_at(t, uu, vv), _colour_at(p, uu, vv)
        dl = tl - pl
        ld = np.einsum("...k,...k->...", dl, dl)
        c = colour.astype(float)
        near = ld < 100.0
        dl[near], pl[near], ld[near] = d, p[0], dd
        share = (np.einsum("...k,...k->...", c - pl, dl) / ld).astype(np.float32)
        np.clip(share, 0.0, 1.0, out=share)
        weights = cv2.multiply(share, outer, scale=1.0 / 255.0, dtype=cv2.CV_32F)
        weights = cv2.max(weights, cv2.multiply(inner, 1.0 / 255.0, dtype=cv2.CV_32F))
        if self._lens:
            return undistorted_moments(weights, x0, y0, K, cfg.undistort, cfg.order, cfg.pixel)
        local = Intrinsics(K.fx, K.fy, K.cx - x0, K.cy - y0)
        return coverage_moments(weights, local, order=cfg.order, pixel=cfg.pixel)

    def stages(self, rgb) -> dict[str, np.ndarray]:
        """The intermediate images of thesis Fig. 3.2 on the full frame (for inspection).

        Keys: ``original``, ``segmented`` (colour, out-of-range pixels black), ``eroded``,
        ``dilated``, ``gray``, ``thresholded`` (uint8 0/255).
        """
        rgb = self._check(rgb)
        seg = self._segment(rgb)
        eroded = cv2.erode(seg, self._kernel)
        dilated = cv2.dilate(eroded, self._kernel)
        segmented = cv2.bitwise_and(rgb, rgb, mask=seg)
        gray = cv2.transform(cv2.bitwise_and(rgb, rgb, mask=dilated), self._gray)
        _, binary = cv2.threshold(gray, self.config.gray_threshold, 255, cv2.THRESH_BINARY)
        return {
            "original": rgb,
            "segmented": segmented,
            "eroded": cv2.bitwise_and(rgb, rgb, mask=eroded),
            "dilated": cv2.bitwise_and(rgb, rgb, mask=dilated),
            "gray": gray,
            "thresholded": binary,
        }
