"""``kf match A B`` (one pair, every stage) and ``kf pairs DIR`` (the similarity table).

Camera, in this order (:func:`resolve_camera`; the command prints which one
it used):

1. ``--camera cam.yaml`` (keys fx, fy, cx, cy, width, height, ceiling_height,
   as :meth:`kfcore.Camera.to_dict` writes them; read by
   :meth:`kfcore.Camera.from_yaml`);
2. a ``camera.yaml`` beside the images;
3. when every image is one of the six real ``ceiling_pairs`` photographs,
   recognised by its bytes (SHA-256, :func:`kfcore.io.realdata.is_ceiling_pairs_photograph`;
   never by the folder's or the files' names), the camera their README gives
   (:func:`kfcore.io.realdata.ceiling_pairs_camera`), as the project README
   documents;
4. otherwise a 100-degree field-of-view camera under a 2.5 m ceiling, with a
   note that metres are then approximate.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path
import sys

import numpy as np
from tqdm import tqdm

from kfcore import Camera
from kfcore.cli import UserError, arguments
from kfcore.io import ceiling_pairs_camera, find_companion_files, is_ceiling_pairs_photograph
from kfcore.matching import (MatchParams, check_frame_matches_camera, compute_features, match,
                             read_frame)

__all__ = ["register", "resolve_camera", "list_images", "write_report", "IMAGE_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


# --------------------------------------------------------------------------- camera

def resolve_camera(camera_path, image_paths, shape) -> tuple[Camera, str]:
    """The camera to use for ``image_paths`` (one path or several, same folder) and where it
    came from (the module docstring's order)."""
    paths = [Path(image_paths)] if isinstance(image_paths, (str, os.PathLike)) else \
        [Path(p) for p in image_paths]
    if not paths:
        raise ValueError("resolve_camera needs at least one image path")
    h, w = shape[:2]
    if camera_path is not None:
        return Camera.from_yaml(camera_path), str(camera_path)
    beside = find_companion_files(paths[0].parent).camera_yaml
    if beside is not None:
        return Camera.from_yaml(beside), f"{beside} (beside the images)"
    if all(is_ceiling_pairs_photograph(p) for p in paths):
        cam = ceiling_pairs_camera()
        if (cam.width, cam.height) != (w, h):
            cam = cam.scaled(w, h)
        return cam, ("built-in camera of the real ceiling_pairs photographs (recognised by "
                     "their SHA-256; its README's fx, fy, cx, cy, 2.8 m ceiling; a camera.yaml "
                     "beside the images replaces it)")
    cam = Camera.from_fov(w, h, fov_deg=100.0, ceiling_height=2.5)
    return cam, ("assumed: 100 deg horizontal field of view, 2.5 m ceiling (metres approximate; "
                 "put a camera.yaml beside the images or give --camera)")


def _params(args):
    changes = {"search_radius": args.radius, "working_width": args.working_width}
    if args.features is not None:
        changes["feature_type"] = args.features
    return MatchParams(**changes)


# --------------------------------------------------------------------------- kf match

def _fmt(value, spec=".2f"):
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else \
        format(value, spec)


def _print_result(res, name_a, name_b, camera_source, out=None):
    out = sys.stdout if out is None else out  # the stream of the moment, not of the import
    print(f"A: {name_a}\nB: {name_b}\ncamera: {camera_source}", file=out)
    w = res.working_camera
    print(f"working image: {w.width} x {w.height}", file=out)
    print(f"S    = {res.similarity:.2f}", file=out)
    print(f"N_k  = {res.n_correct}", file=out)
    print(f"r    = {res.correlation:.4f}", file=out)
    print(f"features A / B = {len(res.features_a)} / {len(res.features_b)}, matches = "
          f"{res.n_matches}, ceiling points = {res.n_ceiling_points}", file=out)
    if res.fit is not None:
        du, dv = res.dt_px
        dx, dy = res.dt_m
        print(f"dH   = {res.dH_deg:.3f} deg  (heading of B minus heading of A; the image "
              f"content rotates by {-res.dH_deg:.3f} deg)", file=out)
        print(f"dt   = ({du:.2f}, {dv:.2f}) px = ({dx:.4f}, {dy:.4f}) m  (B in A's body frame)",
              file=out)
        print(f"fit residual = {res.fit.residual_px:.3f} px RMS over {res.fit.n_points} points",
              file=out)
    if res.overlap is not None:
        print(f"overlap = {100 * res.overlap.fraction:.1f} % of B", file=out)
    if res.blocks is not None:
        b = res.blocks
        print(f"blocks: {b.count('matched')} matched, {b.count('mismatched')} mismatched, "
              f"{b.count('excluded')} excluded (of {len(b)})", file=out)
    print(f"reason: {res.reason if res.reason else '-'}", file=out)


def write_report(res, path) -> Path:
    """Write a PNG figure of the stages of a :class:`MatchResult` (atomically)."""
    # matplotlib takes half a second to import and only --report needs it: imported here so
    # that every other `kf` command (all command modules load at start) does not pay for it.
    # A bare Figure renders a PNG with the Agg canvas whatever the pyplot backend is.
    from matplotlib.figure import Figure  # lazy: see above
    from matplotlib.patches import Rectangle  # lazy: see above

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"--report must be a .png file, got {path}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder of the report does not exist: {path.parent}")
    fig = Figure(figsize=(15, 9), dpi=100)
    axes = fig.subplots(2, 3).ravel()
    ia, ib = res.features_a.image, res.features_b.image
    for ax in axes:
        ax.set_axis_off()
    axes[0].imshow(ia, cmap="gray", vmin=0, vmax=255)
    axes[0].set_title(f"A: {len(res.features_a)} features")
    axes[1].imshow(ib, cmap="gray", vmin=0, vmax=255)
    axes[1].set_title(f"B: {len(res.features_b)} features, {res.n_matches} matches")
    if res.n_matches:
        pa, pb = res.points_a, res.points_b
        kept = res.ceiling.kept if res.ceiling is not None else np.zeros(len(pa), bool)
        for ax, p in ((axes[0], pa), (axes[1], pb)):
            ax.scatter(p[~kept, 0], p[~kept, 1], s=10, c="red", label="removed")
            ax.scatter(p[kept, 0], p[kept, 1], s=10, c="lime", label="ceiling points")
        axes[0].legend(loc="lower right", fontsize=8)
    if res.overlap is not None:
        axes[2].imshow(res.overlap.warped_a, cmap="gray", vmin=0, vmax=255)
        axes[2].contour(res.overlap.mask, levels=[0.5], colors="yellow", linewidths=1)
        axes[2].set_title(f"A warped into B, overlap {100 * res.overlap.fraction:.0f} %")
    if res.blocks is not None:
        axes[3].imshow(ib, cmap="gray", vmin=0, vmax=255)
        b = res.blocks
        colours = {"matched": "lime", "mismatched": "red"}
        m, n = b.block_shape
        for k in np.flatnonzero(b.status != "excluded"):
            r, c = b.origins[k] + b.displacement[k]
            axes[3].add_patch(Rectangle((c - 0.5, r - 0.5), n, m, fill=False, lw=0.6,
                                        edgecolor=colours[b.status[k]]))
        axes[3].set_title(f"blocks: {b.count('matched')} matched (green), "
                          f"{b.count('mismatched')} mismatched (red)")
    if res.rebuilt_a is not None:
        shown = np.where(res.rebuilt_mask, res.rebuilt_a, np.nan)
        axes[4].imshow(shown, cmap="gray", vmin=0, vmax=255)
        axes[4].set_title("rebuilt overlap of A")
    text = [f"S = {res.similarity:.2f}", f"N_k = {res.n_correct}", f"r = {res.correlation:.4f}"]
    if res.fit is not None:
        text += [f"dH = {res.dH_deg:.3f} deg", "dt = ({:.1f}, {:.1f}) px".format(*res.dt_px),
                 "dt = ({:.3f}, {:.3f}) m".format(*res.dt_m),
                 f"residual = {res.fit.residual_px:.2f} px ({res.fit.n_points} points)"]
    text.append(f"reason: {res.reason or '-'}")
    axes[5].text(0.02, 0.95, "\n".join(text), va="top", family="monospace", fontsize=11,
                 transform=axes[5].transAxes)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        fig.savefig(tmp, format="png")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _run_match(args) -> int:
    params = _params(args)
    pa, pb = Path(args.image_a), Path(args.image_b)
    fa, fb = read_frame(pa), read_frame(pb)
    camera, source = resolve_camera(args.camera, [pa, pb], fa.shape)
    res = match(fa, fb, camera, params)
    if args.json:
        print(json.dumps({"a": str(pa), "b": str(pb), "camera": source, **res.summary()}))
    else:
        _print_result(res, pa, pb, source)
    if args.report:
        out = write_report(res, args.report)
        print(f"report written to {out}", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- kf pairs

def list_images(folder) -> list[Path]:
    """Image files of a folder (by suffix), sorted by name."""
    folder = Path(folder)
    if not folder.exists():
        raise FileNotFoundError(f"folder not found: {folder}")
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder")
    return sorted(p for p in folder.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."))


def _run_pairs(args) -> int:
    paths = list_images(args.folder)
    if len(paths) < 2:
        raise UserError(f"{args.folder} holds {len(paths)} image(s); need at least 2")
    params = _params(args)
    first = read_frame(paths[0])
    camera, source = resolve_camera(args.camera, paths, first.shape)
    features = {}
    for p in tqdm(paths, desc="features", unit="frame", disable=args.quiet, file=sys.stderr):
        frame = read_frame(p)
        try:
            check_frame_matches_camera(frame, camera, name=p.name)
        except ValueError as exc:
            raise UserError(f"{exc}; camera from {source}") from None
        features[p] = compute_features(frame, params, name=p.name)
    rows = []
    pairs = list(itertools.combinations(paths, 2))
    for a, b in tqdm(pairs, desc="pairs", unit="pair", disable=args.quiet, file=sys.stderr):
        res = match(None, None, camera, params, features_a=features[a], features_b=features[b])
        rows.append((a.name, b.name, res))
    if args.json:
        print(json.dumps({"folder": str(args.folder), "camera": source,
                          "pairs": [{"a": a, "b": b, **r.summary()} for a, b, r in rows]}))
        return 0
    print(f"camera: {source}")
    width = max(len(p.name) for p in paths)
    print(f"{'A':<{width}}  {'B':<{width}}  {'S':>8}  {'N_k':>5}  {'r':>6}  {'dH deg':>8}  "
          f"{'dx m':>7}  {'dy m':>7}  reason")
    for a, b, r in sorted(rows, key=lambda t: -t[2].similarity):
        dx, dy = r.dt_m
        print(f"{a:<{width}}  {b:<{width}}  {r.similarity:8.2f}  {r.n_correct:5d}  "
              f"{r.correlation:6.3f}  {_fmt(r.dH_deg, '8.2f'):>8}  {_fmt(float(dx), '7.3f'):>7}  "
              f"{_fmt(float(dy), '7.3f'):>7}  {r.reason or '-'}")
    return 0


# --------------------------------------------------------------------------- registration

def _common(parser):
    defaults = MatchParams()
    parser.add_argument("--camera", metavar="CAM.yaml", type=arguments.existing_file,
                        help="camera file (fx, fy, cx, cy, width, height, ceiling_height)")
    parser.add_argument("--features", choices=("orb", "sift"), help="feature type (default orb)")
    parser.add_argument("--radius", metavar="R", default=defaults.search_radius,
                        type=arguments.from_rule(MatchParams, "search_radius",
                                                 none_words=("none", "all")),
                        help=f"SAD search radius in working pixels (default "
                             f"{defaults.search_radius}), or 'none' for exhaustive")
    parser.add_argument("--working-width", metavar="W", default=defaults.working_width,
                        type=arguments.from_rule(MatchParams, "working_width"),
                        help=f"downsample wider frames to this width (default "
                             f"{defaults.working_width}; 'none' = full)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def register(subparsers) -> None:
    p = subparsers.add_parser("match", help="match two frames and print S, N_k, r, dH, dt",
                              description="Content-based matching of two upward-looking "
                                          "frames (section 3.1 of the paper).")
    p.add_argument("image_a", metavar="A", help="first frame (image file)")
    p.add_argument("image_b", metavar="B", help="second frame (image file)")
    _common(p)
    p.add_argument("--report", metavar="OUT.png", type=arguments.output_file(".png"),
                   help="write a PNG figure of every stage")
    p.set_defaults(func=_run_match)

    q = subparsers.add_parser("pairs", help="similarity table of every pair of images in a folder",
                              description="Match every pair of images of a folder and print "
                                          "their similarity, best first.")
    q.add_argument("folder", metavar="DIR", help="folder of image files")
    _common(q)
    q.add_argument("--quiet", action="store_true", help="no progress bars")
    q.set_defaults(func=_run_pairs)
