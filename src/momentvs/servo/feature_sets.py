"""The built-in feature sets of the servo loop and their gains (Table 5.11).

==========  ============================================  =======================================
name        features                                      reference
==========  ============================================  =======================================
liu         xg, yg, a, sx_liu, sy_liu, alpha              thesis 5.6 (the comparison method),
                                                          eqs. 2.37, 2.39, 2.50 [Liu09]
tahri       xn, yn, an, c1, c2, alpha                     eq. 2.38, eq. 5.4 [T05]
chaumette   xg, yg, a, px, py, alpha                      eqs. 2.37, 2.39, 2.45 [C04]
pbvs        c*t_c, theta-u of c*R_c (pose from solvePnP)  [CH06] (PBVS, s* = 0)
dnn         c*t_c, theta-u of c*R_c (pose from the DNN)   thesis 5.1, 5.6 (eqs. 5.1-5.3, 5.6)
function    xg, yg, a, fx, fy, alpha (fx, fy trained)     thesis ch. 4 (eqs. 4.1-4.6)
==========  ============================================  =======================================

:func:`get_feature_set` builds the first four (:class:`~.moment_sets.MomentFeatureSet`,
:class:`~.pose_sets.PBVSFeatureSet`). ``dnn`` and ``function`` need trained models: they are
:class:`~.pose_sets.LearnedPoseFeatureSet` and :class:`~.moment_sets.FunctionFeatureSet` with
the models handed in, which :mod:`momentvs.experiments.methods` does (the servo layer imports
nothing of :mod:`momentvs.learn`); :data:`DNN_GAINS` are the ``dnn`` set's gains.

Choice of the two ``tahri`` rotation features
---------------------------------------------
[T05] controls wx, wy of a non-symmetric object with ratios of its moment invariants (ours:
c1 = I1/I2, c2 = I3/I4, c3 = I5/I6, c4 = I7/I6, eq. 5.4), which are invariant to translation
parallel to the image, to scale and to rotation about the optical axis, so that at a
parallel desired pose their L rows have only wx, wy entries. Measured at the desired pose for
the target ``pin`` (exact moments), all of c1..c4 (and px, py) give rows with zero
vx, vy, vz, wz entries (< 3e-12 of the row norm); what tells them apart is the conditioning:

* condition number of the row-normalized 6x6 L of [xn, yn, an, r1, r2, alpha]:
  (c1, c2) 6.35, (c1, c3) 6.62, (c1, c4) 5.59, (c2, c3) 3.20, (c3, c4) 2.98, (c2, c4) 47.8,
  (px, py) 13.7 (their wx/wy rows are only 9 deg apart);
* relative sensitivity ``|L_w| / |s|``: c1 0.68, c2 0.27, c3 0.011, c4 0.81.

c3 is nearly blind to wx, wy (1 % of its value per radian), so pairs with it are well
conditioned on paper only; (c2, c4) are nearly parallel. Among the rest, (c1, c2) uses only
second-order moments and squared sums of third-order ones (c4's I6, I7 are quartic in
third-order moments, the noisiest under pixelation) and is as well conditioned as (c1, c4);
we use ``c1, c2``.

Gains (Table 5.11)
------------------
The thesis' Liu gains are printed as ``[0.9, 0.9, 150, 30, 60, 0.3]`` on features in ``[px,
px, px^2, px^(10/9), px^(10/9), rad]``, in the lab's Simulink units. Read as rates (1/s) they
cannot be what the lab ran: 150, 30 and 60 1/s are past what a 30 Hz loop can follow (``g dt <
2`` for the sampled map ``e <- (1 - g dt) e``; tested), and the lab's errors decayed far more
slowly. No unit conversion (pixels against normalized coordinates, mm/s against m/s) maps the
printed numbers onto one consistent set of rates. So the defaults take the rates the lab
*reached*, read off the thesis' own Tables 5.12-5.14 (:func:`momentvs.setup.lab.
thesis_decay_rates`: ``r = e0^2 / (2 T RMS^2)`` for errors that decay without growing first):
z 0.069-0.073 1/s (poses A, B, C), x 0.072 (C), rx 0.10-0.12, rz 0.14-0.33 (A: 0.328, the
printed 0.3). ``LIU_GAINS = [0.07, 0.07, 0.07, 0.1, 0.1, 0.3]`` (1/s) on xg, yg (x, y), a (z),
sx, sy (rx, ry) and alpha (rz, the printed 0.3, in radians as ours). With these and the plane
of each view estimated (the experiments' default for ``liu``: the DNN's), ``liu`` converges
from A-E with the free camera and from A-C on the Denso with realistic frames in 39-49 s, as
slowly as the lab's runs. (The previous reading, the printed gains as rates capped at 1 1/s,
converged from A and B only: its area and sx, sy loops ran about 14 times faster than the lab's,
and with the desired plane the first commands from C already turned the camera away.)

Interaction matrix and plane per set
------------------------------------
``chaumette`` and ``liu`` take the current L with the plane of each view estimated (here the
view's true plane, :data:`~.moment_sets.TRUE_PLANE`; the experiments estimate it with the DNN,
as a real camera must). chaumette's px, py have wx/wy rows only 9 deg apart at the desired
pose; with the mean L and the DNN plane it stalled 13-18 mm / 2.5-3.3 deg off from A and D (a
small orbit about the target), with the current L and the DNN plane it converges from all of
A-E (free camera, exact moments) in 5-14 s. With the desired plane liu's first commands from C
turn the camera away from the goal; with the current L and the true plane it has a second
equilibrium (C: 132 mm, 27 deg off with zero feature error: sy_liu is not monotonic in a tilt
about y, the thesis' "minimal feature differences"), which the lab's slow gains avoid.
``tahri`` uses the desired L (with the current L it loses C).

[Liu09] Liu, Xie, Zhang, "Moment-based visual servoing of a robot with a single camera",
2009. [T05] Tahri & Chaumette, "Point-based and region-based image moments for visual servoing
of planar objects", IEEE T-RO 21(6), 2005. [C04] Chaumette, "Image moments: a general and
useful set of features for visual servoing", IEEE T-RO 20(4), 2004. [CH06] Chaumette &
Hutchinson, "Visual servo control, Part I: basic approaches", IEEE RAM 13(4), 2006.
"""

from __future__ import annotations

import numpy as np

from momentvs.errors import InputError
from momentvs.servo.interface import PlaneProvider
from momentvs.servo.moment_sets import TRUE_PLANE, MomentFeatureSet
from momentvs.servo.pose_sets import PBVSFeatureSet
from momentvs.setup.reference import table

__all__ = [
    "DNN_GAINS",
    "LIU_GAINS",
    "MOMENT_SETS",
    "SET_NAMES",
    "TABLE_5_11_DNN_GAINS",
    "TABLE_5_11_LIU_GAINS",
    "get_feature_set",
]

_T511 = table("table_5_11_gains")
#: Table 5.11, Liu row, as printed: gains on [xg, yg, a, sx, sy, alpha] in the thesis' units.
TABLE_5_11_LIU_GAINS: tuple[float, ...] = tuple(float(g) for g in _T511["Liu"]["gains"])
#: Default gains (1/s) of ``liu``: the decay rates the thesis' lab reached (see "Gains").
LIU_GAINS: tuple[float, ...] = (0.07, 0.07, 0.07, 0.1, 0.1, 0.3)
#: Table 5.11, DNN row, as printed: on (x, y, z mm, rx, ry, rz deg), read by the arm as mm/s
#: per mm and rad/s per deg (see "Gains" above).
TABLE_5_11_DNN_GAINS: tuple[float, ...] = tuple(float(g) for g in _T511["DNN"]["gains"])
#: The same as rates (1/s): translation unchanged, rotation 0.003 rad/s per deg = 0.172 1/s.
DNN_GAINS: tuple[float, ...] = (0.09, 0.09, 0.12) + (round(0.003 * 180.0 / np.pi, 4),) * 3

_TAHRI_CHAUMETTE_GAINS = (0.5,) * 6

#: The moment sets (stateless, shared), with their default plane and interaction matrix.
MOMENT_SETS: dict[str, MomentFeatureSet] = {
    "liu": MomentFeatureSet(
        "liu",
        ("xg", "yg", "a", "sx_liu", "sy_liu", "alpha"),
        LIU_GAINS,
        description="thesis 5.6 comparison method (Liu et al. 2009 sx, sy)",
    ),
    "tahri": MomentFeatureSet(
        "tahri",
        ("xn", "yn", "an", "c1", "c2", "alpha"),
        _TAHRI_CHAUMETTE_GAINS,
        description="Tahri & Chaumette 2005 normalized centroid/area, invariant ratios c1, c2",
        interaction="desired",  # converges from all of A-E (free camera); current L loses C
    ),
    "chaumette": MomentFeatureSet(
        "chaumette",
        ("xg", "yg", "a", "px", "py", "alpha"),
        _TAHRI_CHAUMETTE_GAINS,
        plane=TRUE_PLANE,
        description="Chaumette 2004 centroid, area, px, py, alpha",
        interaction="current",
    ),
}
#: Names :func:`get_feature_set` knows.
SET_NAMES: tuple[str, ...] = (*MOMENT_SETS, "pbvs")


def get_feature_set(name: str, plane: PlaneProvider | None = None, object_points=None):
    """The built-in set ``name``: a moment set (with another ``plane`` if given) or a new
    :class:`~.pose_sets.PBVSFeatureSet` on the target's ``object_points`` (V, 3)."""
    if name == "pbvs":
        return PBVSFeatureSet(object_points)
    try:
        fs = MOMENT_SETS[name]
    except KeyError:
        raise InputError(
            f"unknown feature set {name!r}; known sets: {', '.join(SET_NAMES)}"
        ) from None
    return fs if plane is None else fs.with_plane(plane)
