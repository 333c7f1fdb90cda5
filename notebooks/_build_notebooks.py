"""Generate the three exploration notebooks of ``notebooks/`` from plain Python.

The notebooks are JSON; this script keeps their cells as readable text, so a
review or a change happens here and the ``.ipynb`` files are regenerated::

    .venv/bin/python notebooks/_build_notebooks.py           # write the .ipynb files
    .venv/bin/python notebooks/_build_notebooks.py --check   # exit 1 if they differ

The written notebooks have no outputs and no execution counts (what git
keeps); cell ids are fixed (``<notebook>-<n>``) so regenerating an unchanged
notebook changes nothing. ``tests/test_notebooks_clean.py`` checks both.

Every notebook reads two environment variables:

``KFMAP_NOTEBOOK_QUICK=1``
    the small settings the test suite uses (fewer sweep points, a subset of
    frames; each notebook says which);
``KFMAP_NOTEBOOK_OUT=DIR``
    where the notebook writes what it makes (maps, frames); default: a new
    temporary folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import textwrap

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

#: tag of the last cell of each notebook: it prints one line
#: ``KFMAP_SUMMARY {json}`` that tests/test_notebooks.py reads.
SUMMARY_TAG = "summary"
SUMMARY_MARKER = "KFMAP_SUMMARY "


def _md(text: str):
    return ("md", textwrap.dedent(text).strip("\n"), [])


def _code(text: str, *tags: str):
    return ("code", textwrap.dedent(text).strip("\n"), list(tags))


SETUP = '''
import json
import math
import os
from pathlib import Path
import tempfile
import time
import warnings

import holoviews as hv
import numpy as np
import pandas as pd
from tqdm import TqdmWarning

hv.extension("bokeh")
# tqdm.auto asks for ipywidgets in a notebook; its text bars are fine here
warnings.filterwarnings("ignore", category=TqdmWarning)

from workbench import plots  # the workbench's plot builders: the same figures as the app

QUICK = os.environ.get("KFMAP_NOTEBOOK_QUICK", "").strip() not in ("", "0")
OUT = Path(os.environ.get("KFMAP_NOTEBOOK_OUT") or tempfile.mkdtemp(prefix="kfmap-notebook-"))
OUT.mkdir(parents=True, exist_ok=True)
pd.set_option("display.precision", 3)
print(f"quick mode: {QUICK}; writing into {OUT}")


def underlay(plot, *layers, **options):
    """``layers`` drawn under a workbench plot, keeping its size, axes and legend."""
    kept = hv.Store.lookup_options("bokeh", plot, "plot").kwargs
    flat = [el for layer in (*layers, plot)
            for el in (layer.values() if isinstance(layer, hv.Overlay) else [layer])]
    return hv.Overlay(flat).opts(**{**kept, **options})
'''


# ---------------------------------------------------------------------------
# 01: matching
# ---------------------------------------------------------------------------
NB01 = [
    _md('''
    # 01 · Matching two ceiling frames, stage by stage

    The heart of the method (section 3.1 of Cao et al. 2017, read as in
    `../shared/docs/method.md`): given two frames **A** and **B** of a camera
    looking straight up, how much ceiling do they share? `kfcore.match` answers
    with the similarity **S = N_k · r** (eq. 23) and keeps every intermediate.
    This notebook walks through those intermediates on one simulated pair whose
    true poses are known, with the **same plots as the workbench's pair
    inspector** (they come from `workbench.plots`), then sweeps the overlap and
    a parameter, and ends on a real pair of ceiling images.

    What to look for:

    1. **features** (ORB) in both frames;
    2. **ceiling points** (eq. 17-19): matches whose pairwise distances agree in A
       and B, kept in green; matches on walls or furniture break that and are
       removed (red), the paper's Fig. 6;
    3. the **rigid fit** (eq. 5): rotation + translation of the ceiling, compared
       here with the ground truth;
    4. **A warped over B** and the **overlap mask** (Fig. 4c-f);
    5. the **subblocks** of the overlap matched by SAD (eq. 20), coloured by status
       (matched / mismatched by the threshold of eq. 21-22 / excluded), with their
       displacement arrows;
    6. the **rebuilt overlap of A** beside B's overlap (Fig. 8-9), and S.

    Run it with `KFMAP_NOTEBOOK_QUICK=1` for the short version the tests execute.
    '''),
    _code(SETUP),
    _md('''
    ## The pair

    The `tiny` preset of the simulator: one room and a short corridor, 86 study
    frames at 320 x 240, rendered on demand with exact ground truth. A
    `workbench.session.Session` holds the frames, the camera and the matching
    parameters; a `PairState` runs `kfcore.match` on its frames A and B (and
    re-runs it when one of them or a parameter changes, as in the app). Frame B
    is the one about 1 m further along the path than frame A.
    '''),
    _code('''
    from kfcore import relative
    from workbench.session import PairState, Session

    session = Session.from_preset("tiny", run="study")
    camera = session.camera
    gt = session.groundtruth
    poses = gt[["x", "y", "heading"]].to_numpy(float)

    A = 10
    travelled = np.hypot(*(poses[:, :2] - poses[A, :2]).T)
    B = A + 1 + int(np.argmin(np.abs(travelled[A + 1:] - 1.0)))
    session.param.update(frame_a=A, frame_b=B)
    pair = PairState(session)          # runs kfcore.match(frame A, frame B)
    res = pair.result
    true_rel = relative(poses[A], poses[B])  # pose of B in A's body frame (m, m, rad)
    print(camera)
    print(f"A = frame {A} at {poses[A].round(3)}, B = frame {B} at {poses[B].round(3)}")
    print(f"true motion of B in A: dx = {true_rel[0]:.3f} m, dy = {true_rel[1]:.3f} m, "
          f"dH = {math.degrees(true_rel[2]):.2f} deg")
    (plots.frame_image(session.frame(A), title=f"frame A = {A}")
     + plots.frame_image(session.frame(B), title=f"frame B = {B}"))
    '''),
    _md('''
    ## 1. Features

    ORB keypoints (the paper's SURF is not in any OpenCV wheel; SIFT is an
    option, `MatchParams(feature_type="sift")`), computed once per frame and
    cached by the session. Descriptor matches use a ratio test.
    '''),
    _code('''
    fa, fb = res.features_a, res.features_b
    print(f"{len(fa)} keypoints in A, {len(fb)} in B, {res.n_matches} descriptor matches")
    (plots.keypoints_plot(fa.image, fa.keypoints, title="keypoints of A")
     + plots.keypoints_plot(fb.image, fb.keypoints, title="keypoints of B"))
    '''),
    _md('''
    ## 2. Ceiling points (eq. 17-19)

    The ceiling is a plane: between A and B its points move rigidly, so the
    distance between any two of them is the same in both frames. A point on a
    wall, a window or the cupboard is at another height and breaks that. The
    largest set of matches whose pairwise distances agree is kept (green); the
    rest is removed (red crosses).
    '''),
    _code('''
    cp = res.ceiling
    print(f"{cp.n_kept} ceiling points kept, {int(cp.removed.sum())} matches removed")
    (plots.ceiling_points_plot(fa.image, fa.keypoints, res.matches, cp.kept, side=0,
                               title=f"A: {cp.n_kept} kept, {int(cp.removed.sum())} removed")
     + plots.ceiling_points_plot(fb.image, fb.keypoints, res.matches, cp.kept, side=1,
                                 title="B: the same matches"))
    '''),
    _md('''
    The ground truth tells which matches really follow the ceiling's motion:
    the true relative pose predicts where each point of A lands in B. A match
    off by more than 3 px is not a ceiling point (or a wrong match).
    '''),
    _code('''
    from kfcore import motion_from_relative_pose

    alpha_true, tau_true = motion_from_relative_pose(true_rel)
    M_true = res.working_camera.motion_matrix_pixels(alpha_true, tau_true)
    predicted = res.points_a @ M_true[:, :2].T + M_true[:, 2]
    follows = np.hypot(*(predicted - res.points_b).T) <= 3.0
    ceiling_check = pd.crosstab(pd.Series(np.where(cp.kept, "kept", "removed"), name="selection"),
                                pd.Series(np.where(follows, "follows the true motion",
                                                   "does not"), name="ground truth"))
    ceiling_precision = float(follows[cp.kept].mean())
    ceiling_recall = float(cp.kept[follows].mean())
    print(f"precision {ceiling_precision:.3f} (kept points that follow the true motion), "
          f"recall {ceiling_recall:.3f} (points following it that were kept)")
    ceiling_check
    '''),
    _md('''
    ## 3. Rigid fit (eq. 5)

    Least-squares rotation and translation (no scale) of the kept points, in
    metres on the ceiling (`kfcore/camera.py` fixes every sign). Against the
    simulator's ground truth:
    '''),
    _code('''
    est = res.relative_pose
    fit_table = pd.DataFrame({
        "estimate": [est[0], est[1], math.degrees(est[2])],
        "truth": [true_rel[0], true_rel[1], math.degrees(true_rel[2])],
    }, index=["dx (m)", "dy (m)", "dH (deg)"])
    fit_table["error"] = fit_table["estimate"] - fit_table["truth"]
    print(f"{res.fit.n_points} points, RMS residual {res.fit.residual_px:.2f} px; "
          f"dt = {np.hypot(*res.dt_px):.1f} px = {np.hypot(*res.dt_m):.3f} m")
    fit_table
    '''),
    _md('''
    ## 4. A over B, and the overlap mask (Fig. 4c-f)

    A is warped into B's frame with that motion. In the composite, warped A is
    magenta and B green: where they agree the picture is gray. The mask is the
    part of B that A also sees; only that part is compared next.
    '''),
    _code('''
    ov = res.overlap
    (plots.warped_overlay_plot(ov.warped_a, fb.image, ov.mask)
     + plots.mask_plot(ov.mask))
    '''),
    _md('''
    ## 5. Subblocks (eq. 20-22)

    The overlap is cut into blocks; each block of warped A is searched in B by
    the sum of absolute differences (radius `search_radius` px, or exhaustive).
    After the rigid alignment a ceiling block should hardly move; one whose
    displacement exceeds the position-dependent threshold dP(x, y) of eq. 22
    (it grows towards the border, where walls distort) is **mismatched**.
    Flat blocks (no texture) and blocks outside the mask are **excluded**.
    Arrows show the displacement, 3 times longer than it is.
    '''),
    _code('''
    blk = res.blocks
    counts = {s: blk.count(s) for s in ("matched", "mismatched", "excluded")}
    print(f"{blk.grid_shape[0]} x {blk.grid_shape[1]} blocks of {blk.block_shape} px, "
          f"SAD radius {blk.radius}, method {blk.method!r}: {counts}")
    plots.block_grid_plot(fb.image, blk.origins, blk.block_shape, blk.displacement, blk.status,
                          width=480)
    '''),
    _md('''
    ## 6. Rebuilt overlap and S (eq. 23)

    Every block placed where it matched gives the rebuilt overlap of A; next to
    it B's overlap. `r` is their Pearson correlation over the matched blocks,
    `N_k` the number of matched blocks, and **S = N_k · r**.
    '''),
    _code('''
    print(f"S = N_k x r = {res.n_correct} x {res.correlation:.3f} = {res.similarity:.1f}")
    plots.rebuilt_plot(res.rebuilt_a, fb.image, ov.mask)
    '''),
    _md('''
    Everything above is kept in the `MatchResult`; `summary()` gives it as
    plain numbers (what `kf match` prints):
    '''),
    _code('''
    print(json.dumps(res.summary(), indent=1))
    '''),
    _md('''
    ## Sweep: S against overlap

    Frame A stays; B walks along the path. S falls as the shared ceiling shrinks,
    which is what the keyframe rule of notebook 02 relies on (the next keyframe
    is the last frame whose S is still at least half of S_max). The session
    caches every frame's features, so each point is one match.
    (Quick mode: every third frame.)
    '''),
    _code('''
    step = 3 if QUICK else 1
    rows = []
    for b in range(A + 1, session.n_frames, step):
        r = session.match_frames(A, b)
        rows.append({"B": b, "true distance (m)": float(travelled[b]),
                     "overlap": 0.0 if r.overlap is None else r.overlap.fraction,
                     "S": r.similarity, "N_k": r.n_correct, "r": r.correlation,
                     "reason": r.reason or ""})
    sweep = pd.DataFrame(rows)
    s_vs_distance = hv.Curve(sweep, "true distance (m)", "S").opts(
        title=f"S of frame {A} against the frames after it", width=420, height=280,
        tools=["hover"]) * hv.Scatter(sweep, "true distance (m)", "S").opts(size=5)
    s_vs_overlap = hv.Scatter(sweep, "overlap", ["S", "B"]).opts(
        title="S against the overlap share of B", width=420, height=280, size=6,
        color="B", cmap="viridis", colorbar=True, tools=["hover"], xlabel="overlap (share of B)")
    display(sweep.iloc[:: max(1, len(sweep) // 8)])
    s_vs_distance + s_vs_overlap
    '''),
    _md('''
    ## Sweep: a matching parameter

    The same pair with other subblock sizes: smaller blocks give more of them
    (larger N_k) but each is less distinctive. Changing a parameter in the pair
    inspector re-runs exactly this (`Session.set_match_param`).
    '''),
    _code('''
    import dataclasses

    sizes = [8, 16, 24] if QUICK else [8, 12, 16, 20, 24, 32]
    prows = []
    for size in sizes:
        p = dataclasses.replace(session.match_params, block_shape=(size, size))
        r = session.match_frames(A, B, p)
        prows.append({"block size (px)": size, "blocks": int(r.blocks.status.size),
                      "N_k": r.n_correct, "r": r.correlation, "S": r.similarity})
    block_sweep = pd.DataFrame(prows)
    display(block_sweep)
    (hv.Curve(block_sweep, "block size (px)", "S", label="S")
     * hv.Curve(block_sweep, "block size (px)", "N_k", label="N_k")).opts(
        title=f"frames {A} / {B}: S and N_k against the block size", width=480, height=260,
        legend_position="top_right", ylabel="S, N_k")
    '''),
    _md('''
    ## Frames with nothing in common

    The frame of the path farthest from A (in the corridor, another ceiling) gives
    S = 0 with a reason, or a small S; never an exception.
    '''),
    _code('''
    far = int(np.argmax(travelled))
    r_far = session.match_frames(A, far)
    print(f"A = {A} vs frame {far} ({travelled[far]:.2f} m away): S = {r_far.similarity:.1f}, "
          f"N_k = {r_far.n_correct}, reason: {r_far.reason}")
    '''),
    _md('''
    ## A real pair

    The six real ceiling images of `../shared/data/real/ceiling_pairs` (an office
    ceiling: tile grid, lamp panels, an AC outlet; 1288 x 964, matched at a
    working width of 640 px) when they are present beside the project. First
    the stages of the known pair pg1 / pg2, then the similarity of every pairing:
    each known pair (pg1/pg2, pg3/pg4, pg5/pg6) should beat every non-pair of
    its frames, although the tiles and lamps repeat in every frame.

    Sign: our dH is `h_B - h_A` (`kfcore/camera.py`); the folder's README gives the
    content rotation, the opposite sign (~13 deg for pg1/pg2 reads as dH ~ -13 deg).
    '''),
    _code('''
    import cv2
    import kfcore
    from kfcore.io.realdata import CEILING_FRAMES, CEILING_PAIRS, README_ROTATION_DEG, \\
        ceiling_pairs_camera, default_ceiling_pairs_dir

    REAL = Path(os.environ.get("KFMAP_REAL_PAIRS") or default_ceiling_pairs_dir())
    real = None
    if (REAL / "pg1.png").is_file():
        real_cam = ceiling_pairs_camera()
        imgs = {n: cv2.imread(str(REAL / f"{n}.png"), cv2.IMREAD_GRAYSCALE) for n in CEILING_FRAMES}
        params = kfcore.MatchParams()
        feats = {n: kfcore.compute_features(im, params) for n, im in imgs.items()}
        real = kfcore.match(imgs["pg1"], imgs["pg2"], real_cam, params,
                            features_a=feats["pg1"], features_b=feats["pg2"])
        ra, rb = real.features_a, real.features_b
        print(f"pg1 / pg2: S = {real.similarity:.1f} = {real.n_correct} x {real.correlation:.3f}, "
              f"dH = {real.dH_deg:.2f} deg (README: ~{README_ROTATION_DEG[('pg1', 'pg2')]:g} deg, "
              f"opposite sign), {real.n_ceiling_points} ceiling points")
        real_plot = (
            plots.ceiling_points_plot(ra.image, ra.keypoints, real.matches, real.ceiling.kept,
                                      side=0, title="pg1: ceiling points")
            + plots.warped_overlay_plot(real.overlap.warped_a, rb.image, real.overlap.mask,
                                        title="pg1 aligned over pg2")
            + plots.block_grid_plot(rb.image, real.blocks.origins, real.blocks.block_shape,
                                    real.blocks.displacement, real.blocks.status)
            + plots.rebuilt_plot(real.rebuilt_a, rb.image, real.overlap.mask)).cols(2)
    else:
        real_plot = plots.empty_plot(f"no real images at {REAL}")
        print(f"the real images are not at {REAL}: this section is skipped")
    real_plot
    '''),
    _code('''
    real_table = None
    if real is not None:
        names = list(CEILING_FRAMES)
        table = pd.DataFrame(np.nan, index=names, columns=names)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                r = kfcore.match(imgs[a], imgs[b], real_cam, params,
                                 features_a=feats[a], features_b=feats[b])
                table.loc[a, b] = table.loc[b, a] = r.similarity
        real_table = table
        pairs_win = {f"{a}/{b}": bool(table.loc[a, b] > max(
            table.loc[a].drop([a, b]).max(), table.loc[b].drop([a, b]).max()))
            for a, b in CEILING_PAIRS}
        print("each known pair beats every non-pair of its frames:", pairs_win)
        display(table.round(1))
    '''),
    _md('''
    ## The same view, interactive

    The pair inspector of the app, on this session: with a live kernel, move
    the sliders or change a parameter and every panel follows. (In a static
    copy of the notebook it shows its first state.)
    '''),
    _code('''
    import panel as pn

    pn.extension()
    from workbench.views import PairInspector

    pn.panel(PairInspector(state=pair))  # pn.panel: the layout, without the state's long repr
    '''),
    _code('''
    summary = {
        "frame_a": A, "frame_b": B, "S": res.similarity, "N_k": res.n_correct,
        "r": res.correlation,
        "dH_error_deg": float(fit_table.loc["dH (deg)", "error"]),
        "dxy_error_m": float(np.hypot(*fit_table["error"].to_numpy()[:2])),
        "ceiling_kept": int(cp.n_kept), "ceiling_removed": int(cp.removed.sum()),
        "ceiling_precision": ceiling_precision, "ceiling_recall": ceiling_recall,
        "blocks": counts, "sweep_points": len(sweep),
        "sweep_S_first": float(sweep["S"].iloc[0]), "sweep_S_last": float(sweep["S"].iloc[-1]),
        "block_sweep_S": block_sweep["S"].round(3).tolist(),
        "far_frame_S": r_far.similarity, "far_frame_distance_m": float(travelled[far]),
        "real": None if real is None else {
            "S_pg1_pg2": real.similarity, "dH_deg_pg1_pg2": real.dH_deg,
            "pairs_win": pairs_win},
    }
    print("KFMAP_SUMMARY " + json.dumps(summary, default=float))
    ''', SUMMARY_TAG),
]


# ---------------------------------------------------------------------------
# 02: keyframes and the map
# ---------------------------------------------------------------------------
NB02 = [
    _md('''
    # 02 · Keyframes, the global map, the mosaic and the zarr store

    From a study video to a keyframe map (section 3.2 and eq. 24 of the paper,
    read as in `../shared/docs/method.md`), on the simulator's `tiny` building:

    1. **keyframe extraction**: frame 0 is keyframe 0; each keyframe is compared
       with its next W = 50 frames; S_max is the best similarity, and the next
       keyframe is the **last frame after the S_max frame whose S is still at
       least 0.5 x S_max**, so consecutive keyframes share about half their view;
    2. the **global map**: the relative pose of consecutive keyframes from their
       ceiling points, chained by SE(2) composition, compared with ground truth;
    3. the **ceiling mosaic**: keyframes drawn at their global poses (Fig. 17);
    4. the **map store** (zarr 3), read back with plain `zarr` and `xarray`, without
       kfcore (layout in `docs/map-store.md`).

    The plots are the workbench's (`workbench.plots`): the keyframe stepper's
    similarity curve, thumbnails and keyframe strip, the map view's poses over
    the mosaic. `KFMAP_NOTEBOOK_PRESET` picks another preset (default `tiny`).
    '''),
    _code(SETUP),
    _md('''
    ## The study run

    The simulator renders the study run and writes it as `kf simulate` does:
    `frames/000000.png ...`, `frames.csv` (ground truth: pose, region), `scene.yaml`
    (with the camera). The map is built from that folder, streamed.
    '''),
    _code('''
    from kfcore import sim
    from kfcore.io.frame_source import open_frames

    PRESET = os.environ.get("KFMAP_NOTEBOOK_PRESET", "tiny")
    study = sim.simulate(PRESET, run="study", size=(320, 240), seed=0)
    study_dir = sim.write_run(study, OUT / "study", progress=False, overwrite=True)
    camera, scene = study.camera, study.scene
    gt = study.groundtruth
    poses_true = gt[["x", "y", "heading"]].to_numpy(float)
    print(f"preset {PRESET!r}: {len(study)} frames in {study_dir}; {camera}")


    def scene_outline(scene):
        """The rooms and corridors of a simulator scene (outlines and names)."""
        outline = hv.Path([np.vstack([s.polygon, s.polygon[:1]]) for s in scene.spaces],
                          kdims=["x", "y"]).opts(color="#888888", line_width=1)
        centres = np.array([s.polygon.mean(0) for s in scene.spaces])
        names = hv.Labels((centres[:, 0], centres[:, 1], [s.name for s in scene.spaces]),
                          kdims=["x", "y"], vdims=["name"]).opts(text_color="#888888",
                                                                 text_font_size="9pt")
        return outline * names


    (scene_outline(scene) * hv.Path([poses_true[:, :2]], kdims=["x", "y"],
                                    label="study path").opts(color="#1f77b4", line_width=2)
     ).opts(title="the site and the study path (ground truth)", width=560,
            height=int(560 * 0.55), data_aspect=1, xlabel="x (m)", ylabel="y (m)")
    '''),
    _md('''
    ## Keyframe extraction, window by window

    `kfcore.mapping.keyframes.extract_keyframes` streams the frames once through
    `iter_windows`, the generator the app's keyframe stepper drives one window
    at a time: for each keyframe, the similarity curve of its window, S_max, the
    chosen next keyframe and why. Only a window of frames and their features is
    in memory, whatever the length of the video.
    '''),
    _code('''
    from kfcore.mapping.keyframes import extract_keyframes, select_next_keyframe

    WINDOW, RATIO = 50, 0.5
    frames_src = open_frames(study_dir / "frames")
    t0 = time.perf_counter()
    extraction = extract_keyframes(frames_src, camera, window=WINDOW, ratio=RATIO)
    print(f"{len(extraction)} keyframes from {extraction.frames_read} frames "
          f"({100 * extraction.keyframe_share:.1f} %) in {time.perf_counter() - t0:.1f} s")
    kf_frame = extraction.frame_indices
    pd.DataFrame([{"keyframe": w.keyframe, "frame": kf_frame[w.keyframe],
                   "segment": extraction.segments[w.keyframe],
                   "window": f"{w.frame_indices[0]}-{w.frame_indices[-1]}"
                   if len(w.frame_indices) else "-",
                   "S_max": w.s_max, "next keyframe": w.chosen_frame, "why": w.reason}
                  for w in extraction.windows])
    '''),
    _md('''
    The curves: S of each keyframe against the frames of its window, the S_max
    line and the 0.5 x S_max line; the red diamond is the chosen next keyframe.
    With more than a few windows, a slider picks one.
    '''),
    _code('''
    curves = {w.keyframe: plots.similarity_curve_plot(
        w.frame_indices, w.similarity, s_max=w.s_max, ratio=RATIO, chosen_frame=w.chosen_frame,
        keyframe_frame=kf_frame[w.keyframe], width=560, height=220,
        title=f"keyframe {w.keyframe} (frame {kf_frame[w.keyframe]}): next keyframe "
              f"{w.chosen_frame} ({w.reason})") for w in extraction.windows}
    if len(curves) <= 4:
        curve_plot = hv.Layout(list(curves.values())).cols(1)
    else:
        curve_plot = hv.HoloMap(curves, kdims=["keyframe"])
    curve_plot
    '''),
    _md('''
    The rule is a pure function of a curve (`select_next_keyframe`), so it can
    be checked on its own: applied to the first window's curve it picks the same
    frame as the extraction did. Below, that window's frames.
    '''),
    _code('''
    w = extraction.windows[0]
    sel = select_next_keyframe(w.similarity, ratio=RATIO)
    print(sel)
    assert sel.offset is None or w.frame_indices[sel.offset] == w.chosen_frame
    plots.thumbnails_plot([frames_src.read(int(i)) for i in w.frame_indices], list(w.frame_indices),
                          highlight=[] if w.chosen_frame is None else [w.chosen_frame],
                          columns=10, thumb_width=56,
                          title="the window of keyframe 0 (next keyframe framed in red)",
                          width=620)
    '''),
    _md('''
    ## The global map

    `kfcore.mapping.global_map.map_from_extraction` links consecutive keyframes by their
    relative pose (ceiling points, metres), chains the global poses by SE(2)
    composition from the first keyframe's pose (here the true start pose, so
    the map and the ground truth share one frame), refines them with the loop
    closures it finds, and records every window and link with the provenance.
    (`build_map` does the extraction and this in one call, as `kf build` does.)
    Against the true poses of the keyframes' frames:
    '''),
    _code('''
    from kfcore.mapping.global_map import map_from_extraction
    from kfcore.keyframe_map import make_provenance

    t0 = time.perf_counter()
    kmap = map_from_extraction(
        extraction, camera, None, origin=poses_true[0],
        provenance=make_provenance(study_dir / "frames", source_sha256=frames_src.sha256(),
                                   command="notebooks/02_keyframes_and_map.ipynb"))
    print(f"map: {len(kmap)} keyframes ({100 * len(kmap) / len(study):.1f} % of the frames), "
          f"{kmap.n_segments} segment(s), {len(kmap.links)} links, "
          f"in {time.perf_counter() - t0:.1f} s")
    truth = poses_true[kmap.frame_indices]
    kf_err = np.hypot(*(kmap.poses[:, :2] - truth[:, :2]).T)
    kf_table = pd.DataFrame({"frame": kmap.frame_indices, "x (m)": kmap.poses[:, 0],
                             "y (m)": kmap.poses[:, 1],
                             "heading (deg)": np.degrees(kmap.poses[:, 2]),
                             "true x": truth[:, 0], "true y": truth[:, 1],
                             "position error (m)": kf_err,
                             "heading error (deg)": np.degrees(
                                 (kmap.poses[:, 2] - truth[:, 2] + np.pi) % (2 * np.pi) - np.pi)})
    links = pd.DataFrame([{"link": f"{l.src} -> {l.dst}", "dx (m)": l.relative_pose[0],
                           "dy (m)": l.relative_pose[1],
                           "dH (deg)": math.degrees(l.relative_pose[2]),
                           "ceiling points": l.n_points, "residual (px)": l.residual_px,
                           "S": l.similarity} for l in kmap.links])
    display(kf_table)
    display(links)
    plots.keyframe_strip_plot(kmap.images, kmap.frame_indices, rows=None, columns=8,
                              thumb_width=72, width=640)
    '''),
    _code('''
    truth_layer = (hv.Path([poses_true[:, :2]], kdims=["x", "y"], label="true path").opts(
                       color="#444444", line_dash="dashed", line_width=1)
                   * hv.Points(truth[:, :2], kdims=["x", "y"], label="true keyframe poses").opts(
                       color="#2ca02c", size=12, marker="square", fill_alpha=0))
    underlay(plots.map_plot(kmap.poses, segments=kmap.segments, width=560, arrow_m=0.4),
             scene_outline(scene), truth_layer,
             title=f"{len(kmap)} keyframes: global poses (orange) against the truth (green)")
    '''),
    _md('''
    ## The ceiling mosaic (Fig. 17)

    The keyframes drawn at their global poses; each mosaic pixel comes from the
    keyframe that sees it closest to its image centre (least wall distortion).
    The scale is the keyframes' own ceiling resolution, `1 / s` with
    `s = f / (dx T_z)`; `Mosaic.world_to_pixel` / `pixel_to_world` convert.
    '''),
    _code('''
    from kfcore.mapping.global_map import make_mosaic

    mosaic = make_mosaic(kmap)
    left, right, bottom, top = mosaic.extent
    print(f"mosaic {mosaic.shape[1]} x {mosaic.shape[0]} px, "
          f"{1000 * mosaic.metres_per_pixel:.1f} mm per pixel, "
          f"x {left:.2f}..{right:.2f} m, y {bottom:.2f}..{top:.2f} m, "
          f"{100 * mosaic.coverage.mean():.0f} % covered")
    px = mosaic.world_to_pixel(kmap.poses[:, :2])
    assert np.allclose(mosaic.pixel_to_world(px), kmap.poses[:, :2])
    plots.map_plot(kmap.poses, mosaic=mosaic.image, mosaic_bounds=(left, bottom, right, top),
                   segments=kmap.segments, width=600,
                   title="keyframe poses with heading arrows over the ceiling mosaic")
    '''),
    _md('''
    ## Saving to zarr

    `kfcore.io.store.save_map` writes one zarr 3 group (atomically: beside, then
    swapped into place). `kfcore.io.store.load_map` reads it back and checks it.
    '''),
    _code('''
    from kfcore.io.store import load_map, save_map

    map_path = save_map(kmap, OUT / "map.zarr", overwrite=True)
    back = load_map(map_path)
    assert np.array_equal(back.images, kmap.images) and np.allclose(back.poses, kmap.poses)
    assert len(back.windows) == len(kmap.windows) and len(back.links) == len(kmap.links)
    size_kb = sum(f.stat().st_size for f in map_path.rglob("*") if f.is_file()) / 1024
    print(f"saved {map_path} ({size_kb:.0f} kB); load_map gives back the same map")
    '''),
    _md('''
    ### Reading it with plain zarr (no kfcore)

    Everything is in named arrays with zarr 3 `dimension_names`; the camera,
    parameters and provenance are root attributes. The similarity curves of all
    windows are ragged arrays: window `j` is `offsets[j]:offsets[j+1]`.
    '''),
    _code('''
    import zarr

    root = zarr.open_group(str(map_path), mode="r")
    print("schema:", dict(root.attrs["kfmap"]))
    print("camera:", dict(root.attrs["camera"]))
    print("provenance:", {k: root.attrs["provenance"][k] for k in ("software_version", "created")})
    for group in ("keyframes", "links", "windows"):
        for name, arr in sorted(root[group].arrays()):
            print(f"  {group}/{name:<14} {str(arr.dtype):<8} {str(arr.shape):<16} "
                  f"dims {tuple(arr.metadata.dimension_names)}  chunks {arr.chunks}")

    images = root["keyframes/image"]
    assert images.shape == kmap.images.shape and images.chunks[0] == 1  # one chunk per keyframe
    assert np.array_equal(images[1], kmap.images[1])
    w = root["windows"]
    offsets = w["offsets"][:]
    reasons = w["reason_code"].attrs["categories"]
    j = 0
    plain_curve = w["similarity"][offsets[j]:offsets[j + 1]]
    assert np.allclose(plain_curve, kmap.windows[j].similarity)
    print(f"window {j}: keyframe {int(w['keyframe'][j])} chose frame {int(w['chosen_frame'][j])} "
          f"because {reasons[int(w['reason_code'][j])]!r}; {plain_curve.size} similarities")
    '''),
    _md('''
    ### Reading it with xarray

    The same arrays come out as labelled datasets (pass `consolidated=False`:
    annotations are written item by item, so there is no consolidated metadata).
    '''),
    _code('''
    import xarray as xr

    kf = xr.open_zarr(str(map_path), group="keyframes", consolidated=False)
    kf = kf.assign_coords(pose_component=kf.pose.attrs["components"])
    links_ds = xr.open_zarr(str(map_path), group="links", consolidated=False)
    windows_ds = xr.open_dataset(str(map_path), group="windows", engine="zarr", consolidated=False)
    assert dict(kf.sizes) == {"keyframe": len(kmap), "row": camera.height, "col": camera.width,
                              "pose_component": 3}
    assert np.allclose(kf.pose.sel(pose_component="x").values, kmap.poses[:, 0])
    print(kf)
    print(links_ds)
    plots.frame_image(kf.image.isel(keyframe=len(kmap) - 1).values,
                      title=f"keyframe {len(kmap) - 1} read by xarray")
    '''),
    _md('''
    ## The same views as the app

    The workbench's keyframe stepper (stepped forward twice here) and map view
    on this map: with a live kernel, the buttons and the click on a keyframe
    work as in the served app.
    '''),
    _code('''
    import panel as pn

    pn.extension()
    from workbench.session import LocalizationState, MapState, Session, StepperState
    from workbench.views import KeyframeStepper, MapView

    wb_session = Session.from_path(study_dir, map_path=map_path)
    stepper = StepperState(wb_session)
    stepper.forward()
    stepper.forward()
    assert stepper.current.frame_index == kf_frame[min(1, len(kf_frame) - 1)]
    pn.panel(KeyframeStepper(state=stepper))
    '''),
    _code('''
    maps = MapState(wb_session)
    pn.panel(MapView(maps=maps, localization=LocalizationState(wb_session, maps)))
    '''),
    _code('''
    summary = {
        "preset": PRESET, "frames": len(study), "keyframes": len(kmap),
        "segments": int(kmap.n_segments), "windows": len(kmap.windows),
        "keyframe_error_max_m": float(kf_err.max()),
        "mosaic_shape": list(mosaic.shape), "mosaic_m_per_px": mosaic.metres_per_pixel,
        "zarr_images_shape": list(images.shape),
        "xarray_dims": {k: int(v) for k, v in kf.sizes.items()},
        "map_path": str(map_path),
    }
    print("KFMAP_SUMMARY " + json.dumps(summary, default=float))
    ''', SUMMARY_TAG),
]


# ---------------------------------------------------------------------------
# 03: localization and kidnaps
# ---------------------------------------------------------------------------
NB03 = [
    _md('''
    # 03 · Localization, kidnaps, and two baselines

    Localization (Fig. 11 of the paper): each frame on its own is compared with
    the map's keyframes by the content similarity S (notebook 01); the most
    similar keyframe wins, and the frame's pose is that keyframe's global pose
    composed with their relative pose. No state from earlier frames is used, so
    a **kidnapped** robot (picked up, carried 2-3 m, put down) is found again on
    its first frame after landing. Below a similarity threshold a frame is
    **not localized**: no pose, never a guess, and the share of such frames is
    shown next to every error figure.

    On the simulator's `kidnap-site` (two rooms and a corridor; the localize run
    has eight kidnaps), against ground truth, and side by side with two
    baselines on the same frames (the paper's Table 1):

    * **(a) every k frames**: as many keyframes as the method's map, evenly spaced;
    * **(b) ORB inliers**: the keyframe with the most ORB RANSAC inliers wins, the
      way ORB-SLAM relocalizes (no ceiling points, no content similarity).

    **Quick mode** (`KFMAP_NOTEBOOK_QUICK=1`, what the tests run): the map is
    built from every second study frame, and every third frame of the localize
    run is localized, plus every first frame after a landing. A window of 50
    frames then spans twice the distance, so the map has about half as many
    keyframes as with every frame, and baseline (a)'s evenly spaced keyframes
    are about twice as far apart. Without quick mode every frame is
    used (about 2.5 minutes here); `kf demo --preset kidnap-site` is the same
    run on the command line.
    '''),
    _code(SETUP),
    _code('''
    from kfcore import sim

    PRESET = "kidnap-site"
    STUDY_STRIDE = 2 if QUICK else 1
    LOCALIZE_STRIDE = 3 if QUICK else 1
    WORKERS = min(2, os.cpu_count() or 1)
    study = sim.simulate(PRESET, run="study", size=(320, 240), seed=0)
    live = sim.simulate(PRESET, run="localize", size=(320, 240), seed=0)
    camera, scene = study.camera, study.scene
    gt_study, gt = study.groundtruth, live.groundtruth
    landings = gt.index[gt["kidnapped"] == 1].to_numpy()
    print(f"study run: {len(study)} frames; localize run: {len(live)} frames with "
          f"{len(landings)} kidnap landings (frames {landings.tolist()})")


    def scene_outline(scene):
        """The rooms and corridors of a simulator scene (outlines and names)."""
        outline = hv.Path([np.vstack([s.polygon, s.polygon[:1]]) for s in scene.spaces],
                          kdims=["x", "y"]).opts(color="#888888", line_width=1)
        centres = np.array([s.polygon.mean(0) for s in scene.spaces])
        names = hv.Labels((centres[:, 0], centres[:, 1], [s.name for s in scene.spaces]),
                          kdims=["x", "y"], vdims=["name"]).opts(text_color="#888888",
                                                                 text_font_size="9pt")
        return outline * names


    xy = gt[["x", "y"]].to_numpy(float)
    pieces = np.split(xy, landings)          # the robot is carried between pieces
    (scene_outline(scene)
     * hv.Path([gt_study[["x", "y"]].to_numpy(float)], kdims=["x", "y"], label="study run").opts(
         color="#bbbbbb", line_width=1)
     * hv.Path(pieces, kdims=["x", "y"], label="localize run").opts(color="#1f77b4", line_width=2)
     * hv.Points(xy[landings], kdims=["x", "y"], label="kidnap landings").opts(
         color="#ff00ff", marker="x", size=14, line_width=3)
     ).opts(title="kidnap-site: the study path and the localize path with its kidnaps",
            width=620, height=330, data_aspect=1, xlabel="x (m)", ylabel="y (m)",
            legend_position="top_right")
    '''),
    _md('''
    ## The map

    Built from the study run as in notebook 02 (first keyframe at the true start
    pose, so the map and the ground truth share one frame).
    '''),
    _code('''
    from kfcore.mapping.global_map import build_map, make_mosaic

    t0 = time.perf_counter()
    study_frames = [(i, study.render(i)) for i in range(0, len(study), STUDY_STRIDE)]
    t_render = time.perf_counter() - t0
    t0 = time.perf_counter()
    kmap = build_map(iter(study_frames), camera, origin=gt_study[["x", "y", "heading"]].iloc[0],
                     workers=WORKERS, command="notebook 03")
    t_build = time.perf_counter() - t0
    mosaic = make_mosaic(kmap)
    left, right, bottom, top = mosaic.extent
    MOSAIC = dict(mosaic=mosaic.image, mosaic_bounds=(left, bottom, right, top))
    print(f"{len(kmap)} keyframes from {len(study_frames)} study frames "
          f"(rendered in {t_render:.0f} s, map built in {t_build:.0f} s), "
          f"{kmap.n_segments} segment(s)")
    plots.map_plot(kmap.poses, segments=kmap.segments, width=620, **MOSAIC,
                   title=f"{len(kmap)} keyframes over the ceiling mosaic")
    '''),
    _md('''
    ## Localizing the frames

    `kfcore.mapping.localize.Localizer` computes the keyframes' features once; each frame
    is compared with a shortlist of keyframes chosen by ORB descriptor votes
    (and with every keyframe when the shortlist finds nothing above the
    threshold), then composed with the winner's pose.
    '''),
    _code('''
    from kfcore.mapping.localize import Localizer, localize_frames

    chosen = sorted(set(range(0, len(live), LOCALIZE_STRIDE)) | set(landings.tolist()))
    live_frames = [(i, live.render(i)) for i in chosen]
    stamps = dict(zip(gt["index"].astype(int), gt["timestamp"].astype(float)))
    localizer = Localizer(kmap)
    t0 = time.perf_counter()
    run = localize_frames(localizer, live_frames, timestamps=stamps, workers=WORKERS)
    t_loc = time.perf_counter() - t0
    print(f"{len(run)} frames localized in {t_loc:.1f} s ({len(run) / t_loc:.1f} frames/s); "
          f"{run.localized.sum()} localized ({100 * run.share_localized:.1f} %), threshold "
          f"S >= {run.min_similarity:g}")
    run.to_frame().head()
    '''),
    _md('''
    A frame that matches no keyframe well enough is **not localized**: no pose
    is given. A covered lens and sensor noise match nothing. A frame of another
    building (the `tiny` preset) can share some texture with a keyframe, but
    its S stays far below what the frames of this building reach. The default
    threshold (`kfcore.mapping.localize.DEFAULT_MIN_SIMILARITY`) is low, to localize
    every frame of the mapped building; a foreign frame above it is given a
    (wrong) pose, and the table shows whether that happens here. The gap
    between the two kinds of S is the margin a stricter threshold can use.
    '''),
    _code('''
    other = sim.simulate("tiny", run="study", size=(320, 240), seed=0)
    odd_frames = {"covered lens (black)": np.zeros((camera.height, camera.width), np.uint8),
                  "sensor noise": np.random.default_rng(0).integers(
                      0, 256, (camera.height, camera.width)).astype(np.uint8),
                  "another building (tiny, frame 0)": other.render(0),
                  "another building (tiny, frame 50)": other.render(50)}
    odd = pd.DataFrame([{"frame": name, "localized": r.localized, "best S": r.similarity,
                         "reason": r.reason or ""}
                        for name, img in odd_frames.items()
                        for r in [localizer.localize(img, shortlist=False)]])
    print(f"S of this building's frames: median {np.median(run.similarity):.0f}, "
          f"lowest {run.similarity.min():.0f}; threshold {localizer.min_similarity:g}")
    odd
    '''),
    _md('''
    ## Errors against ground truth

    `kfcore.evaluation.evaluate.evaluate` associates estimate and ground truth by timestamp
    (the same figures `kf eval` prints, and `evo_ape` agrees with them): the
    position RMSE overall and per region, the share localized, frames placed in
    the wrong room, and the kidnaps recovered on the first frame after landing
    (within 0.5 m).
    '''),
    _code('''
    from kfcore.evaluation.evaluate import Trajectory, evaluate, region_lookup

    region_of = region_lookup(scene)
    gt_sub = gt[gt["index"].isin(chosen)].reset_index(drop=True)
    gt_traj = Trajectory(timestamps=gt_sub["timestamp"].to_numpy(float),
                         poses=gt_sub[["x", "y", "heading"]].to_numpy(float))


    def evaluate_run(run):
        m = run.localized
        est = Trajectory(timestamps=run.timestamp[m], poses=run.poses[m])
        return evaluate(est, gt_traj, frames=gt_sub, region_of=region_of)


    def trajectory_table(run, kmap):
        """A row per frame: estimate, truth, error (the workbench's trajectory plot input)."""
        t = pd.DataFrame({"index": run.frame_index, "x": run.poses[:, 0], "y": run.poses[:, 1],
                          "localized": run.localized, "keyframe": run.keyframe,
                          "similarity": run.similarity})
        t = t.merge(gt_sub[["index", "x", "y", "region", "kidnapped"]].rename(
            columns={"x": "true_x", "y": "true_y"}), on="index", how="left")
        t["error_m"] = np.hypot(t["x"] - t["true_x"], t["y"] - t["true_y"])
        return t


    ev = evaluate_run(run)
    traj = trajectory_table(run, kmap)
    print(ev.table())
    '''),
    _code('''
    err_curve = hv.Curve(traj[traj.localized], "index", "error_m", label="position error").opts(
        color="#1f77b4")
    lost = traj[~traj.localized]
    marks = hv.Overlay([hv.VLine(float(i)).opts(color="#ff00ff", line_dash="dotted")
                        for i in landings])
    err_plot = (err_curve * hv.Scatter(traj[traj.localized], "index", "error_m").opts(size=4)
                * hv.Scatter((lost["index"], np.zeros(len(lost))), "index", "error_m",
                             label=f"not localized ({len(lost)})").opts(
                    color="#d62728", marker="triangle", size=9)
                * marks).opts(title="position error per frame (magenta: kidnap landings)",
                              width=620, height=240, xlabel="frame of the localize run",
                              ylabel="error (m)", legend_position="top_left")
    (plots.trajectory_plot(traj, keyframe_poses=kmap.poses, width=620, **MOSAIC) + err_plot).cols(1)
    '''),
    _md('''
    ## Kidnap recoveries

    The first frame after each landing, where a tracker would be lost. For each
    landing, its similarity to **every** keyframe (the slider picks the
    kidnap): the winner (red) against the keyframe nearest the true position
    (green outline). A wrong-room match would show as a tall bar far from the
    green one.
    '''),
    _code('''
    kid = pd.DataFrame(ev.kidnaps).drop(columns=["gt_index"])
    kid.insert(0, "frame", landings)
    row_of = {int(i): j for j, i in enumerate(run.frame_index)}
    kid["keyframe"] = [int(run.keyframe[row_of[int(i)]]) for i in landings]
    kid["S"] = [float(run.similarity[row_of[int(i)]]) for i in landings]
    kid["true region"] = gt.loc[landings, "region"].to_numpy()
    display(kid)

    f0 = int(landings[0])
    landing_bars, landing_best_distance = {}, []
    for n, f in enumerate(landings, start=1):
        sims = run.similarities[row_of[int(f)]]
        best = int(run.keyframe[row_of[int(f)]])
        if np.isnan(sims).any():          # the shortlist skipped some: compare with every one
            full = localizer.localize(live.render(int(f)), frame_index=int(f), shortlist=False)
            sims, best = full.similarities, full.keyframe
        d = np.hypot(*(kmap.poses[:, :2] - xy[f]).T)
        landing_best_distance.append(float(d[best]))
        landing_bars[n] = plots.keyframe_similarity_plot(
            np.nan_to_num(sims), best=best, true_keyframe=int(np.argmin(d)), width=620,
            title=f"kidnap {n}: frame {f} against every keyframe (the best is "
                  f"{d[best]:.1f} m from the truth)")
    print("distance of the best keyframe from the true position, per landing (m):",
          np.round(landing_best_distance, 2).tolist())
    hv.HoloMap(landing_bars, kdims=["kidnap"])
    '''),
    _md('''
    ## The two baselines, on the same frames

    (a) a map with keyframes every k frames (the same number of keyframes),
    localized by the same content similarity; (b) the method's keyframes,
    chosen by ORB RANSAC inliers.
    '''),
    _code('''
    from kfcore.mapping.baselines import FeatureOnlyLocalizer, every_k_map

    t0 = time.perf_counter()
    kmap_k = every_k_map(iter(study_frames), camera, n_keyframes=len(kmap),
                         n_frames=len(study_frames),
                         origin=gt_study[["x", "y", "heading"]].iloc[0].to_numpy(float))
    k = kmap_k.params["baseline"]["k"]
    runs = {"method (content similarity)": (run, kmap)}
    runs[f"(a) every {k * STUDY_STRIDE} frames"] = (
        localize_frames(Localizer(kmap_k), live_frames, timestamps=stamps, workers=WORKERS), kmap_k)
    runs["(b) ORB inliers (RANSAC)"] = (
        localize_frames(FeatureOnlyLocalizer(kmap), live_frames, timestamps=stamps,
                        workers=WORKERS), kmap)
    print(f"baselines built and run in {time.perf_counter() - t0:.0f} s")

    evals = {name: evaluate_run(r) for name, (r, _) in runs.items()}
    comparison = pd.DataFrame([{
        "method": name, "keyframes": len(km), "map segments": int(km.n_segments),
        "frames": e.n_gt,
        "localized (%)": 100 * e.share_localized, "RMSE (m)": e.rmse,
        "median (m)": e.overall.median, "max (m)": e.overall.max,
        "wrong room": e.n_wrong_room,
        "kidnaps recovered": f"{e.kidnaps_recovered}/{len(e.kidnaps)}"}
        for name, e in evals.items() for km in [runs[name][1]]]).set_index("method")
    per_region = pd.DataFrame([{"method": name, "region": r.region, "RMSE (m)": r.rmse,
                                "localized (%)": 100 * r.share_localized,
                                "wrong room": r.n_wrong_room}
                               for name, e in evals.items() for r in e.regions])
    display(comparison)
    per_region.pivot(index="region", columns="method", values="RMSE (m)")
    '''),
    _md('''
    How to read the table: a frame counts as localized only with a pose, and
    the RMSE is over those frames, so the two columns go together. Baseline (a)
    keeps the keyframe *count* but not the rule: evenly spaced keyframes can be
    too far apart where the view changes fast (turns, doorways), a link then
    fails or is poor, part of its map sits in the wrong place, and frames
    matched there land in the wrong room. Baseline (b) uses the method's own
    keyframes; what it lacks is the check that the matched points lie on the
    ceiling and that the content agrees, which is what protects against
    look-alike lamps in other rooms. Below, each method's localized frames
    (coloured by error, yellow: 0.5 m or more) and its map's keyframes, over
    the method's mosaic.
    '''),
    _code('''
    hv.Layout([plots.trajectory_plot(trajectory_table(r, km), keyframe_poses=km.poses, width=420,
                                     max_error_m=0.5, title=name, **MOSAIC)
               for name, (r, km) in runs.items()]).cols(2).opts(shared_axes=False)
    '''),
    _md('''
    ## The same views as the app

    The workbench's similarity view (what localization sees for one frame: here
    the first frame after the first kidnap) and map view, with this
    localization's trajectory; with a live kernel, the slider picks any frame.
    '''),
    _code('''
    import panel as pn

    pn.extension()
    from kfcore.io.store import save_map
    from workbench.frames import FrameStore, source_from_run
    from workbench.session import LocalizationState, MapState, Session
    from workbench.views import MapView, SimilarityCurves

    map_path = save_map(kmap, OUT / "kidnap-map.zarr", overwrite=True)
    wb_session = Session.from_source(source_from_run(study, label="kidnap-site study"),
                                     map_path=str(map_path))
    maps = MapState(wb_session)
    loc_state = LocalizationState(wb_session, maps, frames=FrameStore(live.render, len(live)),
                                  groundtruth=gt)
    loc_state.frame = f0
    pn.panel(SimilarityCurves(localization=loc_state))
    '''),
    _code('''
    loc_state.trajectory = traj
    pn.panel(MapView(maps=maps, localization=loc_state))
    '''),
    _code('''
    summary = {
        "preset": PRESET, "quick": QUICK, "study_frames_used": len(study_frames),
        "keyframes": len(kmap), "frames_localized": len(run), "landings": len(landings),
        "methods": {name: {"share_localized": e.share_localized, "rmse_m": e.rmse,
                           "wrong_room": e.n_wrong_room,
                           "kidnaps_recovered": e.kidnaps_recovered,
                           "kidnaps": len(e.kidnaps)} for name, e in evals.items()},
        "landing_best_keyframe_distance_m": landing_best_distance,
        "odd_frames_localized": dict(zip(odd["frame"], map(bool, odd["localized"]))),
        "odd_frames_S": dict(zip(odd["frame"], map(float, odd["best S"]))),
        "median_S": float(np.median(run.similarity)),
        "seconds": {"render": t_render, "build": t_build, "localize": t_loc},
    }
    print("KFMAP_SUMMARY " + json.dumps(summary, default=float))
    ''', SUMMARY_TAG),
]


NOTEBOOKS = {
    "01_matching.ipynb": NB01,
    "02_keyframes_and_map.ipynb": NB02,
    "03_localization_and_kidnap.ipynb": NB03,
}


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` (a key of :data:`NOTEBOOKS`), with no outputs."""
    stem = name.split(".")[0]
    cells = []
    for i, (kind, source, tags) in enumerate(NOTEBOOKS[name]):
        cell = (new_markdown_cell(source) if kind == "md" else new_code_cell(source))
        cell["id"] = f"{stem[:2]}-{i:02d}"
        if tags:
            cell["metadata"]["tags"] = list(tags)
        cells.append(cell)
    nb = new_notebook(cells=cells, metadata={
        "kernelspec": {"name": "python3", "display_name": "Python 3 (ipykernel)",
                       "language": "python"},
        "language_info": {"name": "python"},
    })
    nbformat.validate(nb)
    return nb


def build_all() -> dict[str, nbformat.NotebookNode]:
    return {name: build(name) for name in NOTEBOOKS}


def render(nb: nbformat.NotebookNode) -> str:
    """The notebook as the text written to disk."""
    return nbformat.writes(nb) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="do not write; exit 1 if a notebook differs from this script")
    ap.add_argument("--out", type=Path, default=HERE, help="folder (default: notebooks/)")
    args = ap.parse_args(argv)
    stale = []
    for name, nb in build_all().items():
        path = args.out / name
        text = render(nb)
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
            continue
        path.write_text(text)
        print(f"wrote {path}")
    if stale:
        print("out of date (run notebooks/_build_notebooks.py): " + ", ".join(stale),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
