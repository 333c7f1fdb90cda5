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
# # 02 · Keyframes, the global map, the mosaic and the zarr store
#
# From a study video to a keyframe map (section 3.2 and eq. 24 of the paper,
# read as in `../shared/docs/method.md`), on the simulator's `tiny` building:
#
# 1. **keyframe extraction**: frame 0 is keyframe 0; each keyframe is compared
#    with its next W = 50 frames; S_max is the best similarity, and the next
#    keyframe is the **last frame after the S_max frame whose S is still at
#    least 0.5 x S_max**, so consecutive keyframes share about half their view;
# 2. the **global map**: the relative pose of consecutive keyframes from their
#    ceiling points, chained by SE(2) composition, compared with ground truth;
# 3. the **ceiling mosaic**: keyframes drawn at their global poses (Fig. 17);
# 4. the **map store** (zarr 3), read back with plain `zarr` and `xarray`, without
#    kfcore (layout in `docs/map-store.md`).
#
# The plots are the workbench's (`workbench.plots`): the keyframe stepper's
# similarity curve, thumbnails and keyframe strip, the map view's poses over
# the mosaic. `KFMAP_NOTEBOOK_PRESET` picks another preset (default `tiny`).

# %%
import json
import math
import os
import time

import holoviews as hv
from IPython.display import display
import numpy as np
import pandas as pd

from nbsetup import read_notebook_settings, scene_outline, underlay  # notebooks/nbsetup.py
from workbench import plots  # the workbench's plot builders: the same figures as the app

hv.extension("bokeh")
QUICK, OUT = read_notebook_settings()  # KFMAP_NOTEBOOK_QUICK, KFMAP_NOTEBOOK_OUT

# %% [markdown]
# ## The study run
#
# The simulator renders the study run and writes it as `kf simulate` does:
# `frames/000000.png ...`, `frames.csv` (ground truth: pose, region), `scene.yaml`
# (with the camera). The map is built from that folder, streamed.

# %%
from kfcore import sim
from kfcore.io import open_frames

PRESET = os.environ.get("KFMAP_NOTEBOOK_PRESET", "tiny")
study = sim.simulate(PRESET, run="study", size=(320, 240), seed=0)
study_dir = sim.write_run(study, OUT / "study", progress=False, overwrite=True)
camera, scene = study.camera, study.scene
gt = study.groundtruth
poses_true = gt[["x", "y", "heading"]].to_numpy(float)
print(f"preset {PRESET!r}: {len(study)} frames in {study_dir}; {camera}")

(scene_outline(scene) * hv.Path([poses_true[:, :2]], kdims=["x", "y"],
                                label="study path").opts(color="#1f77b4", line_width=2)
 ).opts(title="the site and the study path (ground truth)", width=560,
        height=int(560 * 0.55), data_aspect=1, xlabel="x (m)", ylabel="y (m)")

# %% [markdown]
# ## Keyframe extraction, window by window
#
# `kfcore.mapping.extract_keyframes` streams the frames once through
# `iter_windows`, the generator the app's keyframe stepper drives one window
# at a time: for each keyframe, the similarity curve of its window, S_max, the
# chosen next keyframe and why. Only a window of frames and their features is
# in memory, whatever the length of the video.

# %%
from kfcore.mapping import extract_keyframes, select_next_keyframe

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

# %% [markdown]
# The curves: S of each keyframe against the frames of its window, the S_max
# line and the 0.5 x S_max line; the red diamond is the chosen next keyframe.
# With more than a few windows, a slider picks one.

# %%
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

# %% [markdown]
# The rule is a pure function of a curve (`select_next_keyframe`), so it can
# be checked on its own: applied to the first window's curve it picks the same
# frame as the extraction did. Below, that window's frames.

# %%
w = extraction.windows[0]
sel = select_next_keyframe(w.similarity, ratio=RATIO)
print(sel)
assert sel.offset is None or w.frame_indices[sel.offset] == w.chosen_frame
plots.thumbnails_plot([frames_src.read(int(i)) for i in w.frame_indices], list(w.frame_indices),
                      highlight=[] if w.chosen_frame is None else [w.chosen_frame],
                      columns=10, thumb_width=56,
                      title="the window of keyframe 0 (next keyframe framed in red)",
                      width=620)

# %% [markdown]
# ## The global map
#
# `kfcore.mapping.map_from_extraction` links consecutive keyframes by their
# relative pose (ceiling points, metres), chains the global poses by SE(2)
# composition from the first keyframe's pose (here the true start pose, so
# the map and the ground truth share one frame), refines them with the loop
# closures it finds, and records every window and link with the provenance.
# (`build_map` does the extraction and this in one call, as `kf build` does.)
# Against the true poses of the keyframes' frames:

# %%
from kfcore import make_provenance
from kfcore.mapping import map_from_extraction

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

# %%
truth_layer = (hv.Path([poses_true[:, :2]], kdims=["x", "y"], label="true path").opts(
                   color="#444444", line_dash="dashed", line_width=1)
               * hv.Points(truth[:, :2], kdims=["x", "y"], label="true keyframe poses").opts(
                   color="#2ca02c", size=12, marker="square", fill_alpha=0))
underlay(plots.map_plot(kmap.poses, segments=kmap.segments, width=560, arrow_m=0.4),
         scene_outline(scene), truth_layer,
         title=f"{len(kmap)} keyframes: global poses (orange) against the truth (green)")

# %% [markdown]
# ## The ceiling mosaic (Fig. 17)
#
# The keyframes drawn at their global poses; each mosaic pixel comes from the
# keyframe that sees it closest to its image centre (least wall distortion).
# The scale is the keyframes' own ceiling resolution, `1 / s` with
# `s = f / (dx T_z)`; `Mosaic.world_to_pixel` / `pixel_to_world` convert.

# %%
from kfcore.mapping import make_mosaic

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

# %% [markdown]
# ## Saving to zarr
#
# `kfcore.io.save_map` writes one zarr 3 group (atomically: beside, then
# swapped into place). `kfcore.io.load_map` reads it back and checks it.

# %%
from kfcore.io import load_map, save_map

map_path = save_map(kmap, OUT / "map.zarr", overwrite=True)
back = load_map(map_path)
assert np.array_equal(back.images, kmap.images) and np.allclose(back.poses, kmap.poses)
assert len(back.windows) == len(kmap.windows) and len(back.links) == len(kmap.links)
size_kb = sum(f.stat().st_size for f in map_path.rglob("*") if f.is_file()) / 1024
print(f"saved {map_path} ({size_kb:.0f} kB); load_map gives back the same map")

# %% [markdown]
# ### Reading it with plain zarr (no kfcore)
#
# Everything is in named arrays with zarr 3 `dimension_names`; the camera,
# parameters and provenance are root attributes. The similarity curves of all
# windows are ragged arrays: window `j` is `offsets[j]:offsets[j+1]`.

# %%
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

# %% [markdown]
# ### Reading it with xarray
#
# The same arrays come out as labelled datasets (pass `consolidated=False`:
# annotations are written item by item, so there is no consolidated metadata).

# %%
import xarray as xr

kf = xr.open_zarr(str(map_path), group="keyframes", consolidated=False)
kf = kf.assign_coords(pose_component=kf.pose.attrs["components"])
links_ds = xr.open_zarr(str(map_path), group="links", consolidated=False)
windows_ds = xr.open_dataset(str(map_path), group="windows", engine="zarr", consolidated=False)
assert dict(kf.sizes) == {"keyframe": len(kmap), "row": camera.height, "col": camera.width,
                          "pose_component": 3, "pose_component_2": 3}
assert np.allclose(kf.pose.sel(pose_component="x").values, kmap.poses[:, 0])
print(kf)
print(links_ds)
plots.frame_image(kf.image.isel(keyframe=len(kmap) - 1).values,
                  title=f"keyframe {len(kmap) - 1} read by xarray")

# %% [markdown]
# ## The same views as the app
#
# The workbench's keyframe stepper (stepped forward twice here) and map view
# on this map: with a live kernel, the buttons and the click on a keyframe
# work as in the served app.

# %%
import panel as pn

pn.extension()
from workbench.state import LocalizationState, MapState, Session, StepperState
from workbench.views import KeyframeStepper, MapView

wb_session = Session.from_path(study_dir, map_path=map_path)
stepper = StepperState(wb_session)
stepper.forward()
stepper.forward()
assert stepper.current.frame_index == kf_frame[min(1, len(kf_frame) - 1)]
pn.panel(KeyframeStepper(state=stepper))

# %%
maps = MapState(wb_session)
pn.panel(MapView(maps=maps, localization=LocalizationState(wb_session, maps)))

# %% tags=["summary"]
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
