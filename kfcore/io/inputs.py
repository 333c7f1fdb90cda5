"""Opening what a command or the workbench is given: a video, an image folder or a simulator output.

:func:`open_input` is the one place that decides where the frames of a path
are, which camera comes with them and which ground-truth files lie beside
them (the *companion files*: ``camera.yaml``, ``scene.yaml``,
``groundtruth.tum``, ``frames.csv``)::

    given                                  frames          companion files looked for in
    DIR holding DIR/frames (kf simulate)   DIR/frames      DIR
    an image folder F                      F               F, then the folder holding F
    a video file V                         V               the folder holding V

The camera is the one given (a :class:`~kfcore.camera.Camera` or a camera
file), else ``camera.yaml`` beside the frames, else the camera block of the
simulator's ``scene.yaml`` beside them (:attr:`Input.camera_source` says
which); every camera file is read by :meth:`kfcore.camera.Camera.from_yaml`
(through :func:`kfcore.yaml_files.read_yaml`: no YAML aliases, at most 1 MiB,
one-line errors ``file:line: problem``), which refuses values no real camera has.
A camera whose size is not the frames' is an error
(:func:`kfcore.matching.images.check_frame_matches_camera`).

A camera with lens distortion or a tilted mount (``k1 .. k3, p1, p2``,
``tilt_deg, tilt_azimuth_deg`` in the camera file) gets its frames rectified
here, once, before anything else reads them
(:func:`kfcore.io.rectified_frames.rectified_frames`): :attr:`Input.frames`
yields the view of the level camera :meth:`~kfcore.camera.Camera.level` (the
same ``fx .. ceiling_height``), and :attr:`Input.camera` keeps the optics so
that the map records them.

The simulator's ``frames.csv`` (index, timestamp, x, y, heading, region,
kidnapped) is read by :func:`read_frames_table`; ``groundtruth.tum`` is
only located (its reader, :func:`kfcore.io.tum.read_tum`, is
in a layer above this one).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np
import pandas as pd

from kfcore.camera import Camera
from kfcore.io.frame_source import FrameSource, open_frames
from kfcore.io.rectified_frames import rectified_frames
from kfcore.matching.images import check_frame_matches_camera

__all__ = ["Input", "CompanionFiles", "open_input", "find_companion_files", "read_frames_table",
           "frame_timestamps", "CAMERA_FILE", "SCENE_FILE", "GROUNDTRUTH_FILE", "FRAMES_TABLE_FILE"]

#: A camera file beside the frames (the keys of :meth:`Camera.to_dict`).
CAMERA_FILE = "camera.yaml"
#: The simulator's scene file (its ``camera:`` block is a camera).
SCENE_FILE = "scene.yaml"
#: The simulator's ground-truth trajectory (TUM).
GROUNDTRUTH_FILE = "groundtruth.tum"
#: The simulator's per-frame table.
FRAMES_TABLE_FILE = "frames.csv"
#: The folder of a ``kf simulate`` output that holds the frames.
_FRAMES_FOLDER = "frames"


@dataclass(frozen=True)
class CompanionFiles:
    """The companion files found beside some frames; ``None`` where there is none.

    Attributes
    ----------
    camera_yaml : pathlib.Path or None
        ``camera.yaml``.
    scene_yaml : pathlib.Path or None
        The simulator's ``scene.yaml``.
    groundtruth_tum : pathlib.Path or None
        ``groundtruth.tum``.
    frames_csv : pathlib.Path or None
        The simulator's ``frames.csv``.
    """

    camera_yaml: Path | None
    scene_yaml: Path | None
    groundtruth_tum: Path | None
    frames_csv: Path | None


def find_companion_files(*folders) -> CompanionFiles:
    """Each companion file from the first of ``folders`` that holds it.

    Parameters
    ----------
    *folders : str or os.PathLike
        Where to look, in order (see the module docstring for the folders
        :func:`open_input` searches).

    Returns
    -------
    CompanionFiles
    """
    paths = [Path(os.fspath(f)) for f in folders]

    def first(name: str) -> Path | None:
        for folder in paths:
            if (folder / name).is_file():
                return folder / name
        return None

    return CompanionFiles(camera_yaml=first(CAMERA_FILE), scene_yaml=first(SCENE_FILE),
                          groundtruth_tum=first(GROUNDTRUTH_FILE),
                          frames_csv=first(FRAMES_TABLE_FILE))


def read_frames_table(path, *, required=("timestamp",)) -> pd.DataFrame:
    """Read a per-frame table such as the simulator's ``frames.csv``.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    required : sequence of str, optional
        Columns it must have (default: ``timestamp``).

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        One line naming the file: not a readable CSV table, or lacking a
        required column.
    """
    path = Path(os.fspath(path))
    if not path.exists():
        raise FileNotFoundError(f"frames table not found: {path}")
    try:
        table = pd.read_csv(path)
    except Exception as exc:  # pandas raises many kinds of errors on a broken table
        problem = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"{path} is not a readable CSV table ({problem})") from None
    missing = [name for name in required if name not in table.columns]
    if missing:
        raise ValueError(f"{path} lacks the column(s) {', '.join(missing)} (expected the "
                         "simulator's frames.csv: index, timestamp, x, y, heading, region, "
                         "kidnapped)")
    return table


def frame_timestamps(table: pd.DataFrame) -> dict[int, float]:
    """Seconds per frame index of a frames table (``index`` column, else the row number)."""
    if "index" in table.columns:
        index = table["index"].to_numpy(int)
    else:
        index = np.arange(len(table))
    return dict(zip(index.tolist(), table["timestamp"].to_numpy(float).tolist()))


@dataclass(frozen=True, eq=False)
class Input:
    """What :func:`open_input` found at a path (compared by identity: it holds open frames).

    Attributes
    ----------
    path : pathlib.Path
        The path as given.
    frames_path : pathlib.Path
        The video file or the image folder.
    frames : kfcore.io.frame_source.FrameSource
        The frames (gray uint8), streamed; rectified (undistorted, levelled) when the
        camera has distortion or tilt.
    camera : kfcore.camera.Camera or None
        The frames' camera, ``None`` when none was given or found.
    camera_source : str or None
        Where :attr:`camera` came from: ``"given"`` (a Camera passed in), or
        the camera file read; ``None`` without a camera.
    companions : CompanionFiles
        The companion files found beside the frames.
    frames_table : pandas.DataFrame or None
        ``frames.csv`` read (:func:`read_frames_table`), when there is one.
    """

    path: Path
    frames_path: Path
    frames: FrameSource
    camera: Camera | None
    camera_source: str | None
    companions: CompanionFiles
    frames_table: pd.DataFrame | None

    @property
    def frame_size(self) -> tuple[int, int]:
        """``(width, height)`` of the frames."""
        return self.frames.frame_size

    @property
    def groundtruth_path(self) -> Path | None:
        """``groundtruth.tum`` beside the frames (read it with :func:`kfcore.evaluation.read_tum`)."""
        return self.companions.groundtruth_tum

    @property
    def frames_table_path(self) -> Path | None:
        """``frames.csv`` beside the frames."""
        return self.companions.frames_csv

    @property
    def scene_path(self) -> Path | None:
        """The simulator's ``scene.yaml`` beside the frames."""
        return self.companions.scene_yaml

    def timestamps(self) -> dict[int, float] | None:
        """Seconds per frame index from ``frames.csv``; ``None`` without one.

        Raises
        ------
        ValueError
            ``frames.csv`` has no ``timestamp`` column.
        """
        if self.frames_table is None:
            return None
        if "timestamp" not in self.frames_table.columns:
            raise ValueError(f"{self.frames_table_path} has no 'timestamp' column")
        return frame_timestamps(self.frames_table)


def _locate(path: Path) -> tuple[Path, tuple[Path, ...]]:
    """The frames of ``path`` and the folders to search for companion files, in order."""
    if path.is_dir() and (path / _FRAMES_FOLDER).is_dir():
        return path / _FRAMES_FOLDER, (path,)          # a `kf simulate` output folder
    if path.is_dir():
        return path, (path, path.parent)               # an image folder
    return path, (path.parent,)                        # a video file


def _camera_of(camera, companions: CompanionFiles) -> tuple[Camera | None, str | None]:
    if isinstance(camera, Camera):
        return camera, "given"
    if camera is not None:
        if not isinstance(camera, (str, os.PathLike)):
            raise ValueError(f"camera must be a kfcore.Camera or a camera file, got "
                             f"{type(camera).__name__}")
        path = Path(os.fspath(camera))
        return Camera.from_yaml(path), str(path)
    for found in (companions.camera_yaml, companions.scene_yaml):
        if found is not None:
            return Camera.from_yaml(found), str(found)
    return None, None


def open_input(path, *, camera=None, rectify: bool = True) -> Input:
    """Open a video file, an image folder or a ``kf simulate`` output folder.

    Parameters
    ----------
    path : str or os.PathLike
        What to open (see the module docstring).
    camera : kfcore.camera.Camera or str or os.PathLike, optional
        The frames' camera, or a camera file to read it from. Without it the
        camera is ``camera.yaml`` beside the frames, else the simulator's
        ``scene.yaml`` beside them, else ``None``.
    rectify : bool
        Rectify the frames of a camera with distortion or tilt (the default); ``False``
        gives the recorded frames (self-calibration, :mod:`kfcore.mapping.calibrate`).

    Returns
    -------
    Input

    Raises
    ------
    FileNotFoundError
        ``path`` or the camera file does not exist.
    ValueError
        One line naming the file and the problem: frames that cannot be read
        (:func:`kfcore.io.frame_source.open_frames`), a bad camera file
        (:meth:`kfcore.camera.Camera.from_yaml`), a camera of another size
        than the frames, an unreadable ``frames.csv``.
    """
    given = Path(os.fspath(path)).expanduser()
    if not given.exists():
        raise FileNotFoundError(f"{given}: no such file or folder (expected a video file, an image "
                                "folder or a `kf simulate` output folder)")
    frames_path, folders = _locate(given)
    frames = open_frames(frames_path)
    companions = find_companion_files(*folders)
    cam, camera_source = _camera_of(camera, companions)
    if cam is not None:
        first = frames.read(0)
        frames.close()
        try:
            check_frame_matches_camera(first, cam, name=f"frame 0 of {frames_path}")
        except ValueError as exc:
            raise ValueError(f"{exc}; camera from {camera_source}") from None
    table = (read_frames_table(companions.frames_csv, required=())
             if companions.frames_csv is not None else None)
    if rectify:
        frames = rectified_frames(frames, cam)
    return Input(path=given, frames_path=frames_path, frames=frames, camera=cam,
                 camera_source=camera_source, companions=companions, frames_table=table)
