"""kfcore.sim: a simulator of upward-looking camera video in multi-room buildings.

A scene file (YAML/JSON, schema in ``docs/scene-schema.md``) describes rooms
and corridors, doorways, ceilings with lamps, AC outlets and smoke detectors,
walls with windows and doors, furniture, the camera, and named runs. The
simulator samples each run at its frame rate with exact ground truth and
renders frames on demand by ray casting (vectorised numpy + OpenCV).

>>> from kfcore import sim
>>> run = sim.simulate("tiny", run="study")
>>> run.groundtruth.columns.tolist()
['index', 'timestamp', 'x', 'y', 'heading', 'region', 'kidnapped']
>>> image = run.render(0)          # uint8 (240, 320)
>>> run.odometry.poses.shape        # the robot's wheel odometry, one pose per frame
(86, 3)

Limitation: a scene may give spaces their own ceiling heights, but a run's
:class:`kfcore.camera.Camera` has one ``ceiling_height`` (``T_z``, the default
space's), so metric results assume one height; the presets use one height
except ``big-floor`` (rooms of 2.4, 2.8 and 3.2 m).

Every run also has the robot's wheel odometry (:attr:`Run.odometry`,
``odometry.tum`` beside ``groundtruth.tum``), with the errors of the run's
``odometry`` block (:class:`OdometryParams`). A run may produce at most
:data:`MAX_FRAMES_PER_RUN` frames.
"""

from kfcore.sim.io import ODOMETRY_FILE, scene_document, write_run, write_tum
from kfcore.sim.nuisances import Nuisances
from kfcore.sim.odometry import OdometryParams, WheelOdometry, simulate_odometry
from kfcore.sim.presets import list_presets, load_scene, preset_path
from kfcore.sim.render import CastResult, Renderer, make_camera
from kfcore.sim.run import Frame, Run, parse_size, simulate
from kfcore.sim.scene import Scene, SceneError, parse_scene
from kfcore.sim.trajectory import MAX_FRAMES_PER_RUN, Trajectory, coverage_waypoints

__all__ = [
    "simulate", "Run", "Frame", "list_presets", "load_scene", "preset_path", "write_run",
    "write_tum", "scene_document", "Scene", "SceneError", "parse_scene", "Nuisances",
    "Renderer", "CastResult", "make_camera", "Trajectory", "coverage_waypoints", "parse_size",
    "OdometryParams", "WheelOdometry", "simulate_odometry", "ODOMETRY_FILE", "MAX_FRAMES_PER_RUN",
]
