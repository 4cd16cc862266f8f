"""momentvs: image-moment-based visual servoing.

The core (moments, interaction matrices, features) needs only numpy; heavy parts are extras.
"""

__version__ = "0.1.0"

from momentvs.compiled import configure_numba_cache  # noqa: E402

configure_numba_cache()  # before any kernel imports numba

from momentvs.camera import CAMERA_PRESETS, Intrinsics, camera_preset  # noqa: E402
from momentvs.errors import InputError  # noqa: E402
from momentvs.features import EQUATIONS, FEATURE_NAMES, compute_features  # noqa: E402
from momentvs.interaction import interaction_central, interaction_raw  # noqa: E402
from momentvs.moments import Moments, mask_moments, point_moments, polygon_moments  # noqa: E402

__all__ = [
    "CAMERA_PRESETS",
    "EQUATIONS",
    "FEATURE_NAMES",
    "InputError",
    "Intrinsics",
    "Moments",
    "camera_preset",
    "compute_features",
    "interaction_central",
    "interaction_raw",
    "mask_moments",
    "point_moments",
    "polygon_moments",
]
