"""The Table 3.2 workspace: its box, its range about the optical axis, and random camera poses.

The sampling itself (thesis 3.4: a position uniform in the box, look-at eqs. 3.3-3.8, a
rotation about the optical axis, tilts within limits derived from the field of view and the
target's size, the target fully in view) is :class:`momentvs.learn.sampler.PoseSampler`, the
data sets' distribution; :func:`sample_workspace_poses` draws from it for the robot's checks
(IK reach, benchmarks), so that both use one workspace.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BOX_M", "RZ_RANGE_DEG", "sample_workspace_poses"]

#: Camera position box [m] of Table 3.2: x 207.5-407.5 mm, y +-150 mm, z 150-500 mm.
BOX_M = ((0.2075, 0.4075), (-0.150, 0.150), (0.150, 0.500))
#: Rotation about the optical axis [deg] of Table 3.2.
RZ_RANGE_DEG = (45.0, 135.0)


def sample_workspace_poses(n: int, rng: np.random.Generator, target="pin") -> np.ndarray:
    """``n`` random camera poses ``world <- camera`` ``(n, 4, 4)`` of the data-set distribution
    (Table 3.2, thesis 3.4) for ``target``, seen by the D415 at 640x480."""
    from ..learn.sampler import PoseSampler

    return PoseSampler(target).sample(n, rng)[0]
