"""The run report: PNG figures and one HTML page (matplotlib, Agg backend).

- ``map.png``: the ceiling mosaic in world metres, the scene's polygons, the
  study path and the keyframe poses with their headings;
- ``trajectory_<name>.png``: per method, the ground-truth path and the
  localized positions coloured by their error (m), not-localized frames and
  kidnap landings marked;
- ``regions.png``: RMSE per region, the method and the baselines side by side;
- ``similarity.png``: the keyframe-extraction similarity curves;
- ``report.html``: the tables (per region, per method) and the figures.
"""

from __future__ import annotations

from dataclasses import dataclass
import html
from pathlib import Path

import numpy as np

__all__ = ["MethodResult", "write_report", "comparison_table", "comparison_text"]


@dataclass
class MethodResult:
    """One localization method's outcome on a run, for the report."""

    name: str
    run: object            # kfcore.mapping.localize_run.LocalizationRun
    evaluation: object     # kfcore.evaluation.evaluate.Evaluation
    n_keyframes: int
    note: str = ""


def _plt():
    # matplotlib is only needed when a report is drawn, and its backend must be chosen
    # (Agg, no display) before pyplot is imported
    import matplotlib  # lazy: see above

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen

    return plt


def _draw_scene(ax, scene):
    if scene is None:
        return
    for s in scene.spaces:
        poly = np.vstack([s.polygon, s.polygon[:1]])
        ax.plot(poly[:, 0], poly[:, 1], color="tab:orange", lw=1.0, alpha=0.8)
        c = s.polygon.mean(0)
        ax.text(c[0], c[1], s.name, color="tab:orange", fontsize=8, ha="center", va="center",
                alpha=0.9)


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    return path


def plot_map(kmap, mosaic, path, *, scene=None, study_xy=None) -> Path:
    """The mosaic with the keyframe poses (and the scene and study path)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 7))
    ax.imshow(mosaic.image, cmap="gray", extent=mosaic.extent, origin="upper",
              interpolation="nearest")
    _draw_scene(ax, scene)
    if study_xy is not None:
        ax.plot(study_xy[:, 0], study_xy[:, 1], color="tab:cyan", lw=0.6, alpha=0.7,
                label="study path (ground truth)")
    p = kmap.poses
    ax.quiver(p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2]), color="tab:red",
              angles="xy", scale_units="xy", scale=3.0, width=0.004, label="keyframes")
    ax.scatter(p[:, 0], p[:, 1], s=10, color="tab:red")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(f"Keyframe map: {len(kmap)} keyframes, {kmap.n_segments} segment(s); "
                 f"mosaic {mosaic.metres_per_pixel * 100:.1f} cm/px")
    ax.legend(loc="best", fontsize=8)
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def plot_trajectory(result: MethodResult, gt, path, *, scene=None, kidnap_ts=None,
                    vmax: float = 0.3) -> Path:
    """Ground truth, localized positions coloured by error, misses and kidnaps."""
    plt = _plt()
    ev, run = result.evaluation, result.run
    fig, ax = plt.subplots(figsize=(9, 7))
    _draw_scene(ax, scene)
    line = gt.xy.astype(float).copy()
    jumps = [k["gt_index"] for k in ev.kidnaps]
    if jumps:          # no line across a kidnap: the robot was carried
        line = np.insert(line, jumps, np.nan, axis=0)
    ax.plot(line[:, 0], line[:, 1], color="0.6", lw=1.0, label="ground truth")
    est_xy = run.poses[run.localized][:, :2]
    if ev.est_index.size:
        sc = ax.scatter(est_xy[ev.est_index, 0], est_xy[ev.est_index, 1], c=ev.errors, s=9,
                        cmap="viridis", vmin=0, vmax=vmax, label="localized")
        fig.colorbar(sc, ax=ax, label="position error (m)", shrink=0.8)
    if ev.wrong_room is not None and ev.wrong_room.any():
        w = ev.est_index[ev.wrong_room]
        ax.scatter(est_xy[w, 0], est_xy[w, 1], marker="s", facecolor="none", color="tab:red",
                   s=40, label=f"wrong room ({int(ev.wrong_room.sum())})")
    # not localized: ground-truth positions of the frames with no estimate
    have = np.zeros(len(gt), bool)
    have[ev.gt_index] = True
    miss = ~have
    if miss.any():
        ax.scatter(gt.xy[miss, 0], gt.xy[miss, 1], marker="x", color="tab:red", s=18,
                   label=f"not localized ({int(miss.sum())})")
    if kidnap_ts:
        for k in ev.kidnaps:
            g = k["gt_index"]
            ax.scatter(gt.xy[g, 0], gt.xy[g, 1], marker="*", s=140,
                       color="gold" if k["recovered"] else "tab:red", edgecolor="k", zorder=5)
        ax.scatter([], [], marker="*", s=140, color="gold", edgecolor="k",
                   label=f"kidnap landing ({ev.kidnaps_recovered}/{len(ev.kidnaps)} recovered)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(f"{result.name}: RMSE {ev.rmse:.3f} m, {100 * ev.share_localized:.1f} % "
                 f"localized")
    ax.legend(loc="best", fontsize=8)
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def plot_regions(results: list[MethodResult], path) -> Path:
    """RMSE per region, methods side by side."""
    plt = _plt()
    regions = sorted({r.region for m in results for r in m.evaluation.regions}) + ["all"]
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / max(1, len(results))
    for j, m in enumerate(results):
        by = {r.region: r for r in m.evaluation.regions}
        by["all"] = m.evaluation.overall
        vals = [by[r].rmse if r in by else np.nan for r in regions]
        ax.bar(np.arange(len(regions)) + j * width, vals, width, label=m.name)
    ax.set_xticks(np.arange(len(regions)) + width * (len(results) - 1) / 2)
    ax.set_xticklabels(regions)
    ax.set_ylabel("position RMSE (m)")
    ax.set_title("Localization RMSE per region")
    ax.legend(fontsize=8)
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def plot_similarity(kmap, path) -> Path:
    """Every extraction window's curve against the frame index, keyframes marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 3.5))
    for w in kmap.windows:
        if w.frame_indices.size:
            ax.plot(w.frame_indices, w.similarity, lw=0.8)
    for f in kmap.frame_indices:
        ax.axvline(f, color="0.8", lw=0.5, zorder=0)
    ax.set_xlabel("frame index")
    ax.set_ylabel("similarity S (eq. 23)")
    ax.set_title("Keyframe extraction: S of each keyframe's window (grey lines: keyframes)")
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


def comparison_table(results: list[MethodResult]) -> list[dict]:
    """Rows ``method x region`` with RMSE, share localized and wrong-room counts."""
    rows = []
    for m in results:
        ev = m.evaluation
        for r in ev.regions + [ev.overall]:
            d = r.as_dict()
            d["method"] = m.name
            d["keyframes"] = m.n_keyframes
            rows.append(d)
    return rows


def comparison_text(results: list[MethodResult]) -> str:
    """Side-by-side table as text: per region RMSE / localized / wrong room, per method."""
    regions = sorted({r.region for m in results for r in m.evaluation.regions}) + ["all"]
    head = f"{'region':<14}" + "".join(f"{m.name[:30]:>32}" for m in results)
    sub = f"{'':<14}" + "".join(f"{'RMSE m / loc % / wrong':>32}" for _ in results)
    lines = [head, sub]
    for reg in regions:
        cells = []
        for m in results:
            by = {r.region: r for r in m.evaluation.regions}
            by["all"] = m.evaluation.overall
            r = by.get(reg)
            if r is None:
                cells.append(f"{'-':>32}")
            else:
                wr = "-" if r.n_wrong_room is None else str(r.n_wrong_room)
                cells.append(f"{r.rmse:>13.3f} / {100 * r.share_localized:5.1f} / {wr:>6}    ")
        lines.append(f"{reg:<14}" + "".join(cells))
    kid = [m for m in results if m.evaluation.kidnaps]
    for m in kid:
        ev = m.evaluation
        lines.append(f"{m.name}: kidnaps recovered on the first frame after landing "
                     f"{ev.kidnaps_recovered}/{len(ev.kidnaps)}")
    return "\n".join(lines)


def _html_table(rows: list[dict], columns: list[str]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr>"]
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if isinstance(v, float):
                v = "nan" if not np.isfinite(v) else (f"{100 * v:.1f} %" if c.startswith("share")
                                                      else f"{v:.3f}")
            cells.append(f"<td>{html.escape(str(v))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def write_report(out_dir, *, kmap, mosaic, results: list[MethodResult], groundtruth,
                 scene=None, study_xy=None, title: str = "kfmap run", summary: dict | None = None
                 ) -> Path:
    """Write the figures and ``report.html`` into ``out_dir``; returns the HTML path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = [("Keyframe map over the ceiling mosaic", plot_map(kmap, mosaic, out / "map.png",
                                                               scene=scene, study_xy=study_xy))]
    has_kidnaps = any(m.evaluation.kidnaps for m in results)
    for m in results:
        slug = "".join(ch if ch.isalnum() else "_" for ch in m.name.lower()).strip("_")
        figs.append((f"Trajectory: {m.name}",
                     plot_trajectory(m, groundtruth, out / f"trajectory_{slug}.png", scene=scene,
                                     kidnap_ts=has_kidnaps)))
    figs.append(("RMSE per region", plot_regions(results, out / "regions.png")))
    if kmap.windows:
        figs.append(("Similarity curves", plot_similarity(kmap, out / "similarity.png")))
    cols = ["method", "keyframes", "region", "frames", "share_localized", "rmse_m", "median_m",
            "max_m", "wrong_room"]
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             "</title><style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;"
             "padding:3px 8px;text-align:right}img{max-width:100%}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    if summary:
        parts.append("<h2>Summary</h2>" + _html_table(
            [{"item": k, "value": v} for k, v in summary.items()], ["item", "value"]))
    parts.append("<h2>Localization, method and baselines on the same frames</h2>")
    parts.append("<p>Position errors in metres, no alignment (the map is anchored at the study "
                 "run's first pose). Share localized is always next to the error: frames below "
                 "the similarity threshold get no pose.</p>")
    parts.append(_html_table(comparison_table(results), cols))
    for m in results:
        if m.evaluation.kidnaps:
            parts.append(f"<h3>Kidnaps: {html.escape(m.name)}</h3>")
            parts.append(_html_table(m.evaluation.kidnaps,
                                     ["timestamp", "localized", "error_m", "recovered"]))
        if m.note:
            parts.append(f"<p><b>{html.escape(m.name)}</b>: {html.escape(m.note)}</p>")
    for caption, p in figs:
        parts.append(f"<h2>{html.escape(caption)}</h2><img src='{html.escape(p.name)}'>")
    parts.append("</body></html>")
    page = out / "report.html"
    tmp = out / ".report.html.tmp"
    tmp.write_text("\n".join(parts), encoding="utf-8")
    tmp.replace(page)
    return page
