"""ABB configuration data (confdata) of joint angles, from the OPW geometry of the arm."""

from __future__ import annotations

import numpy as np

from workbench.robot.opw import IRB6640_OPW, OpwParameters


def confdata(q: np.ndarray, params: OpwParameters = IRB6640_OPW):
    """ABB robot configuration data ``(cf1, cf4, cf6, cfx)`` of joint angles (rad).

    Source: ABB, "Technical reference manual - RAPID Instructions, Functions and Data types",
    data type ``confdata`` (serial 6-axis robots). cf1, cf4, cf6 are the quadrant numbers of axes
    1, 4 and 6: ``floor(angle / 90 deg)`` (so 0..90 deg -> 0, -90..0 deg -> -1, 180..270 -> 2).
    cfx selects one of the 8 arm configurations (the three singularities), as a 3-bit number::

        cfx | wrist centre relative to axis 1 | wrist centre relative to lower arm | axis 5
         0  | in front of                     | in front of                        | positive
         1  | in front of                     | in front of                        | negative
         2  | in front of                     | behind                             | positive
         3  | in front of                     | behind                             | negative
         4  | behind                          | in front of                        | positive
         5  | behind                          | in front of                        | negative
         6  | behind                          | behind                             | positive
         7  | behind                          | behind                             | negative

    i.e. ``cfx = 4 * behind_axis1 + 2 * behind_lower_arm + (axis5 < 0)``. What is implemented, from
    the OPW geometry (our IRB 6640 by default; joint 2 and 3 as in the controller, joint 3 = 0 with
    the forearm horizontal):

    - behind axis 1: the wrist centre's coordinate along the arm plane's forward direction (the x
      axis of link_1, which turns with axis 1), measured from axis 1, is negative:
      ``a1 + c2 sin q2 + c3 cos(q2+q3) - a2 sin(q2+q3) < 0``.
    - behind the lower arm: the wrist centre lies behind the line through axes 2 and 3 (the lower
      arm), seen in the lower arm's frame: ``c3 cos q3 - a2 sin q3 < 0``. For the IRB 6640
      (a2 = -0.2 m, c3 = 1.142 m) that is q3 < -80.07 deg (the exact elbow singularity), not the
      -90 deg that some tools use as an approximation.
    - axis 5 negative: q5 < 0 (q5 = 0, the wrist singularity, counts as positive).

    ``q`` (6,) gives a tuple of ints; ``q`` (n, 6) a tuple of four (n,) int arrays.
    """
    Q = np.asarray(q, dtype=float)
    single = Q.ndim == 1
    Q = np.atleast_2d(Q)
    # the OPW joint angles (theta = q * sign - offset; for the IRB 6640 theta3 = q3 + 90 deg)
    th = Q * np.asarray(params.signs) - np.asarray(params.offsets)
    t2, t3 = th[:, 1], th[:, 2]
    q5 = Q[:, 4] * params.signs[4]
    psi3 = np.arctan2(params.a2, params.c3)
    k = np.hypot(params.a2, params.c3)
    # wrist centre along the arm plane's forward direction, from axis 1 (opw_forward's cx1)
    radial = params.a1 + params.c2 * np.sin(t2) + k * np.sin(t2 + t3 + psi3)
    behind_axis1 = radial < 0.0
    # the wrist centre seen from axis 3 in the lower arm's frame: behind when its x is negative
    behind_lower_arm = k * np.sin(t3 + psi3) < 0.0
    wrist_neg = q5 < 0.0
    quad = np.floor(np.degrees(Q[:, [0, 3, 5]]) / 90.0 + 1e-12).astype(int)
    cfx = 4 * behind_axis1.astype(int) + 2 * behind_lower_arm.astype(int) + wrist_neg.astype(int)
    if single:
        return int(quad[0, 0]), int(quad[0, 1]), int(quad[0, 2]), int(cfx[0])
    return quad[:, 0], quad[:, 1], quad[:, 2], cfx
