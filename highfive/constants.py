"""Numbers shared across layers, in one place (units in each comment).

Everything here is a plain number: modules of every layer may import it.
"""

from __future__ import annotations

# Edge step of the planner's collision checks: the largest C-space distance (mixed
# metres / radians, the metric of highfive.space) between consecutive checked points.
EDGE_STEP = 0.05
# Edge step of the exact re-check of every returned path (the planner's verifier, the
# missions' timed re-check and the comparison's independent audit).
VERIFY_EDGE_STEP = 0.01
# Edge step of the benchmarks' stricter re-check of every planned path.
FINE_RECHECK_STEP = 0.005
# Steering range as a fraction of the space's extent (OMPL RRTstar's default range).
STEERING_RANGE_FRACTION = 0.2
# Goal configurations (IK solutions for the palm) per mission.
GOALS_PER_MISSION = 6
# OMPL's goal tolerance, C-space metric units (the peer gets one goal configuration).
OMPL_GOAL_THRESHOLD = 0.01
