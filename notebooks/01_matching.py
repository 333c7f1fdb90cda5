# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Matching two ceiling frames, stage by stage
#
# The heart of the method (section 3.1 of Cao et al. 2017, read as in
# `../shared/docs/method.md`): given two frames **A** and **B** of a camera
# looking straight up, how much ceiling do they share? `kfcore.match` answers
# with the similarity **S = N_k · r** (eq. 23) and keeps every intermediate.
# This notebook walks through those intermediates on one simulated pair whose
# true poses are known, with the **same plots as the workbench's pair
# inspector** (they come from `workbench.plots`), then sweeps the overlap and
# a parameter, and ends on a real pair of ceiling images.
#
# What to look for:
#
# 1. **features** (ORB) in both frames;
# 2. **ceiling points** (eq. 17-19): matches whose pairwise distances agree in A
#    and B, kept in green; matches on walls or furniture break that and are
#    removed (red), the paper's Fig. 6;
# 3. the **rigid fit** (eq. 5): rotation + translation of the ceiling, compared
#    here with the ground truth;
# 4. **A warped over B** and the **overlap mask** (Fig. 4c-f);
# 5. the **subblocks** of the overlap matched by SAD (eq. 20), coloured by status
#    (matched / mismatched by the threshold of eq. 21-22 / excluded), with their
#    displacement arrows;
# 6. the **rebuilt overlap of A** beside B's overlap (Fig. 8-9), and S.
#
# Run it with `KFMAP_NOTEBOOK_QUICK=1` for the short version the tests execute.

# %%
import json
import math
import os
from pathlib import Path

import holoviews as hv
from IPython.display import display
import numpy as np
import pandas as pd

from nbsetup import read_notebook_settings  # notebooks/nbsetup.py
from workbench import plots  # the workbench's plot builders: the same figures as the app

hv.extension("bokeh")
QUICK, OUT = read_notebook_settings()  # KFMAP_NOTEBOOK_QUICK, KFMAP_NOTEBOOK_OUT

# %% [markdown]
# ## The pair
#
# The `tiny` preset of the simulator: one room and a short corridor, 86 study
# frames at 320 x 240, rendered on demand with exact ground truth. A
# `workbench.state.Session` holds the frames, the camera and the matching
# parameters; a `PairState` runs `kfcore.match` on its frames A and B (and
# re-runs it when one of them or a parameter changes, as in the app). Frame B
# is the one about 1 m further along the path than frame A.

# %%
from kfcore import relative
from workbench.state import PairState, Session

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

# %% [markdown]
# ## 1. Features
#
# ORB keypoints (the paper's SURF is not in any OpenCV wheel; SIFT is an
# option, `MatchParams(feature_type="sift")`), computed once per frame and
# cached by the session. Descriptor matches use a ratio test.

# %%
fa, fb = res.features_a, res.features_b
print(f"{len(fa)} keypoints in A, {len(fb)} in B, {res.n_matches} descriptor matches")
(plots.keypoints_plot(fa.image, fa.keypoints, title="keypoints of A")
 + plots.keypoints_plot(fb.image, fb.keypoints, title="keypoints of B"))

# %% [markdown]
# ## 2. Ceiling points (eq. 17-19)
#
# The ceiling is a plane: between A and B its points move rigidly, so the
# distance between any two of them is the same in both frames. A point on a
# wall, a window or the cupboard is at another height and breaks that. The
# largest set of matches whose pairwise distances agree is kept (green); the
# rest is removed (red crosses).

# %%
cp = res.ceiling
print(f"{cp.n_kept} ceiling points kept, {int(cp.removed.sum())} matches removed")
(plots.ceiling_points_plot(fa.image, fa.keypoints, res.matches, cp.kept, side=0,
                           title=f"A: {cp.n_kept} kept, {int(cp.removed.sum())} removed")
 + plots.ceiling_points_plot(fb.image, fb.keypoints, res.matches, cp.kept, side=1,
                             title="B: the same matches"))

# %% [markdown]
# The ground truth tells which matches really follow the ceiling's motion:
# the true relative pose predicts where each point of A lands in B. A match
# off by more than 3 px is not a ceiling point (or a wrong match).

# %%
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

# %% [markdown]
# ## 3. Rigid fit (eq. 5)
#
# Least-squares rotation and translation (no scale) of the kept points, in
# metres on the ceiling (`kfcore/camera.py` fixes every sign). Against the
# simulator's ground truth:

# %%
est = res.relative_pose
fit_table = pd.DataFrame({
    "estimate": [est[0], est[1], math.degrees(est[2])],
    "truth": [true_rel[0], true_rel[1], math.degrees(true_rel[2])],
}, index=["dx (m)", "dy (m)", "dH (deg)"])
fit_table["error"] = fit_table["estimate"] - fit_table["truth"]
print(f"{res.fit.n_points} points, RMS residual {res.fit.residual_px:.2f} px; "
      f"dt = {np.hypot(*res.dt_px):.1f} px = {np.hypot(*res.dt_m):.3f} m")
fit_table

# %% [markdown]
# ## 4. A over B, and the overlap mask (Fig. 4c-f)
#
# A is warped into B's frame with that motion. In the composite, warped A is
# magenta and B green: where they agree the picture is gray. The mask is the
# part of B that A also sees; only that part is compared next.

# %%
ov = res.overlap
(plots.warped_overlay_plot(ov.warped_a, fb.image, ov.mask)
 + plots.mask_plot(ov.mask))

# %% [markdown]
# ## 5. Subblocks (eq. 20-22)
#
# The overlap is cut into blocks; each block of warped A is searched in B by
# the sum of absolute differences (radius `search_radius` px, or exhaustive).
# After the rigid alignment a ceiling block should hardly move; one whose
# displacement exceeds the position-dependent threshold dP(x, y) of eq. 22
# (it grows towards the border, where walls distort) is **mismatched**.
# Flat blocks (no texture) and blocks outside the mask are **excluded**.
# Arrows show the displacement, 3 times longer than it is.

# %%
blk = res.blocks
counts = {s: blk.count(s) for s in ("matched", "mismatched", "excluded")}
print(f"{blk.grid_shape[0]} x {blk.grid_shape[1]} blocks of {blk.block_shape} px, "
      f"SAD radius {blk.radius}, method {blk.method!r}: {counts}")
plots.block_grid_plot(fb.image, blk.origins, blk.block_shape, blk.displacement, blk.status,
                      width=480)

# %% [markdown]
# ## 6. Rebuilt overlap and S (eq. 23)
#
# Every block placed where it matched gives the rebuilt overlap of A; next to
# it B's overlap. `r` is their Pearson correlation over the matched blocks,
# `N_k` the number of matched blocks, and **S = N_k · r**.

# %%
print(f"S = N_k x r = {res.n_correct} x {res.correlation:.3f} = {res.similarity:.1f}")
plots.rebuilt_plot(res.rebuilt_a, fb.image, ov.mask)

# %% [markdown]
# Everything above is kept in the `MatchResult`; `summary()` gives it as
# plain numbers (what `kf match` prints):

# %%
print(json.dumps(res.summary(), indent=1))

# %% [markdown]
# ## Sweep: S against overlap
#
# Frame A stays; B walks along the path. S falls as the shared ceiling shrinks,
# which is what the keyframe rule of notebook 02 relies on (the next keyframe
# is the last frame whose S is still at least half of S_max). The session
# caches every frame's features, so each point is one match.
# (Quick mode: every third frame.)

# %%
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

# %% [markdown]
# ## Sweep: a matching parameter
#
# The same pair with other subblock sizes: smaller blocks give more of them
# (larger N_k) but each is less distinctive. Changing a parameter in the pair
# inspector re-runs exactly this (`Session.set_match_param`).

# %%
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

# %% [markdown]
# ## Frames with nothing in common
#
# The frame of the path farthest from A (in the corridor, another ceiling) gives
# S = 0 with a reason, or a small S; never an exception.

# %%
far = int(np.argmax(travelled))
r_far = session.match_frames(A, far)
print(f"A = {A} vs frame {far} ({travelled[far]:.2f} m away): S = {r_far.similarity:.1f}, "
      f"N_k = {r_far.n_correct}, reason: {r_far.reason}")

# %% [markdown]
# ## A real pair
#
# The six real ceiling images of `../shared/data/real/ceiling_pairs` (an office
# ceiling: tile grid, lamp panels, an AC outlet; 1288 x 964, matched at a
# working width of 640 px) when they are present beside the project. First
# the stages of the known pair pg1 / pg2, then the similarity of every pairing:
# each known pair (pg1/pg2, pg3/pg4, pg5/pg6) should beat every non-pair of
# its frames, although the tiles and lamps repeat in every frame.
#
# Sign: our dH is `h_B - h_A` (`kfcore/camera.py`); the folder's README gives the
# content rotation, the opposite sign (~13 deg for pg1/pg2 reads as dH ~ -13 deg).

# %%
import cv2
import kfcore
from kfcore.io import (CEILING_FRAMES, CEILING_PAIRS, README_ROTATION_DEG,
                       ceiling_pairs_camera, default_ceiling_pairs_dir)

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

# %%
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

# %% [markdown]
# ## The same view, interactive
#
# The pair inspector of the app, on this session: with a live kernel, move
# the sliders or change a parameter and every panel follows. (In a static
# copy of the notebook it shows its first state.)

# %%
import panel as pn

pn.extension()
from workbench.views import PairInspector

pn.panel(PairInspector(state=pair))  # pn.panel: the layout, without the state's long repr

# %% tags=["summary"]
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
