"""Settings of a process that runs the executor's tasks: one OpenCV thread, and glibc's malloc unfrozen.

A Dask nanny starts its worker with ``MALLOC_TRIM_THRESHOLD_=65536``
(``distributed.nanny.pre-spawn-environ``, so that workers give memory back).
Setting any malloc threshold also switches off glibc's *dynamic* mmap
threshold, which stays at 128 KiB: every numpy temporary larger than that
(the subblock SAD of one frame allocates hundreds) is then ``mmap``-ed,
page-faulted and ``munmap``-ed afresh. The localizer ran 1.85x slower for that
alone (70 vs 130 ms per frame on paper-site, the same process with and without
the variable). :func:`tune_worker_process` then raises the mmap threshold to
:data:`MMAP_THRESHOLD_BYTES` and the trim threshold to
:data:`TRIM_THRESHOLD_BYTES` (what glibc's dynamic threshold settles at for
these sizes), once per process; a process without a frozen threshold, or
without glibc, is left as it is.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading

import cv2

__all__ = ["tune_worker_process", "malloc_tuned", "MMAP_THRESHOLD_BYTES", "TRIM_THRESHOLD_BYTES",
           "FREEZING_VARIABLES"]

#: Allocations above this go to ``mmap`` (glibc's default starts at 128 KiB and grows).
MMAP_THRESHOLD_BYTES = 4 * 1024 * 1024
#: Free memory at the top of the heap above this is given back to the system.
TRIM_THRESHOLD_BYTES = 8 * 1024 * 1024
#: Environment variables that freeze glibc's dynamic mmap threshold when set.
FREEZING_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                      "MALLOC_MMAP_MAX_")

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3   # mallopt parameters (malloc.h)
_LOCK = threading.Lock()
_STATE = {"done": False, "tuned": False}


def _mallopt():
    """glibc's ``mallopt``, or None (another C library)."""
    name = ctypes.util.find_library("c")
    if not name:
        return None
    try:
        return ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):
        return None


def tune_worker_process() -> None:
    """One OpenCV thread (the executor's workers are the parallelism); malloc unfrozen, once."""
    cv2.setNumThreads(1)
    if _STATE["done"]:
        return
    with _LOCK:
        if _STATE["done"]:
            return
        if any(v in os.environ for v in FREEZING_VARIABLES):
            mallopt = _mallopt()
            if mallopt is not None:
                ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                ok = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1 and ok
                _STATE["tuned"] = ok
        _STATE["done"] = True


def malloc_tuned() -> bool:
    """Whether :func:`tune_worker_process` changed this process's malloc thresholds."""
    return bool(_STATE["tuned"])
