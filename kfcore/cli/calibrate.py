"""``kf calibrate VIDEO --camera camera.yaml --out camera-tilted.yaml``: the tilt, self-calibrated.

Reads the recorded frames of a study video (not rectified), keeps the pairs of
frames whose image moved enough, and finds the tilt of the mount (and, with
``--refine-focal``, a common scale of ``fx, fy``) under which their motions
are rigid (:func:`kfcore.mapping.calibrate_tilt`). Writes the camera file with
the estimated ``tilt_deg, tilt_azimuth_deg``, the rest as given (the lens
distortion included); ``kf build --camera camera-tilted.yaml`` then builds on
levelled frames. Too little motion is a one-line error; nothing is written then.
"""

from __future__ import annotations

from pathlib import Path
import sys

from kfcore.cli import UserError, arguments
from kfcore.io import open_input
from kfcore.mapping import CalibrationParams, calibrate_tilt

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="estimate the camera's tilt from a study video (self-calibration)",
        description="The tilt of the camera's mount (roll and pitch; seed 001's overhead-view "
                    "rectification) under which consecutive motions of the ceiling become rigid; "
                    "writes the camera file with it.")
    p.add_argument("input", metavar="VIDEO_OR_DIR",
                   help="video file, image folder, or a `kf simulate` output folder")
    p.add_argument("--camera", metavar="CAMERA.yaml", type=arguments.existing_file,
                   help="the frames' camera (fx .. ceiling_height, lens distortion k1 .. k3, p1, "
                        "p2); default: a camera.yaml or the simulator's scene.yaml beside the "
                        "frames. Its tilt, if any, is ignored (estimated)")
    p.add_argument("--out", required=True, metavar="CAMERA.yaml",
                   type=arguments.output_file(".yaml", ".yml"),
                   help="camera file to write, with the estimated tilt_deg, tilt_azimuth_deg")
    p.add_argument("--min-motion", dest="min_motion_px", metavar="PX",
                   type=arguments.from_rule(CalibrationParams, "min_motion_px"),
                   help=f"a frame pair is used when its image moved this far (pixels, default "
                        f"{CalibrationParams().min_motion_px:g})")
    p.add_argument("--max-pairs", dest="max_pairs",
                   type=arguments.from_rule(CalibrationParams, "max_pairs"),
                   help=f"at most this many frame pairs (default {CalibrationParams().max_pairs})")
    p.add_argument("--frame-step", dest="frame_step",
                   type=arguments.from_rule(CalibrationParams, "frame_step"),
                   help="read every N-th frame (default 1)")
    p.add_argument("--refine-focal", action="store_true",
                   help="also estimate a common scale of fx, fy (weakly observable: on the "
                        "simulated runs it is not, and the fit is refused)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.camera and Path(args.camera).resolve() == Path(args.out).resolve():
        raise UserError(f"--out names the camera file given ({args.out}); write another file")
    changes = {k: getattr(args, k) for k in ("min_motion_px", "max_pairs", "frame_step")
               if getattr(args, k) is not None}
    params = CalibrationParams(refine_focal=args.refine_focal, **changes)
    found = open_input(args.input, camera=args.camera, rectify=False)
    if found.camera is None:
        raise UserError("no camera: give --camera camera.yaml (fx, fy, cx, cy, width, height, "
                        "ceiling_height, and the lens distortion if any) or put a camera.yaml "
                        "beside the frames")
    given = found.camera
    result = calibrate_tilt(found.frames, given, params, name=str(found.frames_path))
    source = f"camera from {found.camera_source}" + (
        f" (its tilt {given.tilt_deg:g} deg ignored)" if given.is_tilted else "")
    comment = f"kf calibrate {found.frames_path}: {result.summary()}\n{source}"
    result.camera.write_yaml(args.out, comment=comment)
    # after the work: an error (too little motion) stays the one line on stderr
    print(f"kf calibrate: {found.frames_path}, {source}", file=sys.stderr)
    print(f"{result.summary()} -> {args.out}")
    return 0
