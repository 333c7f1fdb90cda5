"""The scorers of keyframe extraction: ``S`` of a window's frames against the keyframe.

``_SerialScorer`` keeps the features of the buffered frames and scores pairs
in this process; ``_PoolScorer`` offers the same interface over forked worker
processes (frame ``i`` belongs to worker ``i % n``), with results identical to
the serial run. :func:`kfcore.mapping.keyframes.iter_windows` drives them.

Package-internal: nothing here is public API (hence the empty ``__all__``).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import signal

import cv2
import numpy as np

from kfcore.mapping.pair_score import score_pair
from kfcore.matching.features import compute_features

__all__: list[str] = []


class _SerialScorer:
    """Features cache + pair scoring in this process."""

    def __init__(self, camera, params):
        self.camera, self.params = camera, params
        self.cache: dict[int, tuple[np.ndarray, object]] = {}
        self.kf = None

    def add_frame(self, idx, image):
        self.cache[idx] = (image, compute_features(image, self.params))

    def set_keyframe(self, idx):
        self.kf = self.cache[idx]
        for j in [j for j in self.cache if j <= idx]:
            del self.cache[j]

    def n_features(self, idx) -> int:
        return len(self.cache[idx][1])

    def score(self, indices):
        kimg, kfeat = self.kf
        return [score_pair(kimg, kfeat, *self.cache[j], self.camera, self.params, frame_index=j)
                for j in indices]

    def close(self):
        self.cache.clear()


def _fresh_copy(obj):
    """A copy of a (frozen) dataclass whose numpy arrays are freshly allocated.

    Arrays unpickled from a pipe may sit at another memory alignment than
    freshly computed ones, and numpy's SIMD reductions can then round the last
    bit differently; fresh copies make the workers' sums those of the serial run.
    """
    if not dataclasses.is_dataclass(obj):
        return obj
    changes = {f.name: np.array(getattr(obj, f.name), copy=True)
               for f in dataclasses.fields(obj) if isinstance(getattr(obj, f.name), np.ndarray)}
    return dataclasses.replace(obj, **changes)


def _worker_main(conn, camera, params):  # pragma: no cover - runs in a child process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    scorer = _SerialScorer(camera, params)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        op = msg[0]
        try:
            if op == "frame":
                scorer.add_frame(msg[1], msg[2])
            elif op == "keyframe":
                idx, payload = msg[1], msg[2]
                if payload is not None:
                    scorer.cache[idx] = (payload[0], _fresh_copy(payload[1]))
                scorer.set_keyframe(idx)
            elif op == "get":
                conn.send(("ok", scorer.cache[msg[1]]))
            elif op == "nfeat":
                conn.send(("ok", scorer.n_features(msg[1])))
            elif op == "score":
                conn.send(("ok", scorer.score(msg[1])))
            elif op == "stop":
                return
        except Exception as exc:  # report to the parent, which raises it
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class _PoolScorer:
    """The same interface as :class:`_SerialScorer`, over forked worker processes.

    Frame ``i`` belongs to worker ``i % n``: it is sent there once, and that
    worker computes and keeps its features. A keyframe's image and features
    are fetched from its owner and sent once to the other workers.
    """

    def __init__(self, camera, params, workers: int):
        ctx = mp.get_context("fork")
        self.n = workers
        self.conns, self.procs = [], []
        for _ in range(workers):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(child, camera, params), daemon=True)
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)

    def _owner(self, idx):
        return idx % self.n

    def _recv(self, w):
        status, payload = self.conns[w].recv()
        if status == "error":
            raise RuntimeError(f"keyframe worker {w} failed: {payload}")
        return payload

    def add_frame(self, idx, image):
        self.conns[self._owner(idx)].send(("frame", idx, image))

    def set_keyframe(self, idx):
        owner = self._owner(idx)
        self.conns[owner].send(("get", idx))
        payload = self._recv(owner)
        for w, conn in enumerate(self.conns):
            conn.send(("keyframe", idx, None if w == owner else payload))

    def n_features(self, idx) -> int:
        owner = self._owner(idx)
        self.conns[owner].send(("nfeat", idx))
        return self._recv(owner)

    def score(self, indices):
        parts = {}
        for w in range(self.n):
            mine = [j for j in indices if self._owner(j) == w]
            if mine:
                self.conns[w].send(("score", mine))
                parts[w] = mine
        results = {}
        for w in parts:
            for s in self._recv(w):
                results[s.frame_index] = s
        return [results[j] for j in indices]

    def close(self):
        for conn in self.conns:
            try:
                conn.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=2.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=2.0)
        for conn in self.conns:
            conn.close()
