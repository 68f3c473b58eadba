"""QR-tag vision, ROS-free and task-free: the camera model (:mod:`.camera`), rendering for simulators
(:mod:`.rendering`), and the tag detector with tracking and poses by solvePnP (:mod:`.detector`).

Frames: the *table* frame is the world frame of the camera's pose: ``T_table_cam`` (4 x 4) maps camera
coordinates (OpenCV convention: x right, y down, z forward) to the table frame. A tag's pose is that of its
centre, x/y along its sides, z out of its printed face.
"""

from .camera import Camera
from .detector import Detection, TagDetector
from .rendering import Shape, TagPlacement, facing_tag, flat_tag, render, tag_image

__all__ = ["Camera", "Detection", "Shape", "TagDetector", "TagPlacement", "facing_tag", "flat_tag", "render",
           "tag_image"]
