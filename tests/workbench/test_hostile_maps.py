"""A hostile shared map, headless: every HTML pane shows map data as text, never as markup.

The map (tests/workbench/hostile_map.py) holds HTML in its folder name, its
provenance, the free text of valid annotations of every kind and the fields
of malformed items. Every ``pn.pane.HTML`` of the workbench is parsed: only
the workbench's own tags, no ``on...`` attribute, and the hostile texts in
the text content, literally. Also: what the served page logs (no W-1005) and
the ``?map=`` of a served page (confined to the served folder).
"""

from __future__ import annotations

from collections import Counter
from html.parser import HTMLParser

from bokeh.core.validation import check_integrity
from bokeh.document import Document
import panel as pn
import pytest

from hostile_map import HOSTILE_NAME, PAYLOADS, XSS, make_hostile_map
from workbench import app as app_module
from workbench.app import build_app, served_page
from workbench.state import OUTSIDE, AnnotationState, MapState
from workbench.views import AnnotationPanel

#: the tags the workbench itself writes
OWN_TAGS = {"div", "span", "b", "i", "table", "tr", "td", "th", "h4", "br", "sub", "code", "ul",
            "li"}


class _Markup(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, list]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, attrs))

    handle_startendtag = handle_starttag

    def handle_data(self, data):
        self.text.append(data)


def shown_text(html: str) -> str:
    """The text a browser shows for ``html``; fails on a foreign tag or an event attribute."""
    parser = _Markup()
    parser.feed(html or "")
    parser.close()
    for tag, attrs in parser.tags:
        assert tag in OWN_TAGS, f"<{tag}> in {html[:300]}"
        for name, _value in attrs:
            assert not name.startswith("on"), f"{name}= in {html[:300]}"
    return "".join(parser.text)


def pane_texts(view) -> dict[str, str]:
    """CSS class of every HTML pane of ``view`` -> the text it shows (markup checked)."""
    out = {}
    for pane in pn.panel(view).select(pn.pane.HTML):
        key = " ".join(pane.css_classes or ()) or f"pane-{id(pane)}"
        out[key] = shown_text(pane.object)
    return out


@pytest.fixture
def hostile(demo, tmp_path):
    """The hostile map, alone in ``tmp_path/served``."""
    (tmp_path / "served").mkdir()
    return make_hostile_map(demo.map_path, tmp_path / "served")


@pytest.fixture
def hostile_workbench(hostile):
    wb = build_app(str(hostile.path), root=str(hostile.path.parent))
    assert wb.maps.path == str(hostile.path), wb.notice
    return wb


def test_every_html_pane_shows_the_hostile_map_as_text(hostile, hostile_workbench):
    wb = hostile_workbench
    # messages that carry map data or what the user typed
    wb.annotation_state.set_label(1, XSS)                       # "keyframe 1 labelled '<img..'"
    wb.annotations._on_change()
    wb.maps_panel.open_path.value = f"missing {PAYLOADS[1]}.zarr"
    wb.maps_panel.open_button.clicks += 1
    wb.session.set_match_param("ratio", PAYLOADS[2])            # refused: its value in the text
    wb.notice = f"cannot open {PAYLOADS[3]}"
    texts = pane_texts(wb)
    table = texts["kf-ann-table"]
    for payload in PAYLOADS:                                    # label, signs, notes
        assert payload in table, (payload, table)
    assert f"{hostile.n_malformed} malformed annotation items skipped" in table
    assert f"annotations/notes/{XSS}" in table                  # a hostile folder, as text
    assert HOSTILE_NAME in texts["kf-header"]
    info = texts["kf-map-info"]
    assert PAYLOADS[1] in info and PAYLOADS[2] in info and PAYLOADS[3] in info   # provenance
    assert XSS in texts["kf-ann-status"]
    assert PAYLOADS[1] in texts["kf-map-message"]
    assert PAYLOADS[2] in texts["kf-pair-message"]
    assert PAYLOADS[3] in texts["kf-app-message"]


def test_the_records_table_escapes_every_cell_even_unvalidated_ones(map_copy):
    """The table escapes what it is given, whatever the state holds (defence in depth)."""
    st = AnnotationState(MapState())
    st.param.update(labels={1: XSS}, decisions={2: True},
                    signs=[{"id": XSS, "name": PAYLOADS[1], "keyframe": XSS, "u": 1.0,
                            "v": 2.0}, {"id": PAYLOADS[3], "name": "n", "x": 1.0, "y": 2.0}],
                    notes=[{"id": XSS, "text": PAYLOADS[2], "keyframe": XSS}],
                    skipped=[(f"annotations/notes/{XSS}", f"id {XSS!r} is not a note id")])
    panel = AnnotationPanel(state=st, refresh_ms=0)
    text = shown_text(panel._records_html())
    for payload in PAYLOADS:
        assert payload in text
    assert "1 malformed annotation item skipped" in text
    assert f"keyframe {XSS}" in text


def test_malformed_items_are_skipped_and_counted(hostile):
    m = MapState()
    assert m.open(hostile.path), m.message
    st = AnnotationState(m)
    assert len(st.skipped) == hostile.n_malformed
    assert {p.split("/")[1] for p, _ in st.skipped} == {"labels", "decisions", "signs", "notes"}
    assert st.labels == {1: XSS} and st.decisions == {0: True}
    assert sorted(s["name"] for s in st.signs) == sorted([PAYLOADS[1], PAYLOADS[2]])
    assert sorted(n["text"] for n in st.notes) == sorted([PAYLOADS[3], XSS])


def test_a_served_session_logs_no_fixed_sizing_warning(hostile_workbench):
    """Bokeh validates each served document once (W-1005 was logged ~38 times a session)."""
    doc = Document()
    doc.add_root(pn.panel(hostile_workbench).get_root(doc))
    issues = check_integrity(list(doc.models))
    codes = Counter(f"W-{w.code} {w.name}" for w in issues.warning)
    assert not any(code.startswith("W-1005") for code in codes), codes


# -- the URL: ?map= is confined to the served folder ---------------------------------------
@pytest.fixture
def url_args(monkeypatch):
    """``set(map=..., demo=...)``: what pn.state.session_args gives the served page."""
    box = {}
    monkeypatch.setattr(type(pn.state), "session_args", property(lambda self: box))

    def set_args(**kw):
        box.clear()
        box.update({k: [v.encode()] for k, v in kw.items()})
    return set_args


@pytest.mark.bad_input
@pytest.mark.parametrize("target", ["/etc/shadow", "/etc/no-such-file", "{outside}/secret.zarr",
                                    "../outside/secret.zarr"])
def test_a_url_map_outside_the_served_folder_shows_the_served_map(hostile, url_args, tmp_path,
                                                                  target):
    outside = tmp_path / "outside"
    (outside / "secret.zarr").mkdir(parents=True)
    target = target.format(outside=outside)
    url_args(map=target)
    wb = served_page(str(hostile.path))              # served folder: the hostile map's folder
    assert wb.banner.visible
    banner = shown_text(wb.banner.object)
    assert banner.startswith(f"cannot open {target}: ")
    assert banner.endswith(f" - showing {HOSTILE_NAME} instead.")
    if ".." not in target:
        assert banner == f"cannot open {target}: {OUTSIDE} - showing {HOSTILE_NAME} instead."
    assert wb.maps.path == str(hostile.path) and wb.maps.root == str(hostile.path.parent)


@pytest.mark.bad_input
def test_a_url_map_outside_without_a_served_map_opens_the_demo(monkeypatch, demo, url_args,
                                                               tmp_path):
    monkeypatch.setattr(app_module, "ensure_demo", lambda preset=None: demo)
    url_args(map="/etc/shadow")
    wb = served_page(None, root=str(tmp_path))
    assert shown_text(wb.banner.object) == (f"cannot open /etc/shadow: {OUTSIDE} - showing the "
                                            "built-in demo instead.")
    assert wb.maps.path == str(demo.map_path) and wb.maps.root == str(tmp_path)


def test_a_url_map_inside_the_served_folder_opens(demo, hostile, url_args):
    url_args(map=HOSTILE_NAME)                       # relative to the served folder
    wb = served_page(str(demo.map_path), root=str(hostile.path.parent))
    assert not wb.banner.visible and wb.maps.path == str(hostile.path)
    wb.maps_panel.save_path.value = "/tmp/elsewhere.zarr"
    wb.maps_panel.save_button.clicks += 1
    assert OUTSIDE in wb.maps_panel.message.object
