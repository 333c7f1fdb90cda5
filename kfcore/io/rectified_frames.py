"""A frame source whose frames are rectified: undistorted and levelled, before anything else.

:func:`rectified_frames` wraps the frames of a camera with lens distortion or a
tilted mount in :class:`RectifiedFrames`, which passes every frame it yields or
reads through the camera's :class:`kfcore.matching.rectify.Rectifier` (maps
built once). A level camera's frames are returned unwrapped. The input
resolver (:func:`kfcore.io.inputs.open_input`) does this for every command, so
keyframe extraction, localization and matching see the level camera
:meth:`kfcore.camera.Camera.level`.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from kfcore.camera import Camera
from kfcore.io.frame_source import FrameSource
from kfcore.matching.rectify import Rectifier, rectifier_for

__all__ = ["RectifiedFrames", "rectified_frames", "raw_frames"]


class RectifiedFrames(FrameSource):
    """The frames of ``source``, each rectified by ``rectifier`` (same indices, same size).

    Attributes
    ----------
    source : FrameSource
        The recorded frames.
    rectifier : Rectifier
    """

    kind = "rectified frames"

    def __init__(self, source: FrameSource, rectifier: Rectifier):
        super().__init__(source.path, gray=source.gray, resize=source.resize)
        self.source = source
        self.rectifier = rectifier
        self.native_size = source.native_size
        rectifier.camera.check_frame_size(*source.frame_size, name=f"the frames of {source.path}",
                                          whose="the camera to rectify them with")

    @property
    def frame_size(self) -> tuple[int, int]:
        return self.source.frame_size

    @property
    def n_frames(self) -> int | None:
        return self.source.n_frames

    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        for index, image in self.source:
            yield index, self.rectifier.apply(image)

    def read(self, index: int) -> np.ndarray:
        return self.rectifier.apply(self.source.read(index))

    def sha256(self) -> str:
        """The recorded frames' hash (the rectification is recorded with the camera)."""
        return self.source.sha256()

    def close(self) -> None:
        self.source.close()

    def __repr__(self) -> str:
        return f"RectifiedFrames({self.source!r}, {self.rectifier!r})"


def raw_frames(source: FrameSource) -> FrameSource:
    """The recorded frames under any rectification."""
    while isinstance(source, RectifiedFrames):
        source = source.source
    return source


def rectified_frames(source: FrameSource, camera: Camera | None) -> FrameSource:
    """``source``'s recorded frames rectified for ``camera`` (unwrapped for a level camera or none)."""
    source = raw_frames(source)
    if camera is None or camera.is_level:
        return source
    return RectifiedFrames(source, rectifier_for(camera))
