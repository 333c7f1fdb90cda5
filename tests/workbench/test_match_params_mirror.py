"""MatchParamsMirror, headless: MatchParams' fields as parameters, validated by MatchParams."""

from __future__ import annotations

import dataclasses

import param
import pytest

from kfcore import MatchParams
from workbench.state import MatchParamsFields, MatchParamsMirror
from workbench.state.match_params_mirror import field_docs, validation_bounds


def test_the_mirror_has_exactly_the_fields_of_matchparams_with_their_defaults():
    fields = dataclasses.fields(MatchParams)
    assert [n for n in MatchParamsFields.param if n != "name"] == [f.name for f in fields]
    mirror = MatchParamsMirror()
    for f in fields:
        assert mirror.param[f.name].default == f.default, f.name
        assert getattr(mirror, f.name) == f.default, f.name
    assert mirror.match_params == MatchParams()
    assert set(mirror.param) - set(MatchParamsFields.param) == {"match_params", "message"}


def test_types_choices_bounds_and_docs_come_from_matchparams():
    p = MatchParamsMirror.param
    assert isinstance(p.feature_type, param.Selector) and p.feature_type.objects == ["orb", "sift"]
    assert p.matcher.objects == ["ratio", "cross_check"]
    assert p.sad_method.objects == ["fast", "full"]
    assert type(p.n_features) is param.Integer and p.n_features.softbounds == (1, None)
    assert p.fast_threshold.softbounds == (1, 254)
    assert type(p.ratio) is param.Number and p.ratio.softbounds == (0.0, 1.0)
    assert p.mismatch_dh_deg.softbounds == (0.0, 90.0)
    assert isinstance(p.block_shape, param.NumericTuple) and p.block_shape.length == 2
    assert p.search_radius.allow_None and p.search_radius.softbounds == (0, None)
    assert p.working_width.allow_None and p.working_width.softbounds == (16, None)
    assert not p.n_features.allow_None
    assert validation_bounds("ratio") == ((0.0, 1.0), True)      # ratio > 0
    docs = field_docs()
    assert set(docs) == {f.name for f in dataclasses.fields(MatchParams)}
    assert "exhaustive" in p.search_radius.doc and "None" in p.search_radius.doc
    assert docs["mismatch_dx_px"] == docs["mismatch_dy_px"] == docs["mismatch_dh_deg"]
    assert "``" not in p.search_radius.doc
    assert p.ceiling_tolerance_px.label == "ceiling tolerance (px)"


def test_search_radius_zero_is_a_radius_of_zero_and_none_is_exhaustive():
    mirror = MatchParamsMirror()
    mirror.search_radius = 0
    assert mirror.match_params == MatchParams(search_radius=0)
    assert mirror.match_params.search_radius == 0 and mirror.message == ""
    mirror.search_radius = None
    assert mirror.match_params == MatchParams(search_radius=None)


@pytest.mark.parametrize("name, bad", [("ratio", 0.0), ("ratio", 1.5), ("n_features", 0),
                                       ("block_shape", (1, 1)), ("fast_threshold", 300)])
def test_an_invalid_value_keeps_the_params_and_says_why(name, bad):
    start = MatchParams(n_features=300)
    mirror = MatchParamsMirror(start)
    mirror.param.update(**{name: bad})
    assert mirror.match_params is start
    assert getattr(mirror, name) == getattr(start, name)        # the field is put back
    assert name in mirror.message and "MatchParams" in mirror.message
    mirror.ratio = 0.5                                          # a good value clears it
    assert mirror.message == "" and mirror.match_params == dataclasses.replace(start, ratio=0.5)


def test_show_follows_parameters_changed_elsewhere_without_validating_again():
    mirror = MatchParamsMirror()
    seen = []
    mirror.param.watch(lambda e: seen.append(e.new), ["match_params"])
    new = MatchParams(block_shape=(8, 8), search_radius=None)
    mirror.show(new)
    assert mirror.block_shape == (8, 8) and mirror.search_radius is None
    assert mirror.match_params is new and seen == [new]
    mirror.show(MatchParams(block_shape=(8, 8), search_radius=None))   # equal: nothing re-runs
    assert seen == [new]


def test_several_fields_at_once_are_one_replace():
    mirror = MatchParamsMirror()
    seen = []
    mirror.param.watch(lambda e: seen.append(e.new), ["match_params"])
    mirror.param.update(feature_type="sift", n_features=200)
    assert seen == [MatchParams(feature_type="sift", n_features=200)]


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(MatchParams)
                                  if f.type in ("int", "float", "int | None", "float | None")])
def test_declared_bounds_are_the_bounds_validation_enforces(name):
    """The widget's range (from the field's declared rule) is where MatchParams starts refusing."""
    (low, high), low_open = validation_bounds(name)
    integer = "int" in dataclasses.fields(MatchParams)[[f.name for f in
                                                         dataclasses.fields(MatchParams)].index(name)].type
    step = 1 if integer else 1e-6
    if low is not None:
        if low_open:
            with pytest.raises(ValueError, match=name):
                MatchParams(**{name: low})
            MatchParams(**{name: low + step})
        else:
            MatchParams(**{name: low})
            with pytest.raises(ValueError, match=name):
                MatchParams(**{name: low - step})
    if high is not None:
        MatchParams(**{name: high})
        with pytest.raises(ValueError, match=name):
            MatchParams(**{name: high + step})
