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
# # 03 · Localization, kidnaps, and two baselines
#
# Localization (Fig. 11 of the paper): each frame on its own is compared with
# the map's keyframes by the content similarity S (notebook 01); the most
# similar keyframe wins, and the frame's pose is that keyframe's global pose
# composed with their relative pose. No state from earlier frames is used, so
# a **kidnapped** robot (picked up, carried 2-3 m, put down) is found again on
# its first frame after landing. Below a similarity threshold a frame is
# **not localized**: no pose, never a guess, and the share of such frames is
# shown next to every error figure.
#
# On the simulator's `kidnap-site` (two rooms and a corridor; the localize run
# has eight kidnaps), against ground truth, and side by side with two
# baselines on the same frames (the paper's Table 1):
#
# * **(a) every k frames**: as many keyframes as the method's map, evenly spaced;
# * **(b) ORB inliers**: the keyframe with the most ORB RANSAC inliers wins, the
#   way ORB-SLAM relocalizes (no ceiling points, no content similarity).
#
# **Quick mode** (`KFMAP_NOTEBOOK_QUICK=1`, what the tests run): the map is
# built from every second study frame, and every third frame of the localize
# run is localized, plus every first frame after a landing. A window of 50
# frames then spans twice the distance, so the map has about half as many
# keyframes as with every frame, and baseline (a)'s evenly spaced keyframes
# are about twice as far apart. Without quick mode every frame is
# used (about 2.5 minutes here); `kf demo --preset kidnap-site` is the same
# run on the command line.

# %%
import json
import os
import time

import holoviews as hv
from IPython.display import display
import numpy as np
import pandas as pd

from nbsetup import read_notebook_settings, scene_outline  # notebooks/nbsetup.py
from workbench import plots  # the workbench's plot builders: the same figures as the app

hv.extension("bokeh")
QUICK, OUT = read_notebook_settings()  # KFMAP_NOTEBOOK_QUICK, KFMAP_NOTEBOOK_OUT

# %%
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

# %% [markdown]
# ## The map
#
# Built from the study run as in notebook 02 (first keyframe at the true start
# pose, so the map and the ground truth share one frame).

# %%
from kfcore.mapping import build_map, make_mosaic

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

# %% [markdown]
# ## Localizing the frames
#
# `kfcore.mapping.Localizer` computes the keyframes' features once; each frame
# is compared with a shortlist of keyframes chosen by ORB descriptor votes
# (and with every keyframe when the shortlist finds nothing above the
# threshold), then composed with the winner's pose.

# %%
from kfcore.mapping import Localizer, localize_frames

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

# %% [markdown]
# A frame that matches no keyframe well enough is **not localized**: no pose
# is given. A covered lens and sensor noise match nothing. A frame of another
# building (the `tiny` preset) can share some texture with a keyframe, but
# its S stays far below what the frames of this building reach. The default
# threshold (`kfcore.mapping.DEFAULT_MIN_SIMILARITY`) is low, to localize
# every frame of the mapped building; a foreign frame above it is given a
# (wrong) pose, and the table shows whether that happens here. The gap
# between the two kinds of S is the margin a stricter threshold can use.

# %%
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

# %% [markdown]
# ## Errors against ground truth
#
# `kfcore.evaluation.evaluate` associates estimate and ground truth by timestamp
# (the same figures `kf eval` prints, and `evo_ape` agrees with them): the
# position RMSE overall and per region, the share localized, frames placed in
# the wrong room, and the kidnaps recovered on the first frame after landing
# (within 0.5 m).

# %%
from kfcore.evaluation import evaluate, region_lookup
from kfcore.io import Trajectory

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

# %%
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

# %% [markdown]
# ## Kidnap recoveries
#
# The first frame after each landing, where a tracker would be lost. For each
# landing, its similarity to **every** keyframe (the slider picks the
# kidnap): the winner (red) against the keyframe nearest the true position
# (green outline). A wrong-room match would show as a tall bar far from the
# green one.

# %%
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

# %% [markdown]
# ## The two baselines, on the same frames
#
# (a) a map with keyframes every k frames (the same number of keyframes),
# localized by the same content similarity; (b) the method's keyframes,
# chosen by ORB RANSAC inliers.

# %%
from kfcore.mapping import FeatureOnlyLocalizer, every_k_map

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

# %% [markdown]
# How to read the table: a frame counts as localized only with a pose, and
# the RMSE is over those frames, so the two columns go together. Baseline (a)
# keeps the keyframe *count* but not the rule: evenly spaced keyframes can be
# too far apart where the view changes fast (turns, doorways), a link then
# fails or is poor, part of its map sits in the wrong place, and frames
# matched there land in the wrong room. Baseline (b) uses the method's own
# keyframes; what it lacks is the check that the matched points lie on the
# ceiling and that the content agrees, which is what protects against
# look-alike lamps in other rooms. Below, each method's localized frames
# (coloured by error, yellow: 0.5 m or more) and its map's keyframes, over
# the method's mosaic.

# %%
hv.Layout([plots.trajectory_plot(trajectory_table(r, km), keyframe_poses=km.poses, width=420,
                                 max_error_m=0.5, title=name, **MOSAIC)
           for name, (r, km) in runs.items()]).cols(2).opts(shared_axes=False)

# %% [markdown]
# ## The same views as the app
#
# The workbench's similarity view (what localization sees for one frame: here
# the first frame after the first kidnap) and map view, with this
# localization's trajectory; with a live kernel, the slider picks any frame.

# %%
import panel as pn

pn.extension()
from kfcore.io import save_map
from workbench.frames import FrameStore, source_from_run
from workbench.state import LocalizationState, MapState, Session
from workbench.views import MapView, SimilarityCurves

map_path = save_map(kmap, OUT / "kidnap-map.zarr", overwrite=True)
wb_session = Session.from_source(source_from_run(study, label="kidnap-site study"),
                                 map_path=str(map_path))
maps = MapState(wb_session)
loc_state = LocalizationState(wb_session, maps, frames=FrameStore(live.render, len(live)),
                              groundtruth=gt)
loc_state.frame = f0
pn.panel(SimilarityCurves(localization=loc_state))

# %%
loc_state.trajectory = traj
pn.panel(MapView(maps=maps, localization=loc_state))

# %% tags=["summary"]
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
