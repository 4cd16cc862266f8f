"""Visual servo control: the IBVS law (eq. 2.7), feature sets, metrics (5.6) and plots.

Plots need matplotlib and are imported on demand (``from momentvs.control import plots``).
"""

from .feature_sets import (
    FEATURE_SETS,
    LIU_GAINS,
    TABLE_5_11_LIU_GAINS,
    MomentFeatureSet,
    PBVSFeatureSet,
    Reference,
    get_feature_set,
    plane_from_pose,
)
from .law import AdaptiveGain, IBVSLaw, feature_error, pinv, saturate
from .metrics import (
    converged,
    dof_metrics,
    metrics_table,
    normalized_velocity,
    order_of_magnitude,
    path_length_ratio,
    pose_error_mm_deg,
    time_to_converge,
)

__all__ = [
    "FEATURE_SETS",
    "LIU_GAINS",
    "TABLE_5_11_LIU_GAINS",
    "AdaptiveGain",
    "IBVSLaw",
    "MomentFeatureSet",
    "PBVSFeatureSet",
    "Reference",
    "converged",
    "dof_metrics",
    "feature_error",
    "get_feature_set",
    "metrics_table",
    "normalized_velocity",
    "order_of_magnitude",
    "path_length_ratio",
    "pinv",
    "plane_from_pose",
    "pose_error_mm_deg",
    "saturate",
    "time_to_converge",
]
