"""Planar targets: an outline polygon and colours, stored as small JSON files (thesis 3.2).

The thesis servoes on a 3D-printed 2D targeting pin of a grapple fixture (Figs. 1.1, 3.2): a
saturated-colour silhouette on a plate of contrasting colour, lying on the table in front of the
arm. A :class:`Target` holds that silhouette as a simple polygon in the target's own z = 0 plane
(metres, centroid at the origin), the plate around it, their RGB colours and the RGB range that
segments the silhouette (thesis 3.1.1, 3.1.5 step 1).

File format (``momentvs-target/1``, lengths in millimetres)::

    {
      "format": "momentvs-target/1",
      "name": "pin",
      "description": "...",
      "outline_mm": [[x, y], ...],          # simple polygon, >= 3 vertices, either orientation
      "colour": [r, g, b],                  # 0..255, RGB
      "plate": {"outline_mm": [[x, y], ...], "colour": [r, g, b]},
      "segmentation": {"lower": [r, g, b], "upper": [r, g, b]}     # optional
    }

``plate.outline_mm`` may be replaced by ``"size_mm": [width, height]`` (a rectangle centred on
the origin). The outline is re-centred on its area centroid when loaded, so that the target
frame's origin is the silhouette's centroid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from momentvs.errors import InputError
from momentvs.jsonfile import parse_json
from momentvs.moments import polygon_moments

FORMAT = "momentvs-target/1"
DEFAULT_TARGET = "pin"

__all__ = [
    "DEFAULT_TARGET",
    "FORMAT",
    "Target",
    "available_targets",
    "load_target",
    "segmentation_range",
]


def _colour(value, what: str) -> tuple[int, int, int]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 3
        or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
    ):
        raise InputError(f"{what} must be three numbers [r, g, b], got {value!r}")
    if not all(0 <= c <= 255 for c in value):
        raise InputError(f"{what} must lie in 0..255, got {value!r}")
    return tuple(int(round(c)) for c in value)


def _polygon(value, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a list of [x, y] number pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise InputError(f"{what} must be a list of at least 3 [x, y] pairs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what} contains NaN or inf")
    try:
        polygon_moments(arr, order=1, check=True)
    except InputError as exc:
        raise InputError(f"{what} is not a simple polygon: {exc}") from None
    return arr


def segmentation_range(colour, plate_colour) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """An RGB range (lower, upper) that separates ``colour`` from ``plate_colour``.

    In every channel where the two differ by at least 40 levels the bound towards the plate is
    the midpoint, so that an anti-aliased edge pixel is kept exactly when at least half of it is
    covered by the silhouette (the renderer blends linearly); the far side is half the colour
    (darker channel) or 255 (brighter channel), which keeps a dark table out. Other channels get
    a band of +-60 levels around the silhouette's colour.
    """
    lower, upper = [], []
    for t, p in zip(colour, plate_colour, strict=True):
        mid = (t + p) / 2.0
        if p - t >= 40:
            lower.append(int(t // 2))
            upper.append(int(np.floor(mid)))
        elif t - p >= 40:
            lower.append(int(np.ceil(mid)))
            upper.append(255)
        else:
            lower.append(max(0, t - 60))
            upper.append(min(255, t + 60))
    return tuple(lower), tuple(upper)


@dataclass(frozen=True)
class Target:
    """A planar target: silhouette outline, plate and colours, SI units (thesis 3.2).

    Attributes
    ----------
    name : str
    outline : ndarray (V, 2)
        Silhouette vertices (x, y) in metres in the target's z = 0 plane, centroid at the origin.
    colour, plate_colour : (r, g, b)
        RGB colours, 0..255.
    plate : ndarray (P, 2)
        Plate outline in metres, same plane; contains the silhouette.
    seg_lower, seg_upper : (r, g, b)
        RGB range that segments the silhouette from the plate (for ``cv2.inRange``).
    """

    name: str
    outline: np.ndarray
    colour: tuple[int, int, int]
    plate: np.ndarray
    plate_colour: tuple[int, int, int]
    seg_lower: tuple[int, int, int]
    seg_upper: tuple[int, int, int]
    description: str = ""
    source: str = field(default="", compare=False)

    def outline_points(self) -> np.ndarray:
        """Silhouette vertices as 3-D points (V, 3) in the target frame (z = 0), metres."""
        return np.column_stack([self.outline, np.zeros(len(self.outline))])

    def plate_points(self) -> np.ndarray:
        """Plate vertices as 3-D points (P, 3) in the target frame (z = 0), metres."""
        return np.column_stack([self.plate, np.zeros(len(self.plate))])

    @property
    def size(self) -> float:
        """Largest extent of the silhouette (metres)."""
        return float(np.ptp(self.outline, axis=0).max())

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> Target:
        """Build a target from the parsed JSON structure (see the module docstring)."""
        if not isinstance(data, dict):
            raise InputError(f"{source}: a target file must hold a JSON object")
        fmt = data.get("format", FORMAT)
        if fmt != FORMAT:
            raise InputError(f"{source}: unknown format {fmt!r}, expected {FORMAT!r}")
        for key in ("outline_mm", "colour", "plate"):
            if key not in data:
                raise InputError(f"{source}: missing key {key!r}")
        name = str(data.get("name", Path(source).stem))
        outline_mm = _polygon(data["outline_mm"], f"{source}: outline_mm")
        colour = _colour(data["colour"], f"{source}: colour")
        plate_d = data["plate"]
        if not isinstance(plate_d, dict):
            raise InputError(f"{source}: plate must be an object with outline_mm or size_mm")
        plate_colour = _colour(plate_d.get("colour"), f"{source}: plate.colour")
        if "outline_mm" in plate_d:
            plate_mm = _polygon(plate_d["outline_mm"], f"{source}: plate.outline_mm")
        elif "size_mm" in plate_d:
            size = plate_d["size_mm"]
            if (
                not isinstance(size, list | tuple)
                or len(size) != 2
                or not all(isinstance(s, int | float) and s > 0 for s in size)
            ):
                raise InputError(f"{source}: plate.size_mm must be [width, height] > 0")
            w, h = size[0] / 2.0, size[1] / 2.0
            plate_mm = np.array([[-w, -h], [w, -h], [w, h], [-w, h]], dtype=float)
        else:
            raise InputError(f"{source}: plate needs outline_mm or size_mm")
        mom = polygon_moments(outline_mm, order=1, check=True)
        centre = np.array([float(mom.xg), float(mom.yg)])
        outline = (outline_mm - centre) / 1000.0
        plate = (plate_mm - centre) / 1000.0
        if not _inside(outline, plate):
            raise InputError(f"{source}: the outline must lie inside the plate")
        if "segmentation" in data:
            seg = data["segmentation"]
            if not isinstance(seg, dict) or "lower" not in seg or "upper" not in seg:
                raise InputError(
                    f"{source}: segmentation must be {{'lower': [...], 'upper': [...]}}"
                )
            lower = _colour(seg["lower"], f"{source}: segmentation.lower")
            upper = _colour(seg["upper"], f"{source}: segmentation.upper")
            if any(lo > hi for lo, hi in zip(lower, upper, strict=True)):
                raise InputError(f"{source}: segmentation.lower exceeds segmentation.upper")
        else:
            lower, upper = segmentation_range(colour, plate_colour)
        inside = all(lo <= c <= hi for lo, c, hi in zip(lower, colour, upper, strict=True))
        if not inside:
            raise InputError(f"{source}: the segmentation range does not contain the colour")
        if all(lo <= c <= hi for lo, c, hi in zip(lower, plate_colour, upper, strict=True)):
            raise InputError(f"{source}: the segmentation range contains the plate colour")
        return cls(
            name=name,
            outline=outline,
            colour=colour,
            plate=plate,
            plate_colour=plate_colour,
            seg_lower=lower,
            seg_upper=upper,
            description=str(data.get("description", "")),
            source=source,
        )


def _inside(points: np.ndarray, polygon: np.ndarray) -> bool:
    """True if all ``points`` lie strictly inside ``polygon`` (even-odd ray casting)."""
    x, y = points[:, 0:1], points[:, 1:2]
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    ay, by = a[:, 1][None, :], b[:, 1][None, :]
    ax, bx = a[:, 0][None, :], b[:, 0][None, :]
    straddle = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xcross = ax + (y - ay) * (bx - ax) / (by - ay)
    hits = np.sum(straddle & (x < xcross), axis=1)
    return bool(np.all(hits % 2 == 1))


def _data_dir():
    return resources.files("momentvs").joinpath("data", "targets")


def available_targets() -> list[str]:
    """Names of the targets shipped with momentvs (``data/targets/*.json``)."""
    return sorted(p.name[:-5] for p in _data_dir().iterdir() if p.name.endswith(".json"))


def load_target(path_or_name: str | Path | Target = DEFAULT_TARGET) -> Target:
    """Load a target by shipped name (``"pin"``) or from a JSON file path.

    Raises :class:`~momentvs.errors.InputError` naming the file and the problem for a missing
    file, invalid JSON, a missing key, a non-simple outline or bad colours.
    """
    if isinstance(path_or_name, Target):
        return path_or_name
    text_name = str(path_or_name)
    path = Path(text_name)
    if path.suffix.lower() != ".json" and path.parent == Path(".") and not path.exists():
        shipped = _data_dir().joinpath(f"{text_name}.json")
        if not shipped.is_file():
            known = ", ".join(available_targets())
            raise InputError(f"unknown target {text_name!r}; shipped targets: {known}, or a path")
        raw = shipped.read_text(encoding="utf-8")
        source = f"{text_name}.json"
    else:
        try:
            raw = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise InputError(f"target file not found: {text_name}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read target file {text_name}: {exc}") from None
        source = text_name
    return Target.from_dict(parse_json(raw, source), source=source)
