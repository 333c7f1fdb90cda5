"""The matching parameters in the page: ``pn.Param`` over a :class:`MatchParamsMirror`.

One widget per field of :class:`kfcore.MatchParams`, chosen from the
mirror's parameter type (a selector is a drop-down, a number an input box
with the range MatchParams' validation allows, ``block_shape`` a literal
``(rows, columns)``, an optional number an input box left empty for None),
labelled from the field name, with the field's documentation as its tooltip
and a ``kf-param-<field>`` CSS class for the browser tests.
"""

from __future__ import annotations

import panel as pn
import param

from workbench.state.match_params_mirror import FIELD_NAMES, MatchParamsMirror

__all__ = ["match_params_editor", "editor_widgets", "widget_specs", "css_class"]

#: widget of each kind of mirror parameter (the most derived kind first wins)
_WIDGETS = {
    param.Selector: {"widget_type": pn.widgets.Select},
    param.Boolean: {"widget_type": pn.widgets.Checkbox},
    param.Integer: {"widget_type": pn.widgets.IntInput},
    param.Number: {"widget_type": pn.widgets.FloatInput},
    param.Tuple: {"widget_type": pn.widgets.LiteralInput, "type": tuple},
    param.String: {"widget_type": pn.widgets.TextInput},
}
WIDGET_WIDTH = 250


def css_class(field: str) -> str:
    """``block_shape`` -> ``kf-param-block-shape``."""
    return f"kf-param-{field.replace('_', '-')}"


def widget_specs(mirror: MatchParamsMirror) -> dict[str, dict]:
    """``pn.Param``'s ``widgets`` argument: field -> widget type and options."""
    specs = {}
    for name in FIELD_NAMES:
        kind = next((k for k in type(mirror.param[name]).__mro__ if k in _WIDGETS), None)
        spec = dict(_WIDGETS[kind]) if kind is not None else {}
        specs[name] = {**spec, "css_classes": [css_class(name)], "width": WIDGET_WIDTH}
    return specs


def match_params_editor(mirror: MatchParamsMirror, **kwargs) -> pn.Param:
    """The widgets of every field of ``mirror``, in MatchParams' order.

    Parameters
    ----------
    mirror : MatchParamsMirror
        What the widgets edit (it validates every change).
    **kwargs
        More ``pn.Param`` options (layout sizes).
    """
    return pn.Param(mirror, parameters=list(FIELD_NAMES), widgets=widget_specs(mirror),
                    show_name=False, sort=False, **kwargs)


def editor_widgets(editor: pn.Param) -> dict[str, pn.widgets.Widget]:
    """Field name -> its widget in ``editor`` (found by its CSS class)."""
    by_class = {css_class(name): name for name in FIELD_NAMES}
    found = {}
    for widget in editor.layout.select(pn.widgets.Widget):
        for css in widget.css_classes or ():
            if css in by_class:
                found[by_class[css]] = widget
    return {name: found[name] for name in FIELD_NAMES if name in found}
