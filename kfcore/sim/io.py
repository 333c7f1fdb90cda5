"""Writing a simulated run to disk: PNG frames, TUM ground truth, CSV, scene, MP4.

The output is written into a hidden sibling folder and renamed into place at
the end, so an interrupted run (Ctrl-C) leaves no half-written output folder.

Layout of ``out_dir``::

    frames/000000.png ...   one image per frame (gray or RGB)
    groundtruth.tum         timestamp x y z qx qy qz qw   (z = 0, yaw quaternion)
    odometry.tum            the robot's wheel odometry, same format and timestamps
    frames.csv              index,timestamp,x,y,heading,region,kidnapped
    scene.yaml              camera: (fx, fy, cx, cy, width, height, ceiling_height),
                            simulation: (run, seed, size, color, nuisances, odometry),
                            scene: (the scene)
    video.mp4               with video=True
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil

import cv2
from tqdm import tqdm
import yaml

from kfcore.io.tum import write_tum as write_tum_file

__all__ = ["write_run", "write_tum", "scene_document", "ODOMETRY_FILE"]

#: The wheel odometry of a run, beside ``groundtruth.tum``.
ODOMETRY_FILE = "odometry.tum"


class _NoAliasDumper(yaml.SafeDumper):
    """Writes an object that appears twice as two copies: the project's YAML reader
    (:func:`kfcore.yaml_files.read_yaml`) refuses anchors and aliases, so ``scene.yaml``
    must never hold one."""

    def ignore_aliases(self, data):
        return True


def write_tum(path, groundtruth) -> Path:
    """Write the ground truth table (``timestamp, x, y, heading``) as a TUM file (z = 0, rotation
    about z by the heading), with the project's one TUM writer (:func:`kfcore.io.tum.write_tum`)."""
    return write_tum_file(path, groundtruth["timestamp"].to_numpy(float),
                          groundtruth[["x", "y", "heading"]].to_numpy(float))


def scene_document(run) -> dict:
    """What ``scene.yaml`` holds: the camera block, the simulation settings, the scene."""
    cam = run.camera.to_dict()
    cam.update(camera_height=run.scene.camera.height, fov_deg=run.scene.camera.fov_deg,
               tilt_deg=run.scene.camera.tilt_deg,
               tilt_azimuth_deg=run.scene.camera.tilt_azimuth_deg)
    return {
        "camera": {k: (float(v) if isinstance(v, float) else v) for k, v in cam.items()},
        "simulation": {"run": run.run_name, "seed": run.seed, "size": list(run.size),
                       "color": run.color, "fps": float(run.fps), "frames": len(run),
                       "nuisances": run.nuisances.to_dict(),
                       "odometry": run.odometry_params.replace(seed=run.odometry.seed).to_dict()},
        "scene": run.scene.to_dict(),
    }


def write_run(run, out_dir, *, video: bool = False, progress: bool = True,
              overwrite: bool = False) -> Path:
    """Render every frame of ``run`` and write the output folder (layout in the module doc).

    Parameters
    ----------
    run : kfcore.sim.Run
    out_dir : path
        Created; must be empty or absent unless ``overwrite``.
    video : bool
        Also write ``video.mp4`` (MPEG-4 part 2, the run's frame rate).
    progress : bool
        Show a tqdm progress bar.
    overwrite : bool
        Replace an existing non-empty ``out_dir``.

    Returns
    -------
    pathlib.Path
        ``out_dir``.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"output path {out_dir} exists and is not a folder")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        raise ValueError(f"output folder {out_dir} is not empty (use overwrite / --overwrite)")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "frames").mkdir(parents=True)
    writer = None
    try:
        with open(tmp / "scene.yaml", "w", encoding="utf-8") as fh:
            yaml.dump(scene_document(run), fh, Dumper=_NoAliasDumper, sort_keys=False,
                      default_flow_style=None)
        run.groundtruth.to_csv(tmp / "frames.csv", index=False, float_format="%.6f")
        write_tum(tmp / "groundtruth.tum", run.groundtruth)
        odometry = run.odometry
        write_tum_file(tmp / ODOMETRY_FILE, odometry.timestamps, odometry.poses)
        if video:
            w, h = run.size
            writer = cv2.VideoWriter(str(tmp / "video.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                     float(run.fps), (w, h), isColor=True)
            if not writer.isOpened():
                raise ValueError("this OpenCV build cannot write MP4 video (mp4v)")
        bar = tqdm(total=len(run), desc=f"simulate {run.scene.name}/{run.run_name}", unit="frame",
                   disable=not progress)
        with bar:
            for frame in run.frames():
                img = frame.image
                bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if img.ndim == 3 else img
                if not cv2.imwrite(str(tmp / "frames" / f"{frame.index:06d}.png"), bgr):
                    raise ValueError(f"could not write frame {frame.index} under {tmp}")
                if writer is not None:
                    writer.write(bgr if bgr.ndim == 3 else cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR))
                bar.update(1)
        if writer is not None:
            writer.release()
            writer = None
        if out_dir.exists():
            trash = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}"
            out_dir.rename(trash)
            tmp.rename(out_dir)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            tmp.rename(out_dir)
    except BaseException:
        if writer is not None:
            writer.release()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir
