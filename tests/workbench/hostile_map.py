"""A shared map whose every field the workbench shows holds HTML that would run script.

Used by the headless escaping tests (tests/workbench/test_hostile_maps.py) and
the browser test (tests/browser/test_workbench_browser.py). The map is a copy
of a real map store with:

* a folder name, provenance fields and an author that are HTML;
* valid annotation items of every kind whose free text (region, sign names,
  note text) is HTML, shown as text;
* malformed items in every kind (HTML as id, as keyframe, as folder name, as a
  decision; a keyframe out of range), skipped on load and reported.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import shutil

from kfcore import Annotations

__all__ = ["XSS", "PAYLOADS", "HOSTILE_NAME", "HostileMap", "make_hostile_map", "write_item"]

#: script in an attribute: runs when set as innerHTML (what a Panel HTML pane does)
XSS = "<img src=x onerror=alert(1)>"
#: more of the same kind, and a script tag (which must show as text too)
PAYLOADS = (XSS, "<svg onload=alert(2)>", "<script>alert(3)</script>",
            "\"'><img src=y onerror=alert(4)>")
#: the map's folder name (no "/" in a name)
HOSTILE_NAME = "<img src=x onerror=alert(5)>.zarr"


@dataclass(frozen=True)
class HostileMap:
    path: Path
    shown: tuple[str, ...]        # texts the page shows (escaped, literally)
    n_malformed: int              # malformed items the reader must skip


def write_item(store: Path, kind: str, folder: str, record) -> None:
    """Put a raw item (as any program could write it) into ``annotations/<kind>/<folder>``."""
    item = store / "annotations" / kind / folder
    item.mkdir(parents=True)
    doc = {"zarr_format": 3, "node_type": "group", "attributes": record}
    (item / "zarr.json").write_text(json.dumps(doc), encoding="utf-8")


def make_hostile_map(src_map: Path, folder: Path) -> HostileMap:
    """Copy ``src_map`` into ``folder`` (under a hostile name) and fill it with hostile items."""
    dst = Path(folder) / HOSTILE_NAME
    shutil.copytree(src_map, dst)
    root = dst / "zarr.json"
    doc = json.loads(root.read_text(encoding="utf-8"))
    prov = doc["attributes"]["provenance"]
    prov.update(software=PAYLOADS[1], software_version=PAYLOADS[3], created=PAYLOADS[2])
    root.write_text(json.dumps(doc), encoding="utf-8")

    ann = Annotations(dst, author=XSS)
    ann.set_label(1, XSS)
    ann.set_decision(0, True)
    ann.add_sign(PAYLOADS[1], keyframe=0, u=10.0, v=12.0)
    ann.add_sign(PAYLOADS[2], x=1.0, y=1.5)
    ann.add_note(PAYLOADS[3], keyframe=1)
    ann.add_note(XSS)
    malformed = [
        ("notes", XSS, {"kind": "note", "id": XSS, "text": "id and folder are HTML",
                        "keyframe": None}),
        ("notes", "note-00aa", {"kind": "note", "id": "note-00aa", "text": "keyframe is HTML",
                                "keyframe": XSS}),
        ("labels", "2", {"kind": "label", "id": "2", "keyframe": XSS, "region": "room"}),
        ("labels", "999", {"kind": "label", "id": "999", "keyframe": 999, "region": "far"}),
        ("decisions", "1", {"kind": "decision", "id": "1", "keyframe": 1, "accepted": XSS}),
        ("signs", "sign-00bb", {"kind": "sign", "id": PAYLOADS[1], "name": "id is HTML",
                                "keyframe": None, "u": None, "v": None, "x": 0.0, "y": 0.0}),
        ("signs", "sign-00cc", {"kind": "sign", "id": "sign-00cc", "name": XSS,
                                "keyframe": PAYLOADS[2], "u": 1.0, "v": 1.0, "x": None,
                                "y": None}),
    ]
    for kind, name, record in malformed:
        write_item(dst, kind, name, record)
    return HostileMap(path=dst, shown=PAYLOADS, n_malformed=len(malformed))
