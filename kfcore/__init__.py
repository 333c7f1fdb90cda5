"""kfcore: the engine of keyframe maps seen by an upward-looking camera.

Pure numpy + OpenCV (+ scikit-image). Public names are listed here; the
implementation lives in one module per stage of the method
(``../shared/docs/method.md``).
"""

__version__ = "0.1.0"

from kfcore.camera import (  # noqa: F401
    Camera,
    compose,
    motion_from_relative_pose,
    relative,
    relative_pose_from_motion,
    rotation,
    wrap_angle,
)
