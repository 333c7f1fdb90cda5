"""``kf info MAP.zarr``: what a map store holds, after checking all of it.

The summary comes from :func:`kfcore.io.read_store_info`, which runs the same
full check as :func:`kfcore.io.load_map` (every file read, every chunk's
checksum, shapes, records): a store that ``load_map`` refuses, ``kf info``
refuses with the same one-line message naming the damaged file, and exit 2.
It ends with the map's health (:func:`kfcore.mapping.map_health`): segments
anchored or not, rejected links and closures, the largest uncertainty. A
merged map lists its sessions: each one's source, how the merge placed it and
an annotator's decision on that placement (accepted / rejected, the note).
"""

from __future__ import annotations

import json
from pathlib import Path

from kfcore.cli import UserError
from kfcore.io import Annotations, StoreError, load_map, read_store_info, resolve_store
from kfcore.mapping import map_health

__all__ = ["register", "format_info", "run", "session_rows"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "info", help="summarise a map store (schema, keyframes, camera, links, annotations)",
        description="Print what a keyframe map store holds: schema version, keyframes and "
                    "segments, camera, parameters, provenance, link quality and annotation "
                    "counts. The whole store is checked first, as loading it does: exit 2 "
                    "with a one-line message naming the damaged file when it is bad.")
    parser.add_argument("map", metavar="MAP.zarr", help="map store folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=run)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _stats(stats: dict | None, unit: str = "") -> str:
    if not stats:
        return "-"
    return (f"min {stats['min']:.4g}{unit}, median {stats['median']:.4g}{unit}, "
            f"max {stats['max']:.4g}{unit}")


def session_rows(kmap, map_path) -> list[dict]:
    """One plain record per session of a merged map: source, placement, the annotator's decision.

    Empty for a map of one session. The decisions are read only when the
    store has them (``kf info`` writes nothing into the store).
    """
    if not kmap.session_info:
        return []
    decisions = {}
    if (resolve_store(Path(map_path)) / "annotations" / "placements").is_dir():
        decisions = Annotations(map_path).placement_decisions()
    rows = []
    for s, rec in enumerate(kmap.session_info):
        placement = rec.get("placement") if isinstance(rec.get("placement"), dict) else {}
        d = decisions.get(s)
        rows.append({"session": s, "source": rec.get("source"), "status": placement.get("status"),
                     "n_keyframes": int((kmap.session_of_keyframe == s).sum()),
                     "n_links": placement.get("n_pairs"),
                     "decision": None if d is None else ("accepted" if d["accepted"]
                                                         else "rejected"),
                     "decided_by": None if d is None else d.get("author"),
                     "note": None if d is None else d.get("note")})
    return rows


def _session_line(row: dict) -> str:
    text = (f"  session {row['session']}: {row['source']}, {row['status']}, "
            f"{row['n_keyframes']} keyframes")
    if row["status"] == "placed":
        text += f", {row['n_links']} cross-map links"
    if row["decision"]:
        text += f"; placement {row['decision'].upper()} by the annotator"
        text += f" {row['decided_by']}" if row["decided_by"] else ""
        text += f" ({row['note']})" if row["note"] else ""
    elif row["status"] == "placed":
        text += "; placement not reviewed"
    return text


def format_info(info: dict) -> str:
    """The human-readable text ``kf info`` prints for :func:`kfcore.io.read_store_info`."""
    cam = info["camera"]
    lines = [
        f"map            {info['path']}",
        f"schema         {info['schema']} version {info['schema_version']}",
    ]
    if info.get("recovered_from"):
        lines.append(f"recovered from {info['recovered_from']} (an interrupted save set it aside)")
    fr = info["frame_range"]
    lines += [
        f"keyframes      {info['n_keyframes']} ({info['image_size'][0]}x{info['image_size'][1]} px), "
        f"source frames {fr[0]}..{fr[1]}",
        f"segments       {info['n_segments']}",
        f"camera         fx {cam['fx']:.6g}, fy {cam['fy']:.6g}, cx {cam['cx']:.6g}, "
        f"cy {cam['cy']:.6g}, ceiling height {cam['ceiling_height']:.6g} m",
    ]
    optics = [f"{k} {cam[k]:g}" for k in ("k1", "k2", "p1", "p2", "k3", "tilt_deg",
                                           "tilt_azimuth_deg") if cam.get(k)]
    if optics:
        lines.append(f"  optics       {', '.join(optics)} (frames rectified to the level "
                     "camera before matching)")
    lines += [
        f"links          {info['n_links']}",
        f"  points used  {_stats(info['links']['n_points'])}",
        f"  residual     {_stats(info['links']['residual_px'], ' px')}",
        f"  similarity   {_stats(info['links']['similarity'])}",
        f"windows        {info['n_windows']}",
        "annotations    " + ", ".join(f"{n} {kind}" for kind, n in info["annotations"].items()),
    ]
    if info.get("sessions"):
        lines.append(f"sessions       {len(info['sessions'])}")
        lines += [_session_line(row) for row in info["sessions"]]
    lines.append("parameters" + ("" if info["params"] else "     (none)"))
    lines += [f"  {key:<17} {_fmt(value)}" for key, value in sorted(info["params"].items())]
    lines.append("provenance" + ("" if info["provenance"] else "     (none)"))
    lines += [f"  {key:<17} {_fmt(value)}" for key, value in sorted(info["provenance"].items())
              if key != "health"]
    if info.get("health_lines"):
        lines.append("health")
        lines += [f"  {line}" for line in info["health_lines"]]
    return "\n".join(lines)


def run(args) -> int:
    try:
        info = read_store_info(args.map)
        kmap = load_map(args.map)
        health = map_health(kmap)
        sessions = session_rows(kmap, args.map)
        if sessions:                        # a merged map (a map of one video: no key)
            info["sessions"] = sessions
    except StoreError as exc:
        raise UserError(str(exc)) from None
    info["health"] = health.as_dict()
    info["health_lines"] = health.lines()
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
    else:
        print(format_info(info))
    return 0
