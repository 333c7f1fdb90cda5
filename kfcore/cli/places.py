"""``kf places MAP.zarr [--from stored|labels|structure] [--write]``: the rooms and corridors of a map.

Prints the place graph of a map: its places (name, kind, keyframes) and the
doorways between them (the links across, with the keyframes at their ends).
The graph comes from the map's ``places`` group (``--from stored``), from the
region labels of its keyframes (``--from labels``: the workbench's
annotations) or from the map's keyframe graph (``--from structure``:
doorways are where the graph narrows, :class:`PlaceParams`). Without
``--from``: the stored graph, else the labels when the map has any, else the
structure. ``--write`` stores the graph found in the map's ``places`` group
(atomically; nothing else of the store changes).
"""

from __future__ import annotations

import json
import sys

from kfcore.cli import UserError
from kfcore.cli import arguments
from kfcore.io import Annotations, has_places, load_map, load_places, save_places
from kfcore.mapping import PlaceGraph, PlaceParams, places_from_labels, places_from_structure

__all__ = ["register", "run", "SOURCES"]

#: Where ``--from`` takes the graph from.
SOURCES = ("stored", "labels", "structure")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "places", help="the rooms and corridors of a map (place graph), found or stored",
        description="Print the place graph of a map: its rooms and corridors with their "
                    "keyframes, and the doorways between them. The graph is the stored one "
                    "(--from stored), made from the region labels of keyframes (--from labels) "
                    "or found from the keyframe graph, where it narrows (--from structure). "
                    "Default: stored, else labels if the map has any, else structure. "
                    "--write stores it in the map's places group.")
    parser.add_argument("map", metavar="MAP.zarr", help="map store folder")
    parser.add_argument("--from", dest="source", choices=SOURCES, default=None,
                        help="where the places come from (default: stored, labels, structure: "
                             "the first the map has)")
    parser.add_argument("--write", action="store_true",
                        help="store the graph in the map's places group (replacing the one there)")
    parser.add_argument("--max-ncut", type=arguments.from_rule(PlaceParams, "max_ncut"),
                        default=None, help="structure: keep a split whose normalised cut is "
                                           f"below this (default {PlaceParams().max_ncut})")
    parser.add_argument("--min-place-keyframes",
                        type=arguments.from_rule(PlaceParams, "min_place_keyframes"), default=None,
                        help="structure: fewest keyframes on either side of a split (default "
                             f"{PlaceParams().min_place_keyframes})")
    parser.add_argument("--json", action="store_true", help="print the graph as JSON")
    parser.set_defaults(func=run)


def _params(args) -> PlaceParams:
    changes = {name: value for name, value in (("max_ncut", args.max_ncut),
                                               ("min_place_keyframes", args.min_place_keyframes))
               if value is not None}
    return PlaceParams().replace(**changes)


def _choose_source(args, labels_of) -> str:
    if args.source is not None:
        return args.source
    if has_places(args.map):
        return "stored"
    return "labels" if labels_of() else "structure"


def run(args) -> int:
    if args.source in ("stored", "labels") and (args.max_ncut is not None
                                                or args.min_place_keyframes is not None):
        raise UserError("--max-ncut and --min-place-keyframes tune --from structure only")
    kmap = load_map(args.map)
    cache = []

    def labels_of():
        if not cache:
            cache.append(Annotations(args.map).labels())
        return cache[0]

    source = _choose_source(args, labels_of)
    if source == "stored":
        if args.write:
            raise UserError("--write stores a graph made --from labels or --from structure; "
                            "the stored graph is already there")
        record = load_places(args.map)
        if record is None:
            raise UserError(f"{args.map} has no stored places; find them with --from labels or "
                            "--from structure (and --write to store them)")
        graph = PlaceGraph.from_record(record)
    elif source == "labels":
        labels = labels_of()
        if not labels:
            raise UserError(f"{args.map} has no region labels (label keyframes in the workbench, "
                            "or use --from structure)")
        graph = places_from_labels(kmap, labels)
    else:
        graph = places_from_structure(kmap, _params(args))
    graph.check_map(kmap)
    if args.json:
        print(json.dumps(graph.to_record(), indent=2))
    else:
        print(graph.table())
    if args.write:
        where = save_places(args.map, graph)
        print(f"wrote {where}", file=sys.stderr if args.json else sys.stdout)
    return 0
