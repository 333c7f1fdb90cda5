"""The run report: PNG figures and one HTML page (matplotlib, Agg backend).

- ``map.png``: the ceiling mosaic in world metres, the scene's polygons, the
  study path and the keyframe poses with their headings;
- ``trajectory_<name>.png``: per method, the ground-truth path under the
  localized positions coloured by their error (the colour bar spans the
  errors), not-localized frames and kidnap landings marked, and the error of
  each frame along the run;
- ``regions.png``: RMSE per region, the method and the baselines side by side;
- ``similarity.png``: the keyframe-extraction windows, ``S / S_max`` of every
  window as one row of a heatmap (the ``0.5 x S_max`` rule at its white
  centre) and a few windows' curves with their ``S_max`` and ``0.5 x S_max``;
- ``report.html``: the tables (per region, per method, the localizer settings
  each run recorded) and the figures.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import html
from pathlib import Path

import numpy as np

from kfcore.mapping.params import LocalizerParams
from kfcore.parameters import field_rule

__all__ = ["MethodResult", "write_report", "comparison_table", "comparison_text",
           "error_colour_limit"]

#: the keyframe rule's ratio when a map does not record it (``params["keyframes"]["ratio"]``)
DEFAULT_RULE_RATIO = 0.5
#: the ground-truth path is drawn this wide (points) under localized dots of this area
#: (points^2, i.e. about 2.4 pt across), so it shows on both sides of them
GT_LINE_WIDTH_PT = 5.0
DOT_AREA_PT2 = 6.0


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
    # only the keyframes of the mosaic's pose frame: an unanchored segment's poses are in a
    # frame of their own and would land at a meaningless place here
    drawn = np.asarray(getattr(mosaic, "keyframes", np.arange(len(kmap))), np.int64)
    p = kmap.poses[drawn]
    ax.quiver(p[:, 0], p[:, 1], np.cos(p[:, 2]), np.sin(p[:, 2]), color="tab:red",
              angles="xy", scale_units="xy", scale=3.0, width=0.004, label="keyframes")
    ax.scatter(p[:, 0], p[:, 1], s=10, color="tab:red")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    title = (f"Keyframe map: {len(kmap)} keyframes, {kmap.n_segments} segment(s); "
             f"mosaic {mosaic.metres_per_pixel * 100:.1f} cm/px")
    if getattr(mosaic, "left_out", ()):
        title += (f"\nNOT drawn: {mosaic.n_left_out} keyframes of unanchored segment(s) "
                  f"{', '.join(map(str, mosaic.left_out))} (poses in frames of their own)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    out = _save(fig, Path(path))
    plt.close(fig)
    return out


#: errors up to this (a nanometre) are zero for the colour bar (no float underflow in its rounding)
_ZERO_ERROR_M = 1e-9


def error_colour_limit(errors) -> tuple[float, bool]:
    """Upper end of the position-error colour bar, and whether larger errors exist.

    The bar spans 0 to the largest error, rounded up to two significant digits,
    so the colours use the whole bar whatever the scale of the errors. When a few
    outliers (a frame in the wrong room) dwarf the rest, the largest error is
    more than twice the 99th percentile: the bar then spans the 99th percentile
    and the larger errors take its top colour (an arrow on the bar).

    Parameters
    ----------
    errors : array_like
        Position errors, metres (non-finite values are ignored).

    Returns
    -------
    (vmax, clipped) : (float, bool)
        ``vmax > 0`` in metres; ``clipped`` is True when some error exceeds it.
    """
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    e = e[np.isfinite(e)]
    if not e.size or e.max() <= _ZERO_ERROR_M:
        return 0.01, False
    top, p99 = float(e.max()), float(np.percentile(e, 99))
    upper = p99 if p99 > _ZERO_ERROR_M and top > 2 * p99 else top
    step = 10.0 ** (np.floor(np.log10(upper)) - 1)       # two significant digits
    vmax = max(float(np.ceil(upper / step - 1e-9) * step), upper)   # never below by rounding
    return vmax, bool(top > vmax)


def trajectory_figure(result: MethodResult, gt, *, scene=None, kidnap_ts=None,
                      vmax: float | None = None):
    """The trajectory figure of :func:`plot_trajectory` (a matplotlib Figure, not saved).

    Top: the ground-truth path (a wide grey line) under the localized
    positions (small dots coloured by their error; the colour bar spans the
    errors, see :func:`error_colour_limit`), not-localized frames, wrong-room
    frames and kidnap landings. Bottom: the error of each localized frame
    along the run, in the same colours, with the RMSE.
    """
    plt = _plt()
    ev, run = result.evaluation, result.run
    fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(9, 7.5), height_ratios=(3, 1),
                                     layout="constrained")
    _draw_scene(ax, scene)
    line = gt.xy.astype(float).copy()
    landings = [k["gt_index"] for k in ev.kidnaps]
    if landings:          # no line across a kidnap: the robot was carried
        line = np.insert(line, landings, np.nan, axis=0)
    # wider than the dots are across, so the path shows on both sides of them
    ax.plot(line[:, 0], line[:, 1], color="0.72", lw=GT_LINE_WIDTH_PT, solid_capstyle="round",
            zorder=1, label="ground truth")
    est_xy = run.poses[run.localized][:, :2]
    if vmax is None:
        vmax, clipped = error_colour_limit(ev.errors)
    else:
        clipped = bool(ev.errors.size and ev.errors.max() > vmax)
    if ev.est_index.size:
        sc = ax.scatter(est_xy[ev.est_index, 0], est_xy[ev.est_index, 1], c=ev.errors,
                        s=DOT_AREA_PT2, cmap="viridis", vmin=0, vmax=vmax, alpha=0.85,
                        linewidths=0, zorder=2, label="localized (colour: error)")
        fig.colorbar(sc, ax=[ax, ax_err], label="position error (m)", shrink=0.6,
                     extend="max" if clipped else "neither")
        t = gt.timestamps[ev.gt_index]
        ax_err.scatter(t, ev.errors, c=ev.errors, s=8, cmap="viridis", vmin=0, vmax=vmax,
                       linewidths=0)
        ax_err.axhline(ev.rmse, color="0.3", lw=0.8, ls="--", label=f"RMSE {ev.rmse:.3f} m")
        ax_err.set_ylim(0, 1.08 * max(float(ev.errors.max()), 1e-3))
        ax_err.legend(loc="upper right", fontsize=8)
    if ev.wrong_room is not None and ev.wrong_room.any():
        w = ev.est_index[ev.wrong_room]
        ax.scatter(est_xy[w, 0], est_xy[w, 1], marker="s", facecolor="none", color="tab:red",
                   s=40, zorder=4, label=f"wrong room ({int(ev.wrong_room.sum())})")
    # not localized: ground-truth positions of the frames with no estimate
    have = np.zeros(len(gt), bool)
    have[ev.gt_index] = True
    miss = ~have
    if miss.any():
        ax.scatter(gt.xy[miss, 0], gt.xy[miss, 1], marker="x", color="tab:red", s=18, zorder=3,
                   label=f"not localized ({int(miss.sum())})")
        ax_err.plot(gt.timestamps[miss], np.zeros(int(miss.sum())), "|", color="tab:red",
                    ms=8, label="not localized")
    if kidnap_ts:
        for k in ev.kidnaps:
            g = k["gt_index"]
            ax.scatter(gt.xy[g, 0], gt.xy[g, 1], marker="*", s=140,
                       color="gold" if k["recovered"] else "tab:red", edgecolor="k", zorder=5)
            ax_err.axvline(gt.timestamps[g], color="goldenrod", lw=0.8, zorder=0)
        ax.scatter([], [], marker="*", s=140, color="gold", edgecolor="k",
                   label=f"kidnap landing ({ev.kidnaps_recovered}/{len(ev.kidnaps)} recovered)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(f"{result.name}: RMSE {ev.rmse:.3f} m, {100 * ev.share_localized:.1f} % "
                 f"localized")
    ax.legend(loc="best", fontsize=8)
    ax_err.set_xlabel("time (s)" + (" (vertical lines: kidnap landings)" if kidnap_ts and
                                    ev.kidnaps else ""))
    ax_err.set_ylabel("error (m)")
    ax_err.set_title("Position error along the run", fontsize=10)
    return fig


def plot_trajectory(result: MethodResult, gt, path, *, scene=None, kidnap_ts=None,
                    vmax: float | None = None) -> Path:
    """Ground truth, localized positions coloured by error, misses and kidnaps (a PNG).

    ``vmax``: upper end of the error colour bar, metres (default: spans the
    errors, :func:`error_colour_limit`). See :func:`trajectory_figure`.
    """
    plt = _plt()
    fig = trajectory_figure(result, gt, scene=scene, kidnap_ts=kidnap_ts, vmax=vmax)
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


def window_ratios(kmap) -> tuple[np.ndarray, np.ndarray]:
    """``S / S_max`` of every extraction window against the frame offset from its keyframe.

    Returns
    -------
    ratio : (n_windows, n_offsets) float64
        Row ``j``: window ``j``'s similarities divided by its ``S_max``, at
        offset ``frame - keyframe frame`` (column ``offset - 1``); NaN where
        the window compared no frame at that offset or its ``S_max`` is 0.
    offsets : (n_offsets,) int64
        ``1 .. largest offset``.
    """
    rows = []
    for w in kmap.windows:
        start = int(kmap.frame_indices[w.keyframe])
        rows.append((w.frame_indices - start, w.similarity, w.s_max))
    n_off = max([int(off.max()) for off, _, _ in rows if off.size] + [1])
    ratio = np.full((len(rows), n_off), np.nan)
    for j, (off, s, s_max) in enumerate(rows):
        keep = (off >= 1) & (off <= n_off)
        if s_max > 0:
            ratio[j, off[keep] - 1] = s[keep] / s_max
    return ratio, np.arange(1, n_off + 1, dtype=np.int64)


def similarity_figure(kmap, *, n_sample: int = 6):
    """The keyframe-extraction figure of :func:`plot_similarity` (a Figure, not saved).

    Top: one row per window, ``S / S_max`` against the frame offset from the
    window's keyframe (:func:`window_ratios`), white at the rule's ratio (the
    map's ``params["keyframes"]["ratio"]``, 0.5), blue above it, red below;
    each row's ``S_max`` (circle) and the frame chosen as the next keyframe
    (bar: the last one at or above ``0.5 x S_max`` after ``S_max``). Bottom:
    up to ``n_sample`` windows spread over the run, ``S`` itself with the
    ``S_max`` and ``0.5 x S_max`` lines and the chosen frame.
    """
    plt = _plt()
    from matplotlib.colors import TwoSlopeNorm  # lazy: matplotlib, see _plt

    windows = kmap.windows
    if not windows:
        fig, ax = plt.subplots(figsize=(6, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, "this map records no keyframe-extraction windows", ha="center")
        return fig
    rule = float((kmap.params.get("keyframes") or {}).get("ratio", DEFAULT_RULE_RATIO))
    ratio, offsets = window_ratios(kmap)
    starts = [int(kmap.frame_indices[w.keyframe]) for w in windows]
    rows = min(len(windows), 80)
    fig = plt.figure(figsize=(11, 4.8 + rows * 0.06), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=(1.0 + rows / 40, 1.0))
    ax = top.subplots()
    cmap = plt.get_cmap("RdBu").with_extremes(bad="0.88")
    im = ax.imshow(ratio, aspect="auto", interpolation="nearest", cmap=cmap,
                   norm=TwoSlopeNorm(vmin=0.0, vcenter=rule, vmax=1.0),
                   extent=(offsets[0] - 0.5, offsets[-1] + 0.5, len(windows) - 0.5, -0.5))
    peak_j, peak_off, chosen_j, chosen_off = [], [], [], []
    for j, (w, start) in enumerate(zip(windows, starts)):
        if w.similarity.size and w.s_max > 0:
            peak_j.append(j)
            peak_off.append(int(w.frame_indices[int(np.argmax(w.similarity))]) - start)
        if w.chosen_frame is not None:
            chosen_j.append(j)
            chosen_off.append(w.chosen_frame - start)
    ax.scatter(peak_off, peak_j, s=14, marker="o", facecolor="none", edgecolor="k", lw=0.8)
    ax.scatter(chosen_off, chosen_j, s=40, marker="|", color="k", lw=1.8)
    ax.set_xlabel("frames after the window's keyframe")
    ax.set_ylabel("window (from keyframe)")
    ticks = np.unique(np.linspace(0, len(windows) - 1, min(len(windows), 14)).round().astype(int))
    ax.set_yticks(ticks, [str(windows[j].keyframe) for j in ticks])
    ax.set_title(f"Keyframe extraction: S / S_max of each of the {len(windows)} windows\n"
                 f"circle: S_max; bar: the next keyframe, last >= {rule:g} S_max after S_max; "
                 "grey: not compared", fontsize=10)
    bar = top.colorbar(im, ax=ax, shrink=0.9)
    bar.set_ticks(sorted({0.0, rule, 1.0}))
    bar.set_label(f"S / S_max ({rule:g}: the rule)")
    # the sample: windows that compared frames, spread evenly over the run
    full = np.flatnonzero([w.similarity.size > 0 for w in windows])
    if not full.size:
        bottom.text(0.5, 0.5, "no window compared any frame", ha="center", va="center")
        return fig
    sample = full[np.unique(np.linspace(0, full.size - 1, min(n_sample, full.size))
                            .round().astype(int))]
    axes = np.atleast_1d(bottom.subplots(1, len(sample), sharex=True))
    for a, j in zip(axes, sample):
        w, start = windows[j], starts[j]
        a.plot(w.frame_indices - start, w.similarity, color="tab:blue", lw=1.0)
        a.axhline(w.s_max, color="k", lw=0.8, ls="--", label="S_max")
        a.axhline(rule * w.s_max, color="tab:red", lw=0.8, ls=":", label=f"{rule:g} S_max")
        if w.chosen_frame is not None:
            a.axvline(w.chosen_frame - start, color="0.4", lw=0.8, label="chosen")
        a.set_title(f"keyframe {w.keyframe} (frame {start})\n{w.reason}", fontsize=8)
        a.set_xlabel("frames after keyframe", fontsize=8)
        a.tick_params(labelsize=7)
        a.set_ylim(bottom=0)
    axes[0].set_ylabel("S (eq. 23)")
    axes[-1].legend(loc="upper right", fontsize=7)
    bottom.suptitle(f"{sample.size} of the windows: S with S_max and {rule:g} S_max",
                    fontsize=10)
    return fig


def plot_similarity(kmap, path) -> Path:
    """The keyframe-extraction windows as a PNG (see :func:`similarity_figure`)."""
    plt = _plt()
    fig = similarity_figure(kmap)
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


def localizer_settings_rows(results: list[MethodResult]) -> list[dict]:
    """The localizer settings each run recorded, one row per setting, one column per method.

    The values are those of ``LocalizationRun.localizer_settings`` (the run's
    :class:`kfcore.mapping.params.LocalizerParams`), written for a reader:
    ``None`` as what it means for that field ("every keyframe", "no limit"),
    a shortlist at least as long as the map as "every keyframe compared".
    A method that records no settings (the ORB baseline) gets "-".
    """
    rules = {f.name: field_rule(f) for f in dataclasses.fields(LocalizerParams)}
    recorded = [getattr(m.run, "localizer_settings", None) for m in results]
    names = list(rules)
    for settings in recorded:
        names += [k for k in (settings or {}) if k not in names]
    rows = []
    for name in names:
        row = {"setting": name}
        for m, settings in zip(results, recorded):
            row[m.name] = _setting_text(name, (settings or {}).get(name, _MISSING),
                                        rules.get(name, {}), m.n_keyframes)
        rows.append(row)
    return rows


_MISSING = object()


def _setting_text(name: str, value, rule: dict, n_keyframes: int) -> str:
    if value is _MISSING:
        return "-"
    if value is None:
        return rule.get("none_means") or "none"
    if name == "shortlist" and isinstance(value, int) and value >= n_keyframes:
        return f"{value} (>= the map's {n_keyframes} keyframes: every keyframe compared)"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _html_table(rows: list[dict], columns: list[str]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr>"]
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if v is None:      # not applicable (no regions: no wrong-room count), as in the text
                v = "-"
            elif isinstance(v, float):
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
    settings_rows = localizer_settings_rows(results)
    if any(getattr(m.run, "localizer_settings", None) for m in results):
        parts.append("<h2>Localizer settings, as each run recorded them</h2>")
        parts.append(_html_table(settings_rows, ["setting"] + [m.name for m in results]))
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
        if p.name == "map.png" and getattr(mosaic, "warning", None):
            parts.append(f"<p><b>Warning</b>: {html.escape(mosaic.warning)}.</p>")
    parts.append("</body></html>")
    page = out / "report.html"
    tmp = out / ".report.html.tmp"
    tmp.write_text("\n".join(parts), encoding="utf-8")
    tmp.replace(page)
    return page
