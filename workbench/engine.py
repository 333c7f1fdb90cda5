"""The kfcore calls the workbench makes, gathered in one place.

Every state class goes through these small functions, so the rest of the
workbench does not care where in kfcore a stage lives, and a missing stage
gives one clear message instead of an ImportError deep in a callback.
"""

from __future__ import annotations

import importlib

__all__ = ["EngineMissing", "match", "compute_features", "default_params", "params_fields",
           "replace_params", "build_map", "save_map", "load_map",
           "make_mosaic", "Annotations"]


class EngineMissing(RuntimeError):
    """A kfcore stage the workbench needs is not importable."""


def _get(module: str, name: str):
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise EngineMissing(f"{module} is not available ({exc})") from None
    obj = getattr(mod, name, None)
    if obj is None:
        raise EngineMissing(f"{module}.{name} is not available")
    return obj


# -- matching (kfcore.match, kfcore.matching.features, kfcore.matching.params) -------------------
def match(frame_a, frame_b, camera, params=None, *, features_a=None, features_b=None):
    """:func:`kfcore.match` (one pair, every intermediate kept)."""
    fn = _get("kfcore.matching.match", "match")
    return fn(frame_a, frame_b, camera, params, features_a=features_a, features_b=features_b)


def compute_features(frame, params):
    return _get("kfcore.matching.features", "compute_features")(frame, params)


def params_class():
    return _get("kfcore.matching.params", "MatchParams")


def default_params():
    """Default :class:`kfcore.MatchParams`."""
    return params_class()()


def params_fields(params) -> dict:
    """Name -> value of a MatchParams (a dataclass)."""
    import dataclasses

    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}


def replace_params(params, **changes):
    """A new MatchParams with ``changes``; its own validation raises ValueError."""
    import dataclasses

    try:
        return dataclasses.replace(params, **changes)
    except TypeError as exc:  # unknown field name
        raise ValueError(str(exc)) from None


# -- keyframes, map, localization (kfcore.mapping.keyframes, global_map, localize) ----
def build_map(source, camera, params=None, **kwargs):
    return _get("kfcore.mapping.global_map", "build_map")(source, camera, params, **kwargs)


def save_map(kmap, path, **kwargs):
    return _get("kfcore.io.store", "save_map")(kmap, path, **kwargs)


def load_map(path):
    return _get("kfcore.io.store", "load_map")(path)


def make_mosaic(kmap, **kwargs):
    return _get("kfcore.mapping.global_map", "make_mosaic")(kmap, **kwargs)


def Annotations(store_path, *, author=None):  # noqa: N802 - mirrors the kfcore class name
    return _get("kfcore.io.annotations", "Annotations")(store_path, author=author)
