"""The zarr 3 map store: one group per keyframe map, saved atomically (the public module).

``from kfcore.io.store import save_map, load_map, ...`` is how the rest of the
project (and ``docs/map-store.md``) names the store; the work is done in

- :mod:`kfcore.io.store_format` -- layout, schema constants, :class:`StoreError`,
  :func:`resolve_store`, :func:`read_root_attributes`, :func:`check_store_tree`;
- :mod:`kfcore.io.store_read` -- :func:`load_map`, :func:`verify_store`,
  :func:`read_store_info` (all three run the same full check);
- :mod:`kfcore.io.store_write` -- :func:`save_map` and the annotation carry-over;
- :mod:`kfcore.io.atomic_swap` -- the crash-safe directory swap under :func:`save_map`.
"""

from __future__ import annotations

from kfcore.io.store_format import (
    SCHEMA_NAME, SCHEMA_VERSION, StoreError, check_store_tree, read_root_attributes, resolve_store,
)
from kfcore.io.store_read import load_map, read_store_info, verify_store
from kfcore.io.store_write import save_map

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "StoreError",
    "save_map",
    "load_map",
    "verify_store",
    "read_store_info",
    "resolve_store",
    "read_root_attributes",
    "check_store_tree",
]
