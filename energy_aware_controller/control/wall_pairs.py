"""The record of one (constrained point, wall) pair of a tick: its columns.

:func:`.virtual_walls.evaluate_wall_field` fills one record per pair (eqs. 16–20);
the stiffness cap (:func:`.wall_stiffness_cap.cap_wall_stiffness`), the field damping
and the approach braking (:mod:`.field_damping`) and the controller's contact report
(:class:`.controller.ControllerTick`) read them.
"""
from __future__ import annotations

PAIR_ACTIVE = 0        # 1.0 when the point is within the wall's activation distance
PAIR_SIGNED = 1        # signed distance (m), the point's radius subtracted
PAIR_SIGMA = 2         # σ(d) of eq. (19) at the saturated distance
PAIR_STIFFNESS = 3     # |dF/dd| of the push along the normal (N/m)
PAIR_DAMPING = 4       # the wall's ζ
PAIR_NORMAL = 5        # 5-7: unit push direction, world frame
PAIR_WRENCH = 8        # 8-13: eqs. (17)-(18), body wrench on the point frame (attracting)
PAIR_FORCE_WORLD = 14  # 14-16: the net repulsive force on the point (minus the spring's), world frame
PAIR_SATURATION = 17   # the wall's saturation distance (m)
PAIR_PUSH_SCALE = 18   # the factor the loop's stiffness cap put on the push (1: eq. (19)'s own push)
PAIR_COLUMNS = 19
# PAIR_SIGNED, PAIR_NORMAL and PAIR_SATURATION are filled for every pair the wall acts on,
# the other columns only for active ones
