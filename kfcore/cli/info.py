"""``kf info MAP.zarr``: what a map store holds, after checking all of it.

The summary comes from :func:`kfcore.io.read_store_info`, which runs the same
full check as :func:`kfcore.io.load_map` (every file read, every chunk's
checksum, shapes, records): a store that ``load_map`` refuses, ``kf info``
refuses with the same one-line message naming the damaged file, and exit 2.
It ends with the map's health (:func:`kfcore.mapping.map_health`): segments
anchored or not, rejected links and closures, the largest uncertainty.
"""

from __future__ import annotations

import json

from kfcore.cli import UserError
from kfcore.io import StoreError, load_map, read_store_info
from kfcore.mapping import map_health

__all__ = ["register", "format_info", "run"]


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
        f"links          {info['n_links']}",
        f"  points used  {_stats(info['links']['n_points'])}",
        f"  residual     {_stats(info['links']['residual_px'], ' px')}",
        f"  similarity   {_stats(info['links']['similarity'])}",
        f"windows        {info['n_windows']}",
        "annotations    " + ", ".join(f"{n} {kind}" for kind, n in info["annotations"].items()),
        "parameters" + ("" if info["params"] else "     (none)"),
    ]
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
        health = map_health(load_map(args.map))
    except StoreError as exc:
        raise UserError(str(exc)) from None
    info["health"] = health.as_dict()
    info["health_lines"] = health.lines()
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
    else:
        print(format_info(info))
    return 0
