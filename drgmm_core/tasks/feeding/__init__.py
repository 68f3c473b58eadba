"""The feeding world in one place (paper Sec. V-B): a Panda holding a spoon feeds soup or apple to a mannequin.

Modules:

* :mod:`.world` — the scene (plates, head, mouth, ranges, geometry), the food codes, the context layout
  ``[soup_x, soup_y, apple_x, apple_y, head_x, head_y, choice]`` and the tolerances of the checks;
* :mod:`.tool` — the spoon (its frame on the Panda's TCP, the ``tool_offset`` every node reads) and
  :func:`feeding_robot`;
* :mod:`.reward` — the feeding checks of a spoon path (:func:`feeding_checks`), the executor that runs a joint
  trajectory by forward kinematics and scores it (:class:`FeedingExecutor`, :class:`RewardWeights`);
* :mod:`.tags` — the world as the camera sees it: which QR tag marks which object and where it sits, the
  simulated scene's look, the context built from tag detections (imports OpenCV, so it is not re-exported here:
  ``from drgmm_core.tasks.feeding.tags import ...``).

The public names of ``world``, ``tool`` and ``reward`` are re-exported: ``from drgmm_core.tasks.feeding import
Scene, FeedingExecutor, feeding_robot``.
"""

from ...robot.motion import MIN_WAYPOINTS
from .reward import (ACC_SCALE, JERK_SCALE, OTHER_PLATE_HEIGHT, ExecutionResult, FeedingChecks, FeedingExecutor,
                     RewardWeights, feeding_checks)
from .tool import (SPOON_ANGLE, SPOON_FRAME, SPOON_LENGTH, SPOON_OFFSET, SPOON_TOOL_OFFSET, feeding_robot,
                   spoon_offset)
from .world import (CONTEXT_NAMES, DEMO_DURATION, DOF_NAMES, FOOD_CODES, FOOD_HEIGHT, FOOD_PHASE, FOODS, HEAD_RANGE,
                    MIN_HEAD_CLEARANCE, MIN_PLATE_SEPARATION, MOUTH_HEIGHT, MOUTH_HIT_TOL, N_STEPS,
                    OTHER_PLATE_CLEARANCE, PLATE_HIT_TOL, PLATE_RADIUS, PLATE_RANGE, PRE_MOUTH_DISTANCE, RANGES,
                    Scene, food_name, layout_ok, other_food, out_of_range_scene, random_scene,
                    scene_from_context)

__all__ = [
    "ACC_SCALE", "JERK_SCALE", "MIN_WAYPOINTS", "OTHER_PLATE_HEIGHT", "ExecutionResult",
    "FeedingChecks", "FeedingExecutor", "RewardWeights", "feeding_checks",
    "SPOON_ANGLE", "SPOON_FRAME", "SPOON_LENGTH", "SPOON_OFFSET", "SPOON_TOOL_OFFSET", "feeding_robot",
    "spoon_offset",
    "CONTEXT_NAMES", "DEMO_DURATION", "DOF_NAMES", "FOOD_CODES", "FOOD_HEIGHT", "FOOD_PHASE", "FOODS", "HEAD_RANGE",
    "MIN_HEAD_CLEARANCE", "MIN_PLATE_SEPARATION", "MOUTH_HEIGHT", "MOUTH_HIT_TOL", "N_STEPS",
    "OTHER_PLATE_CLEARANCE", "PLATE_HIT_TOL", "PLATE_RADIUS", "PLATE_RANGE", "PRE_MOUTH_DISTANCE", "RANGES",
    "Scene", "food_name", "layout_ok", "other_food", "out_of_range_scene", "random_scene", "scene_from_context",
]
