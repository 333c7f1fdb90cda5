"""One executor for all parallel work: map building, localization and merging submit through it.

:func:`make_executor` gives an :class:`Executor`:

- ``SerialExecutor`` (``workers=1``): everything in this process;
- ``ProcessExecutor`` (``workers=n``): forked worker processes, as the
  hand-made pools did before (a fork starts in milliseconds, a
  ``dask.distributed.LocalCluster`` in about a second: ``bench/bench_executor.py``);
  the ``shared`` object of a :meth:`Executor.map` is inherited by the fork,
  never pickled;
- ``DaskExecutor`` (``scheduler="tcp://host:port"``): a ``dask.distributed``
  client of an existing cluster; the same tasks go to its workers.

Two ways to submit work, the same on every executor:

- :meth:`Executor.map` ``(fn, items, shared=...)``: ``fn(shared, item)`` for
  every item, results yielded in order while the futures complete (the
  caller's progress loop counts them); closing the generator (a ``break``, an
  exception, Ctrl-C) cancels what is still pending, so nothing runs on;
- :meth:`Executor.submit_to` ``(slot, fn, *args)``: one call on worker slot
  ``slot`` (``0 .. n_slots - 1``; the same slot is the same process every
  time), for work that keeps state on its worker (keyframe extraction keeps
  the features of the buffered frames there).

Frames go to distributed workers as files: :func:`frame_reference` names a
frame source a worker can open itself (an image folder), and
:meth:`FrameReference.read` reads one frame there (each worker process opens
the folder once). Workers must see the same path (a shared file system).
"""

from __future__ import annotations

import abc
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass
import itertools
import multiprocessing as mp
import signal
import threading
from typing import Callable, Iterable, Iterator

import numpy as np

from kfcore.camera import Camera
from kfcore.io.frame_source import FolderFrames, FrameSource
from kfcore.io.rectified_frames import RectifiedFrames, raw_frames, rectified_frames
from kfcore.mapping.frames import iter_indexed_frames
from kfcore.mapping.worker_tuning import tune_worker_process

__all__ = ["Executor", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor",
           "as_executor", "check_workers", "FrameReference", "frame_reference", "FrameSelection",
           "select_frames", "frame_indices_of", "CONNECT_TIMEOUT_S"]

#: Seconds to wait for a Dask scheduler before giving up (an unreachable address fails fast).
CONNECT_TIMEOUT_S = 5.0


# ----------------------------------------------------------------------------- frames by file
@dataclass(frozen=True)
class FrameReference:
    """A frame source named so that a worker process can open it and read frames itself.

    Attributes
    ----------
    path : str
        Absolute path of the image folder (the same on every worker).
    gray : bool
    resize : tuple of int or None
        As the source was opened (:func:`kfcore.io.open_frames`).
    camera : Camera or None
        The recorded frames' camera when they are rectified (lens distortion, a
        tilted mount: :class:`kfcore.io.RectifiedFrames`); the worker rectifies
        each frame it reads with it, as the source did. None: frames as read.
    """

    path: str
    gray: bool = True
    resize: tuple | None = None
    camera: Camera | None = None

    def read(self, index: int) -> np.ndarray:
        """Frame ``index``, read (and rectified) in this process (the folder is opened once
        per process)."""
        with _OPEN_LOCK:
            frames = _OPEN_SOURCES.get(self)
            if frames is None:
                frames = FolderFrames(self.path, gray=self.gray, resize=self.resize)
                if self.camera is not None:
                    frames = rectified_frames(frames, self.camera)
                _OPEN_SOURCES[self] = frames
        return frames.read(int(index))


_OPEN_SOURCES: dict[FrameReference, FrameSource] = {}
_OPEN_LOCK = threading.Lock()


class FrameSelection:
    """Some frames of an image folder, by index: iterated as ``(index, image)``, sent as files.

    Made by :func:`select_frames`; a distributed executor's workers read the
    selected frames themselves (:func:`frame_reference`).

    Attributes
    ----------
    source : FolderFrames or RectifiedFrames
        An image folder, or the rectified frames of one.
    indices : list of int
        The selected frame indices, in order.
    """

    def __init__(self, source: FrameSource, indices):
        self.source = source
        self.indices = [int(i) for i in indices]

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self):
        for i in self.indices:
            yield i, self.source.read(i)


def select_frames(source, indices):
    """The frames ``indices`` of ``source``: a :class:`FrameSelection` of an image folder
    (or of a selection), else a list of ``(index, image)`` pairs (read here)."""
    if isinstance(source, FrameSelection):
        source = source.source
    if isinstance(source, FolderFrames) or (isinstance(source, RectifiedFrames)
                                            and isinstance(raw_frames(source), FolderFrames)):
        return FrameSelection(source, indices)
    wanted = {int(i) for i in indices}
    return [(i, img) for i, img in iter_indexed_frames(source) if i in wanted]


def frame_reference(source) -> FrameReference | None:
    """A :class:`FrameReference` of an image-folder source (rectified or not, or a selection of
    one), else None.

    None for frames in memory and for videos: seeking in a video is not
    frame-exact for every codec, and the results must not depend on where a
    worker reads.
    """
    if isinstance(source, FrameSelection):
        source = source.source
    camera = None
    if isinstance(source, RectifiedFrames):
        camera = source.rectifier.camera
        source = raw_frames(source)
    if isinstance(source, FolderFrames):
        return FrameReference(str(source.path.resolve()), source.gray, source.resize, camera)
    return None


def frame_indices_of(source) -> list[int]:
    """The frame indices a referenced source yields (all of a folder, those of a selection)."""
    if isinstance(source, FrameSelection):
        return list(source.indices)
    return list(range(len(source)))


# ----------------------------------------------------------------------------- executors
def _chunks(items: Iterable, size: int) -> Iterator[list]:
    it = iter(items)
    while True:
        chunk = list(itertools.islice(it, size))
        if not chunk:
            return
        yield chunk


def _check_chunksize(chunksize) -> int:
    if isinstance(chunksize, bool) or not isinstance(chunksize, (int, np.integer)) or chunksize < 1:
        raise ValueError(f"chunksize must be a positive integer, got {chunksize!r}")
    return int(chunksize)


class Executor(abc.ABC):
    """Where parallel work runs (see the module docstring); a context manager.

    Attributes
    ----------
    kind : str
        ``"serial"``, ``"processes"`` or ``"dask"``.
    n_workers : int
        Tasks that run at the same time.
    n_slots : int
        Worker slots of :meth:`submit_to`.
    distributed : bool
        Tasks run in other processes that cannot see this one's memory: frames
        must be sent as :class:`FrameReference` (files).
    """

    kind = "executor"
    distributed = False
    n_workers = 1
    n_slots = 1

    @abc.abstractmethod
    def map(self, fn: Callable, items: Iterable, *, shared=None, chunksize: int = 1,
            cancel=None) -> Iterator:
        """``fn(shared, item)`` for every item, yielded in the order of ``items``.

        Parameters
        ----------
        fn : callable
            A module-level function (it is sent to the workers by reference).
        items : iterable
            Read lazily, ``chunksize`` at a time.
        shared : object, optional
            Given to every call; sent once per worker (inherited by a fork).
        chunksize : int
            Items per task.
        cancel : object with ``is_set()``, optional
            Checked before each result is yielded: when set, pending tasks are
            cancelled and the iteration ends.
        """

    @abc.abstractmethod
    def submit_to(self, slot: int, fn: Callable, *args) -> Future:
        """``fn(*args)`` on worker slot ``slot``; a future whose ``result()`` waits for it."""

    def submit_detached(self, slot: int, fn: Callable, *args) -> None:
        """``fn(*args)`` on slot ``slot`` when it gets to it, without waiting (a clean-up).

        On local processes it may not run at all: :meth:`release_slots` stops them.
        """
        self.submit_to(slot, fn, *args)

    def release_slots(self) -> None:
        """Stop what :meth:`submit_to` started (processes of a local executor); idempotent."""

    def close(self) -> None:
        """Stop every worker this executor started (a cluster's workers are left running)."""
        self.release_slots()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _slot(self, slot) -> int:
        if isinstance(slot, bool) or not isinstance(slot, (int, np.integer)) \
                or not 0 <= slot < self.n_slots:
            raise ValueError(f"slot must be an integer in 0..{self.n_slots - 1}, got {slot!r}")
        return int(slot)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_workers={self.n_workers})"


class SerialExecutor(Executor):
    """Everything in this process, one call after the other."""

    kind = "serial"

    def map(self, fn, items, *, shared=None, chunksize=1, cancel=None):
        _check_chunksize(chunksize)
        for item in items:
            if cancel is not None and cancel.is_set():
                return
            yield fn(shared, item)

    def submit_to(self, slot, fn, *args):
        self._slot(slot)
        future: Future = Future()
        try:
            future.set_result(fn(*args))
        except Exception as exc:  # raised by result(), as from a worker
            future.set_exception(exc)
        return future


# what a forked map worker reads (set in the parent just before the fork)
_FORK_SHARED = None


def _child_init():  # pragma: no cover - child process
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C and stops us
    tune_worker_process()


def _fork_chunk(args):  # pragma: no cover - child process
    fn, chunk = args
    return [fn(_FORK_SHARED, item) for item in chunk]


def _fork_call(fn, args):  # pragma: no cover - child process
    return fn(*args)


class _AsyncFuture(Future):
    """A ``concurrent.futures.Future`` view of a ``multiprocessing`` AsyncResult."""

    def __init__(self, async_result):
        super().__init__()
        self._async = async_result

    def result(self, timeout=None):
        return self._async.get(timeout)

    def done(self):
        return self._async.ready()


class ProcessExecutor(Executor):
    """Forked worker processes on this machine (``workers`` of them).

    Each :meth:`map` forks a pool that inherits ``shared``; :meth:`submit_to`
    slots are one long-lived forked process each (tasks of a slot run in
    submission order), started on first use.
    """

    kind = "processes"

    def __init__(self, workers: int):
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.n_workers = self.n_slots = int(workers)
        self._slot_pools: list | None = None

    def map(self, fn, items, *, shared=None, chunksize=1, cancel=None):
        global _FORK_SHARED
        chunksize = _check_chunksize(chunksize)
        _FORK_SHARED = shared
        try:
            pool = mp.get_context("fork").Pool(self.n_workers, initializer=_child_init)
        finally:
            _FORK_SHARED = None
        try:
            tasks = ((fn, chunk) for chunk in _chunks(items, chunksize))
            for results in pool.imap(_fork_chunk, tasks):
                for res in results:
                    if cancel is not None and cancel.is_set():
                        return
                    yield res
        finally:
            pool.terminate()
            pool.join()

    def submit_to(self, slot, fn, *args):
        slot = self._slot(slot)
        if self._slot_pools is None:
            ctx = mp.get_context("fork")
            self._slot_pools = [ctx.Pool(1, initializer=_child_init) for _ in range(self.n_slots)]
        return _AsyncFuture(self._slot_pools[slot].apply_async(_fork_call, (fn, args)))

    def release_slots(self):
        pools, self._slot_pools = self._slot_pools, None
        for pool in pools or ():
            pool.terminate()
            pool.join()


def _realign(obj, seen: set):
    """``obj`` with every numpy array in it replaced in place by a fresh copy (returned).

    Arrays a worker unpickles from the network sit in receive buffers at any
    memory alignment, and numpy's SIMD reductions can then round the last bit
    differently from the same arrays computed here; fresh copies make the
    workers' sums those of a local run. Walks lists, tuples, dicts and the
    attributes of plain objects and dataclasses (frozen ones too); extension
    objects (OpenCV, faiss) are left alone.
    """
    if isinstance(obj, np.ndarray):
        return np.array(obj, copy=True) if obj.dtype != object else \
            np.array([_realign(v, seen) for v in obj.ravel()], dtype=object).reshape(obj.shape)
    if isinstance(obj, (str, bytes, int, float, complex, bool, type(None))) or id(obj) in seen:
        return obj
    seen.add(id(obj))
    if isinstance(obj, list):
        obj[:] = [_realign(v, seen) for v in obj]
        return obj
    if isinstance(obj, tuple):
        items = [_realign(v, seen) for v in obj]
        return type(obj)(*items) if hasattr(obj, "_fields") else tuple(items)
    if isinstance(obj, dict):
        for key in list(obj):
            obj[key] = _realign(obj[key], seen)
        return obj
    module = type(obj).__module__ or ""
    if hasattr(obj, "__dict__") and not module.startswith(("cv2", "faiss", "builtins")):
        for name, value in list(vars(obj).items()):
            new = _realign(value, seen)
            if new is not value:
                object.__setattr__(obj, name, new)
    return obj


# the realigned shared objects of the last maps on this worker, by scatter key
_REALIGNED: dict[str, object] = {}
_REALIGN_LOCK = threading.Lock()
_REALIGNED_KEPT = 4


def _dask_chunk(fn, key, shared, chunk):  # pragma: no cover - runs on a dask worker
    tune_worker_process()
    if key is not None:
        with _REALIGN_LOCK:
            if key not in _REALIGNED:
                while len(_REALIGNED) >= _REALIGNED_KEPT:
                    del _REALIGNED[next(iter(_REALIGNED))]
                _REALIGNED[key] = _realign(shared, set())
            shared = _REALIGNED[key]
    return [fn(shared, item) for item in chunk]


def _dask_call(fn, *args):  # pragma: no cover - runs on a dask worker
    tune_worker_process()
    return fn(*args)


class DaskExecutor(Executor):
    """The workers of an existing ``dask.distributed`` cluster.

    Parameters
    ----------
    scheduler : str
        The scheduler's address (``tcp://host:8786``), or a ``distributed.Client``.
    timeout : float
        Seconds to wait for the scheduler (:data:`CONNECT_TIMEOUT_S`).

    Raises
    ------
    ValueError
        The scheduler cannot be reached, or has no workers (one line).
    """

    kind = "dask"
    distributed = True

    def __init__(self, scheduler, *, timeout: float = CONNECT_TIMEOUT_S):
        self.client = None
        self._own_client = False
        # Ctrl-C waits until the import and the connection are done (at most ``timeout``):
        # interrupted half-way they can leave threads that hang the interpreter's exit
        masked = threading.current_thread() is threading.main_thread()
        before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if masked else None
        try:
            try:
                self._connect(scheduler, timeout)
            finally:
                if masked:
                    signal.pthread_sigmask(signal.SIG_SETMASK, before)   # a Ctrl-C is raised here
        except BaseException:
            self.close()
            raise

    def _connect(self, scheduler, timeout):
        import distributed  # lazy: a heavy import, needed only with a scheduler

        self._own_client = not isinstance(scheduler, distributed.Client)
        if self._own_client:
            try:
                self.client = distributed.Client(scheduler, timeout=timeout,
                                                 set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                why = " ".join(str(exc).split()) or type(exc).__name__
                raise ValueError(f"cannot reach the Dask scheduler at {scheduler} "
                                 f"({why})") from None
        else:
            self.client = scheduler
        self.address = self.client.scheduler.address
        workers = self.client.scheduler_info(n_workers=-1)["workers"]
        if not workers:
            raise ValueError(f"the Dask scheduler at {self.address} has no workers")
        self.worker_addresses = sorted(workers)
        self.n_slots = len(self.worker_addresses)
        self.n_workers = int(sum(w.get("nthreads", 1) for w in workers.values()))

    def map(self, fn, items, *, shared=None, chunksize=1, cancel=None):
        chunksize = _check_chunksize(chunksize)
        client = self.client
        # a list of one: a tuple or a dict would be scattered element by element
        shared_future = None if shared is None else client.scatter([shared], broadcast=True,
                                                                   hash=False)[0]
        key = None if shared_future is None else shared_future.key
        chunks = _chunks(items, chunksize)
        in_flight: deque = deque()
        limit = max(2, 3 * self.n_workers)

        def submit_next() -> bool:
            chunk = next(chunks, None)
            if chunk is None:
                return False
            in_flight.append(client.submit(_dask_chunk, fn, key, shared_future, chunk,
                                           pure=False))
            return True

        try:
            while len(in_flight) < limit and submit_next():
                pass
            while in_flight:
                results = in_flight[0].result()
                in_flight.popleft()
                submit_next()
                for res in results:
                    if cancel is not None and cancel.is_set():
                        return
                    yield res
        finally:
            pending = list(in_flight) + ([shared_future] if shared_future is not None else [])
            if pending and client.status == "running":
                client.cancel(pending, force=True)

    def submit_to(self, slot, fn, *args):
        slot = self._slot(slot)
        return self.client.submit(_dask_call, fn, *args, pure=False,
                                  workers=[self.worker_addresses[slot]],
                                  allow_other_workers=False)

    def submit_detached(self, slot, fn, *args):
        import distributed  # lazy: imported by __init__ already; the name is needed here

        distributed.fire_and_forget(self.submit_to(slot, fn, *args))

    def close(self):
        if self._own_client and self.client is not None \
                and self.client.status not in ("closed", "closing"):
            self.client.close()

    def __repr__(self) -> str:
        return f"DaskExecutor({self.address!r}, {self.n_slots} workers, {self.n_workers} threads)"


def make_executor(workers: int = 1, scheduler=None, *,
                  timeout: float = CONNECT_TIMEOUT_S) -> Executor:
    """The executor of a run: serial, forked processes, or a Dask cluster.

    Parameters
    ----------
    workers : int
        Local processes (1: this process). Ignored with ``scheduler``: the
        cluster's workers run the tasks.
    scheduler : str or distributed.Client, optional
        Address of a running Dask scheduler (``tcp://127.0.0.1:8786``).
    timeout : float
        Seconds to wait for the scheduler.

    Returns
    -------
    Executor
        Close it (or use it as a context manager) when done.
    """
    if scheduler is not None:
        return DaskExecutor(scheduler, timeout=timeout)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    return SerialExecutor() if workers == 1 else ProcessExecutor(int(workers))


class _Borrowed:
    """An executor given by the caller: used, not closed."""

    def __init__(self, executor):
        self.executor = executor

    def __enter__(self):
        return self.executor

    def __exit__(self, *exc):
        return None


def as_executor(workers):
    """A context manager giving the executor of a ``workers`` argument (an int or an Executor).

    An int makes a local executor, closed at the end of the block; an
    :class:`Executor` is used as it is and left open (its owner closes it).
    """
    if isinstance(workers, Executor):
        return _Borrowed(workers)
    return make_executor(workers)


def check_workers(workers) -> None:
    """ValueError unless ``workers`` is a positive integer or an :class:`Executor`."""
    if isinstance(workers, Executor):
        return
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer or an Executor, got {workers!r}")

