"""RGB frames of a planar target seen by a pinhole camera, and their exact moments (thesis 3.2).

The thesis renders the lab scene with RoboDK (Fig. 3.3) and processes the frames with the
pipeline of Section 3.1.5. This module replaces RoboDK with a small, exact renderer of the one
thing that matters: a planar silhouette on a plate lying on a table.

* A plane maps to a plane under perspective, so the outline vertices are projected exactly
  (``x = X/Z, y = Y/Z``, eq. 2.8) and the image of the silhouette is the polygon through them.
* The silhouette is rasterized with *exact* area coverage: each pixel's value is the fraction
  of its square inside the projected polygon (signed-area accumulation along rows), and the
  colour is the linear blend of plate and silhouette colours. Thresholding at half coverage (the
  midpoint RGB range of :func:`~momentvs.sim.targets.segmentation_range`) then gives the mask
  whose moments converge to those of the polygon.
* Only the plate's bounding box is redrawn; the table background is cached, and the realistic
  profile's noise comes from precomputed tiles.
* :func:`momentvs.sim.truth.exact_moments` gives the ground truth, no pixels: Green's theorem
  on the projected outline and the plane (A, B, C) of eq. 2.29.

Frames are RGB ``uint8`` arrays of shape ``(H, W, 3)``. Pixel ``(u, v)`` covers the square
``[u - 1/2, u + 1/2] x [v - 1/2, v + 1/2]`` (pixel centres on integers, as OpenCV).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from momentvs.camera import Intrinsics, camera_preset
from momentvs.compiled import lazy_kernel
from momentvs.errors import InputError
from momentvs.geometry import pose_from_thesis
from momentvs.setup.lab import TARGET_POSE
from momentvs.sim.truth import camera_from_target, check_transform, resolve_target

__all__ = [
    "DEFAULT_TABLE_COLOUR",
    "PROFILES",
    "Profile",
    "Renderer",
    "coverage",
    "render_frame",
    "with_profile",
]

DEFAULT_TABLE_COLOUR = (70, 72, 78)
_NEAR = 1e-3  # metres: geometry closer to the camera plane than this is clipped / rejected
_SHARES = np.arange(256)[:, None] / 255.0  # the colour map's coverage levels
_EYE4 = np.eye(4)
_EYE4.flags.writeable = False
_TARGET = TARGET_POSE.copy()  # a private copy: checked once, here
_TARGET.flags.writeable = False


def _resolve_intrinsics(intrinsics) -> Intrinsics:
    if isinstance(intrinsics, Intrinsics):
        if intrinsics.width is None or intrinsics.height is None:
            raise InputError("rendering needs intrinsics with width and height")
        return intrinsics
    if isinstance(intrinsics, str):
        return camera_preset(intrinsics)
    raise InputError("intrinsics must be an Intrinsics instance or a preset name")


# ---------------------------------------------------------------------------------------------
# Exact-coverage rasterization


def coverage(uv, box: tuple[int, int, int, int]) -> np.ndarray:
    """Exact area coverage of the pixels of ``box`` by the polygon ``uv`` (pixel coordinates).

    Parameters
    ----------
    uv : array (V, 2)
        Simple polygon, pixel coordinates (pixel centres on integers), either orientation.
    box : (u0, v0, u1, v1)
        Pixel columns u0..u1-1 and rows v0..v1-1 to rasterize.

    Returns
    -------
    ndarray (v1 - v0, u1 - u0), float64 in [0, 1]
        The fraction of each pixel's unit square inside the polygon. Every edge is cut at the
        pixel grid lines; each piece inside a cell adds its height times the covered fraction of
        the cell to an accumulation buffer whose running sum along the row is the coverage (the
        signed-area scheme of font rasterizers, vectorized over edge pieces).
    """
    u0, v0, u1, v1 = box
    if u1 <= u0 or v1 <= v0:
        return np.zeros((max(v1 - v0, 0), max(u1 - u0, 0)))
    cov = np.abs(_coverage_sums(uv, box))
    return np.minimum(cov, 1.0, out=cov)


def _pieces(uv, box):
    """Cut the polygon's edges at the pixel grid lines inside ``box``.

    Returns, for every piece inside a cell of the box's rows, its row, column (clamped to 0 for
    pieces left of the box), signed height ``dy`` and mean x offset ``fx`` within its cell.
    """
    u0, v0, u1, v1 = box
    w, h = u1 - u0, v1 - v0
    p = np.asarray(uv, dtype=float) + (0.5 - u0, 0.5 - v0)  # cell (c, r) covers [c, c+1)
    n = len(p)
    q = np.concatenate([p[1:], p[:1]])
    d = q - p
    # crossings of the grid lines x = k (k = 0..w) and y = k (k = 0..h) strictly inside edges
    pt, dt = p.T.ravel(), d.T.ravel()  # index axis * n + edge
    lo = np.minimum(p, q).T.ravel()
    hi = np.maximum(p, q).T.ravel()
    size = np.repeat([w, h], n)
    k_lo = np.maximum(np.floor(lo) + 1.0, 0.0)
    k_hi = np.minimum(np.ceil(hi) - 1.0, size)
    counts = np.maximum(k_hi - k_lo + 1.0, 0.0).astype(np.int64)
    ends = np.cumsum(counts)
    total = int(ends[-1])
    which = np.repeat(np.arange(2 * n), counts)
    k = k_lo[which] + (np.arange(total) - (ends - counts)[which])
    t_cross = (k - pt[which]) / dt[which]
    edge = np.arange(n) * 2.0
    key = np.sort(np.concatenate([edge, edge + 1.0, (which % n) * 2.0 + t_cross]))
    e = (key * 0.5).astype(np.int64)  # per edge, its split parameters in increasing order
    t = key - 2.0 * e
    i = np.flatnonzero(e[1:] == e[:-1])
    ta, tb = t[i], t[i + 1]
    g = np.concatenate([p, d], axis=1)[e[i]]
    tm = 0.5 * (ta + tb)
    mx = g[:, 0] + tm * g[:, 2]
    my = g[:, 1] + tm * g[:, 3]
    dy = (tb - ta) * g[:, 3]
    row = (my + 1.0).astype(np.int64) - 1  # floor for my > -1; below that, negative anyway
    col = (mx + 1.0).astype(np.int64) - 1
    keep = (row >= 0) & (row < h) & (col < w)
    row, col, dy, mx = row[keep], col[keep], dy[keep], mx[keep]
    left = col < 0  # pieces left of the box cover whole rows of it
    fx = np.where(left, 0.0, mx - col)
    col = np.maximum(col, 0)
    return row, col, dy, fx


def _pieces_inside(uv, box):
    """:func:`_pieces` for a polygon inside the pixels of ``box`` (nothing to clip).

    The same pieces, found with fewer numpy steps: every edge is split where it crosses the
    grid lines, all split points (vertices and crossings) are ordered along the outline by
    ``edge + t``, and consecutive ones bound a piece inside one cell.
    """
    u0, v0 = box[0], box[1]
    p = uv.T - np.array([[u0 - 0.5], [v0 - 0.5]])  # (2, n): cell (c, r) covers [c, c+1)
    n = p.shape[1]
    q = np.concatenate([p[:, 1:], p[:, :1]], axis=1)
    d = q - p
    fp, fq = np.floor(p), np.floor(q)
    counts = np.abs(fq - fp).astype(np.int64).ravel()  # grid lines crossed, per axis and edge
    ends = np.cumsum(counts)
    edge = np.arange(n, dtype=float)
    groups = np.empty((2, n, 6))  # per axis and edge: what its crossings need
    groups[..., 0] = np.minimum(fp, fq) + 1.0 - (ends - counts).reshape(2, n)
    groups[..., 1], groups[..., 2] = p, d
    groups[..., 3], groups[..., 4] = p[::-1], d[::-1]
    groups[..., 5] = edge
    g = np.repeat(groups.reshape(2 * n, 6), counts, axis=0)
    k = g[:, 0] + np.arange(len(g))  # the grid line crossed (x = k first, then y = k)
    t = (k - g[:, 1]) / g[:, 2]
    other = g[:, 3] + t * g[:, 4]
    nx = int(ends[n - 1])
    # the closed path of split points: vertices, crossings, vertex 0 again, ordered by edge + t
    # (equal keys mean the same point; a stable sort is fastest on these sorted runs)
    order = np.argsort(np.concatenate([edge, g[:, 5] + t, (float(n),)]), kind="stable")
    x0, y0 = p[:, :1]
    xy = np.concatenate([p[0], k[:nx], other[nx:], x0, p[1], other[:nx], k[nx:], y0])
    pts = xy.reshape(2, -1).take(order, axis=1)
    mid = (pts[:, 1:] + pts[:, :-1]) * 0.5
    dy = pts[1, 1:] - pts[1, :-1]
    col, row = mid.astype(np.int64)  # floor: every piece lies inside the box
    return row, col, dy, mid[0] - col


def _coverage_sums(uv, box, depth=cv2.CV_64F, pieces=_pieces) -> np.ndarray:
    """Signed coverage of ``box`` as a view (h, w) into a 2-D prefix sum (``cv2.integral``).

    Each piece adds ``dy (1 - fx)`` to its cell and ``dy fx`` to the next cell of its row; the
    coverage is the running sum along the row. Entering every value once more, negated, in the
    row below turns that row-wise running sum into a 2-D prefix sum, which OpenCV computes in
    one vectorized pass.
    """
    u0, v0, u1, v1 = box
    w, h = u1 - u0, v1 - v0
    row, col, dy, fx = pieces(uv, box)
    stride = w + 1
    k = row * stride + col
    a = dy * (1.0 - fx)
    b = dy * fx
    keys = (k + np.array([[0], [1], [stride], [stride + 1]])).ravel()
    ab = np.concatenate([a, b])
    vals = np.concatenate([ab, -ab])
    acc = np.bincount(keys, weights=vals, minlength=(h + 1) * stride)
    acc = acc.astype(np.float64 if depth == cv2.CV_64F else np.float32, copy=False)
    prefix = cv2.integral(acc.reshape(h + 1, stride), sdepth=depth)
    return prefix[1 : h + 1, 1 : w + 1]


def _coverage8(uv, box, bounds) -> np.ndarray:
    """Coverage of ``box`` as uint8 0..255 (rounded, saturated; float32 sums suffice).

    ``bounds`` (x0, y0, x1, y1) of ``uv`` tell whether the polygon lies inside the pixels of
    the box, so that no piece needs clipping (:func:`_pieces_inside`).
    """
    x0, y0, x1, y1 = bounds
    u0, v0, u1, v1 = box
    inside = x0 >= u0 - 0.5 and y0 >= v0 - 0.5 and x1 < u1 - 0.5 and y1 < v1 - 0.5
    pieces = _pieces_inside if inside else _pieces
    return cv2.convertScaleAbs(_coverage_sums(uv, box, cv2.CV_32F, pieces), alpha=255.0)


_KERNELS: list = []


def _kernels():
    """The compiled kernels of :mod:`momentvs.sim.raster`, or None without numba (numpy path).

    Imported on the first frame: importing the renderer does not import numba.
    """
    return lazy_kernel(_KERNELS, "momentvs.sim.raster")


def _clip_near(pts: np.ndarray) -> np.ndarray:
    """Clip a convex-or-not polygon (P, 3) in the camera frame to Z >= near (Sutherland-Hodgman)."""
    out = []
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        ina, inb = a[2] >= _NEAR, b[2] >= _NEAR
        if ina:
            out.append(a)
        if ina != inb:
            s = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def _bounds(uv: np.ndarray) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1): the extent of the points ``uv`` (V, 2), as plain floats."""
    (x0, y0), (x1, y1) = uv.min(axis=0).tolist(), uv.max(axis=0).tolist()
    return x0, y0, x1, y1


_DETAIL_PX = 16  # realistic frames: fresh noise this far around the silhouette's box


def _is_convex(poly: np.ndarray) -> bool:
    """Whether the polygon (V, 2) is convex (all turns the same way)."""
    d = np.roll(poly, -1, axis=0) - poly
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross > 0) or np.all(cross < 0))


def _int_boxes(boxes: np.ndarray) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The two boxes (u0, v0, u1, v1) of :func:`momentvs.sim.raster.project`, as Python ints."""
    b = boxes.tolist()
    return tuple(b[:4]), tuple(b[4:])


def _box(bounds, width: int, height: int, pad: int) -> tuple[int, int, int, int]:
    """Pixels (u0, v0, u1, v1) whose squares meet the ``bounds``, grown by ``pad``, clipped."""
    x0, y0, x1, y1 = bounds
    return (
        max(math.floor(x0 + 0.5) - pad, 0),
        max(math.floor(y0 + 0.5) - pad, 0),
        min(math.floor(x1 + 0.5) + 1 + pad, width),
        min(math.floor(y1 + 0.5) + 1 + pad, height),
    )


# ---------------------------------------------------------------------------------------------
# Profiles and the renderer


@dataclass(frozen=True)
class Profile:
    """How far a rendered frame departs from the ideal one (all zero: ``clean``).

    Attributes
    ----------
    gradient : float
        Peak relative change of a linear lighting gradient across the frame.
    vignette : float
        Relative darkening at the frame corners.
    colour_jitter : float
        Standard deviation (levels) of a per-frame offset of each colour channel.
    noise_sigma : float
        Standard deviation (levels) of Gaussian sensor noise, per pixel and channel.
    blur_sigma : float
        Gaussian blur of the target region (pixels); 0 for none.
    jitter_m, jitter_rad : float
        Standard deviation of a per-frame pose perturbation (translation, rotation).
    """

    name: str = "custom"
    gradient: float = 0.0
    vignette: float = 0.0
    colour_jitter: float = 0.0
    noise_sigma: float = 0.0
    blur_sigma: float = 0.0
    jitter_m: float = 0.0
    jitter_rad: float = 0.0


PROFILES: dict[str, Profile] = {
    "clean": Profile("clean"),
    "realistic": Profile(
        "realistic",
        gradient=0.08,
        vignette=0.06,
        colour_jitter=3.0,
        noise_sigma=2.5,
        blur_sigma=0.6,
        jitter_m=0.0001,
        jitter_rad=np.radians(0.03),
    ),
}


def _resolve_profile(profile) -> Profile:
    if isinstance(profile, Profile):
        return profile
    try:
        return PROFILES[str(profile)]
    except KeyError:
        raise InputError(
            f"unknown profile {profile!r}; known profiles: {', '.join(PROFILES)}"
        ) from None


class Renderer:
    """Renders RGB frames of one target on its plate on a table (thesis 3.2, Fig. 3.3).

    Parameters
    ----------
    target : Target or str
        A :class:`~momentvs.sim.targets.Target` or a name/path for :func:`load_target`.
    intrinsics : Intrinsics or str
        Camera (with ``width`` and ``height``) or a preset name, e.g. ``"d415-640x480"``.
    profile : "clean", "realistic" or Profile
    seed : int, optional
        Seeds the profile's random effects; the sequence of frames is reproducible.
    table_colour : (r, g, b)

    Notes
    -----
    Pose jitter, colour jitter and sensor noise are drawn anew for every frame from the
    renderer's generator (so :func:`exact_moments` describes the un-jittered pose). The table
    is uniform, so the cached background is one array; in the realistic profile it is shaded
    and noisy (a few cached noisy copies), and the redrawn region (the plate's bounding box)
    is blurred, shaded and gets fresh noise from a precomputed tile at a random offset.
    """

    def __init__(
        self,
        target="pin",
        intrinsics="d415-640x480",
        profile="clean",
        seed: int | None = None,
        table_colour=DEFAULT_TABLE_COLOUR,
    ):
        self.target = resolve_target(target)
        self.intrinsics = _resolve_intrinsics(intrinsics)
        self.profile = _resolve_profile(profile)
        self.rng = np.random.default_rng(seed)
        self.table_colour = tuple(int(c) for c in table_colour)
        w, h = self.intrinsics.width, self.intrinsics.height
        self.shape = (h, w, 3)
        pr = self.profile
        self._realistic = any(
            (pr.gradient, pr.vignette, pr.colour_jitter, pr.noise_sigma, pr.blur_sigma)
        )
        if pr.gradient or pr.vignette:
            uu = (np.arange(w) - w / 2) / w
            vv = (np.arange(h) - h / 2) / h
            direction = self.rng.uniform(0, 2 * np.pi)
            g = (
                pr.gradient
                * 2
                * (np.cos(direction) * uu[None, :] + np.sin(direction) * vv[:, None])
            )
            r2 = (uu[None, :] ** 2 + vv[:, None] ** 2) / 0.5
            gain = 1.0 + g - pr.vignette * r2
            self._gain = np.repeat(gain[:, :, None], 3, axis=2).astype(np.float32)
        else:
            self._gain = None
        base = np.empty(self.shape, np.uint8)
        base[:] = self.table_colour
        if self._gain is not None:
            self._gain8 = np.rint(self._gain * 128.0).clip(0, 255).astype(np.uint8)
            base = cv2.multiply(base, self._gain8, scale=1.0 / 128.0)
        if pr.noise_sigma:
            pad = 64
            noise = np.rint(self.rng.normal(0, pr.noise_sigma, (h + pad, w + pad, 3)))
            noise = noise.clip(-255, 255)
            self._noise_pos = np.maximum(noise, 0).astype(np.uint8)
            self._noise_neg = np.maximum(-noise, 0).astype(np.uint8)
            self._backgrounds = []
            for _ in range(4):
                bg = base.copy()
                self._add_noise(bg, 0, 0, *self._noise_offset())
                self._backgrounds.append(bg)
        else:
            self._noise_pos = None
            self._backgrounds = [base]
        self._lut_cache: dict = {}
        self._raster = None  # the rasterizer's accumulator and flags (zero between frames)
        self._out_views = (None, None, None)
        self._uv = self._puv = None  # the projection kernel's outputs
        self._span_buf = None  # the plate's pixel spans, a row each
        self._plates = None  # realistic: the shaded, noisy plate over the frame (built lazily)
        self._dirty = None  # (buffer, background variant, box) the last frame drew into
        self.last_box = None  # the last frame's silhouette box: a hint for the pipeline's ROI
        self._plate_convex = _is_convex(self.target.plate)
        # silhouette then plate vertices, homogeneous in the target frame: (X, Y, 0, 1)
        both = np.concatenate([self.target.outline, self.target.plate])
        self._points_h = np.column_stack([both, np.zeros(len(both)), np.ones(len(both))])
        self._n_outline = len(self.target.outline)
        self._K = self.intrinsics.matrix

    @property
    def draws_random(self) -> bool:
        """Whether a frame draws random numbers (pose, colour jitter, noise, background)."""
        pr = self.profile
        return bool(pr.jitter_m or pr.jitter_rad or pr.colour_jitter or pr.noise_sigma
                    or len(self._backgrounds) > 1)  # fmt: skip

    def _raster_buffers(self):
        """Accumulator (H, W + 1), touched-cell flags (H, W + 1 rounded up to 8) and the flags
        as uint64 words, for :func:`momentvs.sim.raster.draw` (kept zero between frames)."""
        if self._raster is None:
            h, w = self.shape[:2]
            flags = np.zeros((h, (w + 8) // 8 * 8), np.uint8)
            self._raster = (np.zeros((h, w + 1)), flags, flags.view(np.uint64))
        return self._raster

    def _views(self, out: np.ndarray):
        """The C-contiguous frame ``out`` flat (bytes) and as uint64 words (the same memory)."""
        last, flat, words = self._out_views
        if last is not out:
            flat = out.reshape(-1)
            words = flat[: flat.size // 8 * 8].view(np.uint64)
            self._out_views = (out, flat, words)
        return flat, words

    def _noise_offset(self) -> list[int]:
        """A random offset (dv, du) into the noise tiles."""
        return self.rng.integers(0, self._noise_pos.shape[0] - self.shape[0], 2).tolist()

    def _add_noise(self, region: np.ndarray, v0: int, u0: int, dv: int, du: int) -> None:
        """Add the signed noise tile at offset (v0 + dv, u0 + du) to ``region``, saturated."""
        h, w = region.shape[:2]
        sl = (slice(v0 + dv, v0 + dv + h), slice(u0 + du, u0 + du + w))
        cv2.add(region, self._noise_pos[sl], dst=region)
        cv2.subtract(region, self._noise_neg[sl], dst=region)

    def _shade(self, out: np.ndarray, box) -> None:
        """Lighting and fresh sensor noise (the tile at a random offset) on ``box`` of ``out``,
        in place (saturated)."""
        u0, v0, u1, v1 = box
        region = out[v0:v1, u0:u1]
        if self._gain is not None:
            cv2.multiply(region, self._gain8[v0:v1, u0:u1], dst=region, scale=1.0 / 128.0)
        if self._noise_pos is not None:
            self._add_noise(region, v0, u0, *self._noise_offset())

    def _lut(self, colour_a, colour_b) -> np.ndarray:
        """Colour map (256, 1, 3): ``colour_a`` blended to ``colour_b`` at coverage k/255."""
        key = (colour_a, colour_b)
        lut = self._lut_cache.get(key)
        if lut is None:
            a = np.array(colour_a, float)
            lut = np.rint(_SHARES * (np.array(colour_b, float) - a) + a).astype(np.uint8)
            if len(self._lut_cache) > 4096:  # colour jitter: a few thousand pairs
                self._lut_cache.clear()
            self._lut_cache[key] = lut = lut.reshape(256, 1, 3)
        return lut

    def _jitter(self) -> np.ndarray:
        """This frame's perturbation J of the target frame (T -> T J; identity when clean)."""
        pr = self.profile
        if not (pr.jitter_m or pr.jitter_rad):
            return _EYE4
        rx, ry, rz = self.rng.normal(0, pr.jitter_rad, 3).tolist()
        tvec = self.rng.normal(0, pr.jitter_m, 3).tolist()
        return _rodrigues(rx, ry, rz, tvec)

    def render(
        self,
        T_cam_target=None,
        *,
        camera_pose=None,
        target_pose=None,
        out: np.ndarray | None = None,
        incremental: bool = False,
        clip_margin: int | None = None,
    ) -> np.ndarray:
        """Render one RGB frame (H, W, 3) uint8.

        Give either ``T_cam_target`` (target frame in the camera frame) or ``camera_pose``
        (camera in the base frame, SI 4x4) with ``target_pose`` (target in the base frame,
        default :data:`~momentvs.setup.lab.TARGET_POSE`). ``out`` reuses a frame buffer.
        ``incremental``:
        ``out`` still holds this renderer's previous frame, unchanged, so only the region that
        frame drew (its plate's box) is reset to the background instead of the whole frame;
        the result is the same frame (tested). ``clip_margin``: draw only the silhouette's box
        grown by this many pixels (at least the blur's reach), where only that region will be
        read (data sets, with the pipeline's ``hint``); its pixels are those of the full frame
        (tested) and the rest of ``out`` is left as it was. ``last_clip`` is then that box, or
        None when the frame was drawn whole (a plate that is not convex, far out of view or not
        drawn, no silhouette in the frame).

        Raises InputError if the silhouette is behind the camera. The plate is clipped at the
        camera plane; a target outside the field of view gives a frame of plate and table.
        """
        if T_cam_target is None:
            if camera_pose is None:
                raise InputError("give T_cam_target or camera_pose")
            C = check_transform(camera_pose, "camera pose")
            B = _TARGET if target_pose is None else check_transform(target_pose, "target pose")
        else:
            if camera_pose is not None or target_pose is not None:
                raise InputError("give T_cam_target or camera_pose/target_pose, not both")
            C, B = _EYE4, check_transform(T_cam_target, "T_cam_target")
        J = self._jitter()
        h, w = self.shape[:2]
        pr = self.profile
        if out is None:
            out = np.empty(self.shape, np.uint8)
        elif out.shape != self.shape or out.dtype != np.uint8:
            raise InputError(f"out must be a uint8 array of shape {self.shape}")
        bgs = self._backgrounds
        self._variant = int(self.rng.integers(len(bgs))) if len(bgs) > 1 else 0
        self.last_box = self.last_clip = None
        blur_pad = math.ceil(3 * pr.blur_sigma) + 1 if pr.blur_sigma else 0

        # project with P = K [R | t]: the third coordinate is the depth
        kern = _kernels()
        fast = kern is not None and out.flags.c_contiguous
        n = self._n_outline
        if fast:
            if self._uv is None:
                m = len(self._points_h) - n
                self._uv = np.empty((n, 2))
                self._puv = np.empty((2 * m, 2))
                self._boxes = np.empty(8, np.int64)
            ok, k, far = kern.project(
                self._points_h, n, self._K, C, B, J, _NEAR, w, h, blur_pad,
                self._uv, self._puv, self._boxes,
            )  # fmt: skip
            uv, puv = self._uv, self._puv[:k]
            if ok:
                tbox, pbox = _int_boxes(self._boxes)
        else:
            T = (B if C is _EYE4 else camera_from_target(C, B)) @ J
            uvw = self._points_h @ (self._K @ T[:3]).T
            ok = uvw[:n, 2].min() > _NEAR
            if ok:
                uv = uvw[:n, :2] / uvw[:n, 2:]
                plate3 = uvw[n:]
                if plate3[:, 2].min() < _NEAR:
                    plate3 = _clip_near(plate3)  # clipping commutes with the linear map K
                puv = plate3[:, :2] / plate3[:, 2:]
                tbox = _box(_bounds(uv), w, h, 1)
                if len(puv):
                    pb = _bounds(puv)
                    lims = (w, h, w, h)
                    clipped = [min(max(b, -1.0), lim) for b, lim in zip(pb, lims, strict=True)]
                    pbox = _box(clipped, w, h, 1 + blur_pad)
                    guard = 4.0 * max(w, h)
                    far = min(pb) < -guard or max(pb) > guard
        if not ok:
            raise InputError(
                "the target is behind the camera (or crosses its plane): cannot render"
            )
        self.last_box = tbox  # the silhouette's pixel box (u0, v0, u1, v1), clipped to the frame
        if pr.colour_jitter:
            dc = self.rng.normal(0, pr.colour_jitter, 3).tolist()
            colour = _jittered(self.target.colour, dc)
            plate_colour = _jittered(self.target.plate_colour, dc)
        else:
            colour, plate_colour = self.target.colour, self.target.plate_colour
        drawn = len(puv) >= 3 and pbox[2] > pbox[0] and pbox[3] > pbox[1]
        clippable = fast and drawn and not far and self._plate_convex and _nonempty(tbox)
        if clip_margin is not None and clippable:
            g = max(int(clip_margin), blur_pad)
            clip = (max(tbox[0] - g, 0), max(tbox[1] - g, 0), min(tbox[2] + g, w),
                    min(tbox[3] + g, h))  # fmt: skip
            self._dirty = None  # out no longer holds a whole frame
            self.last_clip = clip
            if kern.box_inside(puv, len(puv), np.array(clip)):
                self._render_region(out, kern, uv, tbox, clip, blur_pad, colour, plate_colour)
            else:
                self._render_clipped(out, kern, uv, puv, pbox, tbox, clip, blur_pad, colour,
                                     plate_colour)  # fmt: skip
            return out
        last = self._dirty
        if incremental and last is not None and last[0] is out and last[1] == self._variant:
            u0, v0, u1, v1 = last[2]
            if u1 > u0 and v1 > v0:
                np.copyto(out[v0:v1, u0:u1], bgs[self._variant][v0:v1, u0:u1])
        else:
            np.copyto(out, bgs[self._variant])
        # everything drawn below lies in the plate's box and the silhouette's
        self._dirty = (out, self._variant, _union_box(pbox, tbox) if len(puv) else (0, 0, 0, 0))
        # a plane has two sides: a target seen from below the table is drawn as well
        if not drawn:
            return out
        if fast and self._realistic and self._plate_convex and tbox[2] > tbox[0]:
            g = blur_pad + _DETAIL_PX
            detail = (
                max(tbox[0] - g, 0), max(tbox[1] - g, 0), min(tbox[2] + g, w), min(tbox[3] + g, h)
            )  # fmt: skip
            if kern.box_inside(puv, len(puv), np.array(detail)):
                self._render_detail(out, kern, uv, puv, pbox, tbox, detail, blur_pad, colour,
                                    plate_colour)  # fmt: skip
                return out
        # plate: the pixels whose centres it covers (a convex plate; its edge is not measured)
        if self._plate_convex:
            self._fill_plate(out, kern if fast else None, puv, pbox, plate_colour)
        # other plates: OpenCV's polygon fill (anti-aliased when realistic)
        elif far:
            guard = 4.0 * max(w, h)
            puv_fill = _clip_box(puv, -guard, guard)
            fill_pts = np.rint(puv_fill * 4).astype(np.int32) if len(puv_fill) >= 3 else None
        else:
            fill_pts = np.rint(puv * 4).astype(np.int32)
        if not self._plate_convex and fill_pts is not None:
            line = cv2.LINE_AA if self._realistic else cv2.LINE_8
            cv2.fillPoly(out, [fill_pts], plate_colour, line, shift=2)
        # silhouette: exact coverage, blended linearly between plate and silhouette colours
        if tbox[2] > tbox[0] and tbox[3] > tbox[1]:
            lut = self._lut(plate_colour, colour)
            if fast:
                kern.draw(uv, *tbox, *self._raster_buffers(), lut[:, 0], *self._views(out))
            else:
                cov8 = _coverage8(uv, tbox, _bounds(uv))
                region = out[tbox[1] : tbox[3], tbox[0] : tbox[2]]
                cv2.copyTo(cv2.applyColorMap(cov8, lut), cov8, region)
        if self._realistic:
            self._degrade(out, pbox, tbox, blur_pad)
        return out

    def _plate_images(self) -> tuple[list, list]:
        """The plate colour over the whole frame, shaded and noisy like the backgrounds (one per
        background), flat and as words: the realistic frames copy their plate from it."""
        if self._plates is None:
            h, w = self.shape[:2]
            pr = self.profile
            flats, words = [], []
            for i in range(len(self._backgrounds)):
                img = np.empty(self.shape, np.uint8)
                img[:] = self.target.plate_colour
                if self._gain is not None:
                    cv2.multiply(img, self._gain8, dst=img, scale=1.0 / 128.0)
                if pr.noise_sigma:  # fixed, distinct offsets into the noise tile
                    pad = self._noise_pos.shape[0] - h
                    dv, du = (17 * i + 5) % pad, (29 * i + 11) % pad
                    self._add_noise(img, 0, 0, dv, du)
                flat = img.reshape(-1)
                flats.append(flat)
                words.append(flat[: flat.size // 8 * 8].view(np.uint64))
            self._plates = (flats, words)
        return self._plates

    def _render_detail(self, out, kern, uv, puv, pbox, tbox, detail, pad, colour,
                       plate_colour) -> None:  # fmt: skip
        """Realistic frame, rendering only what matters: the plate is copied from a cached
        shaded, noisy plate image (the pixels whose centres it covers); the region ``detail`` around
        the silhouette, which lies inside the plate, is drawn afresh as the whole plate was:
        uniform plate, silhouette, blur, lighting and new sensor noise."""
        flats, words = self._plate_images()
        i = self._variant
        self._fill_plate(out, kern, puv, pbox, None, src=(flats[i], words[i]))
        self._render_region(out, kern, uv, tbox, detail, pad, colour, plate_colour)

    def _render_region(self, out, kern, uv, tbox, region, pad, colour, plate_colour) -> None:
        """The box ``region``, which lies inside the plate and holds the silhouette's box
        ``tbox`` grown by ``pad``, drawn as the whole frame draws it: uniform plate,
        silhouette, and when realistic blur, lighting and sensor noise."""
        kern.fill_rect(*region, *plate_colour, *self._views(out), self.shape[1])
        lut = self._lut(plate_colour, colour)[:, 0]
        kern.draw(uv, *tbox, *self._raster_buffers(), lut, *self._views(out))
        pr = self.profile
        if pr.blur_sigma:
            a0, b0 = max(tbox[0] - pad, 0), max(tbox[1] - pad, 0)
            a1, b1 = min(tbox[2] + pad, out.shape[1]), min(tbox[3] + pad, out.shape[0])
            near = out[b0:b1, a0:a1]
            cv2.GaussianBlur(near, (0, 0), pr.blur_sigma, dst=near)
        if self._realistic:
            self._shade(out, region)

    def _render_clipped(self, out, kern, uv, puv, pbox, tbox, clip, pad, colour, plate_colour):
        """The box ``clip`` drawn as the whole frame draws it where the box crosses the plate's
        edge: background, plate, silhouette, degradation."""
        u0, v0, u1, v1 = clip
        np.copyto(out[v0:v1, u0:u1], self._backgrounds[self._variant][v0:v1, u0:u1])
        box = (max(pbox[0], u0), max(pbox[1], v0), min(pbox[2], u1), min(pbox[3], v1))
        self._fill_plate(out, kern, puv, box, plate_colour)
        lut = self._lut(plate_colour, colour)[:, 0]
        kern.draw(uv, *tbox, *self._raster_buffers(), lut, *self._views(out))
        if self._realistic:
            self._degrade(out, box, tbox, pad)

    def _spans(self, kern, puv, box) -> np.ndarray:
        """:func:`momentvs.sim.raster.convex_spans` of the plate ``puv`` on ``box`` (numpy
        where ``kern`` is None)."""
        u0, v0, u1, v1 = box
        if kern is None:
            return _convex_spans(puv, box)
        if self._span_buf is None:
            self._span_buf = np.empty((self.shape[0], 2), np.int64)
        spans = self._span_buf[: max(v1 - v0, 0)]
        kern.convex_spans(puv, len(puv), u0, v0, u1, v1, spans)
        return spans

    def _fill_plate(self, out, kern, puv, box, colour, src=None) -> None:
        """The pixels of ``box`` whose centres the convex plate ``puv`` covers, set to
        ``colour`` or copied from the frame-sized image ``src`` (flat, words)."""
        if not _nonempty(box):
            return
        spans = self._spans(kern, puv, box)
        if kern is None:
            for r, (a, b) in enumerate(spans.tolist()):
                out[box[1] + r, a:b] = colour
        elif src is None:
            kern.fill_spans(spans, box[1], *colour, *self._views(out), self.shape[1])
        else:
            kern.copy_spans(spans, box[1], *src, *self._views(out), self.shape[1])

    def _degrade(self, out: np.ndarray, box, detail, pad: int) -> None:
        """Blur, lighting and sensor noise on the redrawn region ``box`` (the rest is cached).

        The blur only changes the image near edges: it is applied to the silhouette's box
        ``detail`` grown by ``pad`` (the plate around it is uniform there; the plate's own edge
        is anti-aliased by its fill).
        """
        pr = self.profile
        if pr.blur_sigma and detail[2] > detail[0] and detail[3] > detail[1]:
            h, w = self.shape[:2]
            a0, b0 = max(detail[0] - pad, 0), max(detail[1] - pad, 0)
            a1, b1 = min(detail[2] + pad, w), min(detail[3] + pad, h)
            region = out[b0:b1, a0:a1]
            cv2.GaussianBlur(region, (0, 0), pr.blur_sigma, dst=region)
        self._shade(out, box)

    def render_pose_mm_deg(self, x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg, **kw) -> np.ndarray:
        """Render with the camera at a thesis-style pose (mm, degrees) in the base frame."""
        return self.render(
            camera_pose=pose_from_thesis(x_mm, y_mm, z_mm, rx_deg, ry_deg, rz_deg), **kw
        )


def _rodrigues(rx: float, ry: float, rz: float, t) -> np.ndarray:
    """The rigid transform of rotation vector (rx, ry, rz) and translation ``t`` (Rodrigues:
    ``R = cos(a) I + (1 - cos(a)) k k^T + sin(a) [k]_x``), in plain floats."""
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-300:
        return np.array([[1.0, 0, 0, t[0]], [0, 1.0, 0, t[1]], [0, 0, 1.0, t[2]], [0, 0, 0, 1.0]])
    x, y, z = rx / a, ry / a, rz / a
    c, s = math.cos(a), math.sin(a)
    d = 1.0 - c
    return np.array([
        [c + d * x * x, d * x * y - s * z, d * x * z + s * y, t[0]],
        [d * x * y + s * z, c + d * y * y, d * y * z - s * x, t[1]],
        [d * x * z - s * y, d * y * z + s * x, c + d * z * z, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ])  # fmt: skip


def _convex_spans(puv: np.ndarray, box) -> np.ndarray:
    """numpy :func:`momentvs.sim.raster.convex_spans`: per row of ``box``, the columns
    [a, b) whose pixel centres lie in the convex polygon ``puv``."""
    u0, v0, u1, v1 = box
    y = np.arange(v0, v1, dtype=float)[:, None]
    a, b = puv, np.roll(puv, -1, axis=0)
    cross = ((a[:, 1] <= y) & (y < b[:, 1])) | ((b[:, 1] <= y) & (y < a[:, 1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    lo = np.where(cross, x, np.inf).min(axis=1)
    hi = np.where(cross, x, -np.inf).max(axis=1)
    some = hi >= lo
    s0 = np.where(some, np.clip(np.ceil(np.where(some, lo, 0)), u0, u1), u0).astype(np.int64)
    s1 = np.where(some, np.clip(np.floor(np.where(some, hi, 0)) + 1, u0, u1), u0).astype(np.int64)
    return np.stack([s0, np.maximum(s1, s0)], axis=1)


def _nonempty(box) -> bool:
    return box[2] > box[0] and box[3] > box[1]


def _jittered(colour, dc) -> tuple[int, int, int]:
    """``clip(rint(colour + dc), 0, 255)`` per channel (Python's round also rounds half to
    even), in plain floats: three channels are too few for numpy to pay off."""
    return tuple(min(max(round(c + d), 0), 255) for c, d in zip(colour, dc, strict=True))


def _union_box(a, b) -> tuple[int, int, int, int]:
    """The smallest box (u0, v0, u1, v1) holding boxes a and b (an empty one is ignored)."""
    a_empty = a[2] <= a[0] or a[3] <= a[1]
    b_empty = b[2] <= b[0] or b[3] <= b[1]
    if a_empty or b_empty:
        return (0, 0, 0, 0) if a_empty and b_empty else tuple(b if a_empty else a)
    return (
        a[0] if a[0] < b[0] else b[0],
        a[1] if a[1] < b[1] else b[1],
        a[2] if a[2] > b[2] else b[2],
        a[3] if a[3] > b[3] else b[3],
    )


def _clip_box(poly: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Clip a 2-D polygon to the square [lo, hi]^2 (Sutherland-Hodgman, four half-planes)."""
    for axis in (0, 1):
        for bound, sign in ((lo, 1.0), (hi, -1.0)):
            res = []
            n = len(poly)
            for i in range(n):
                a, b = poly[i], poly[(i + 1) % n]
                ina = sign * (a[axis] - bound) >= 0
                inb = sign * (b[axis] - bound) >= 0
                if ina:
                    res.append(a)
                if ina != inb:
                    s = (bound - a[axis]) / (b[axis] - a[axis])
                    res.append(a + s * (b - a))
            poly = np.array(res) if res else np.zeros((0, 2))
            if len(poly) == 0:
                return poly
    return poly


def render_frame(
    T_cam_target=None,
    target="pin",
    intrinsics="d415-640x480",
    profile="clean",
    seed: int | None = None,
    *,
    camera_pose=None,
    target_pose=None,
) -> np.ndarray:
    """One-shot :meth:`Renderer.render` (builds the renderer; keep one for many frames)."""
    r = Renderer(target, intrinsics, profile, seed)
    return r.render(T_cam_target, camera_pose=camera_pose, target_pose=target_pose)


def with_profile(profile: Profile, **changes) -> Profile:
    """A copy of ``profile`` with some fields changed, e.g. ``with_profile(p, blur_sigma=0)``."""
    return replace(profile, **changes)
