"""The built-in demo: a simulated building and its map, built once into a cache.

On first use :func:`ensure_demo` renders the study and localize runs of a
simulator preset (``tiny`` by default, ``paper-site`` on request) with
:func:`kfcore.sim.write_run`, builds the keyframe map of the study run with
:func:`kfcore.build_map` (first keyframe at the run's true start pose, so map
and ground truth share one frame) and saves it with :func:`kfcore.save_map`.
Later calls find it in the cache.

Cache folder: ``$KFMAP_CACHE`` or ``~/.cache/kfmap``; each demo is one folder
``demo-<preset>-<W>x<H>-seed<N>-v<version>/`` with ``study/`` and
``localize/`` (simulator output: ``frames/``, ``frames.csv``,
``groundtruth.tum``, ``scene.yaml``) and ``map.zarr``. The folder is
written under a temporary name and renamed into place when complete, under
a file lock, so an interrupted build leaves nothing half-made and two
processes starting at once build it once.
"""

from __future__ import annotations

from dataclasses import dataclass
import fcntl
import json
import os
from pathlib import Path
import shutil
import time
from typing import Callable

from kfcore import __version__, build_map, open_frames, save_map
from kfcore.sim import simulate, write_run

__all__ = ["DemoData", "cache_root", "demo_folder", "ensure_demo", "PRESETS"]

PRESETS = ("tiny", "paper-site", "kidnap-site")


def cache_root() -> Path:
    """``$KFMAP_CACHE`` or ``~/.cache/kfmap``."""
    env = os.environ.get("KFMAP_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "kfmap"


@dataclass(frozen=True)
class DemoData:
    """Where a built demo lives.

    Attributes
    ----------
    root : Path
        The demo folder.
    study : Path
        Simulator output of the study run (the map's source).
    localize : Path or None
        Simulator output of the localize run (None when the preset has none).
    map_path : Path
        The keyframe map of the study run.
    preset : str
    """

    root: Path
    study: Path
    localize: Path | None
    map_path: Path
    preset: str


def demo_folder(preset: str = "tiny", *, size=(320, 240), seed: int = 0,
                cache: Path | None = None) -> Path:
    """The cache folder of one demo (it may not exist yet)."""
    w, h = (int(v) for v in size)
    base = Path(cache) if cache is not None else cache_root()
    return base / f"demo-{preset}-{w}x{h}-seed{int(seed)}-v{__version__}"


def _load(folder: Path, preset: str) -> DemoData:
    info = json.loads((folder / "demo.json").read_text())
    loc = folder / "localize"
    return DemoData(root=folder, study=folder / "study",
                    localize=loc if loc.is_dir() else None,
                    map_path=folder / "map.zarr", preset=info.get("preset", preset))


def _build(tmp: Path, final: Path, preset: str, size, seed: int, progress, workers: int) -> None:
    def say(stage, done, total):
        if progress is not None:
            progress(stage, done, total)

    study_run = simulate(preset, run="study", size=size, seed=seed)
    say("rendering the study run", 0, len(study_run))
    write_run(study_run, tmp / "study", progress=progress is None)
    try:
        loc_run = simulate(preset, run="localize", size=size, seed=seed)
    except (ValueError, KeyError):
        loc_run = None
    if loc_run is not None:
        say("rendering the localize run", 0, len(loc_run))
        write_run(loc_run, tmp / "localize", progress=progress is None)
    gt = study_run.groundtruth
    origin = (float(gt["x"].iloc[0]), float(gt["y"].iloc[0]), float(gt["heading"].iloc[0]))
    source = open_frames(tmp / "study" / "frames")
    n = len(source)
    # the provenance names the frames where they will be once the folder is in place
    kmap = build_map(source, study_run.camera, origin=origin, workers=workers,
                     source_path=final / "study" / "frames",
                     progress=lambda d, t: say("building the map", d, t or n),
                     tqdm_bar=progress is None,
                     command=f"workbench demo: preset {preset}, size {size}, seed {seed}")
    save_map(kmap, tmp / "map.zarr")
    (tmp / "demo.json").write_text(json.dumps({
        "preset": preset, "size": list(size), "seed": int(seed), "keyframes": len(kmap),
        "frames": n, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}))


def ensure_demo(preset: str = "tiny", *, size=(320, 240), seed: int = 0,
                cache: Path | None = None, rebuild: bool = False, workers: int = 1,
                progress: Callable[[str, int, int], None] | None = None) -> DemoData:
    """The demo of ``preset``, built on first use.

    Parameters
    ----------
    preset : {"tiny", "paper-site", "kidnap-site"}
        Simulator preset (``tiny`` builds in seconds; ``paper-site`` takes
        about a minute).
    size : (int, int)
        Frame size.
    seed : int
        Simulator seed.
    cache : Path, optional
        Cache folder (default :func:`cache_root`).
    rebuild : bool
        Build again even when the cache has it.
    workers : int
        Processes for the map build.
    progress : callable, optional
        ``progress(stage, done, total)``; without it, tqdm bars on stderr.

    Returns
    -------
    DemoData
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown demo preset {preset!r}; choose one of {', '.join(PRESETS)}")
    folder = demo_folder(preset, size=size, seed=seed, cache=cache)
    if not rebuild and (folder / "demo.json").is_file():
        return _load(folder, preset)
    folder.parent.mkdir(parents=True, exist_ok=True)
    lock_path = folder.parent / f".{folder.name}.lock"
    with open(lock_path, "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not rebuild and (folder / "demo.json").is_file():
                return _load(folder, preset)  # another process built it meanwhile
            for stale in folder.parent.glob(f".{folder.name}.tmp-*"):
                shutil.rmtree(stale, ignore_errors=True)  # we hold the lock: nobody uses them
            tmp = folder.parent / f".{folder.name}.tmp-{os.getpid()}"
            tmp.mkdir()
            try:
                _build(tmp, folder, preset, size, seed, progress, workers)
                if folder.exists():
                    old = folder.parent / f".{folder.name}.old-{os.getpid()}"
                    folder.rename(old)
                    shutil.rmtree(old, ignore_errors=True)
                tmp.rename(folder)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return _load(folder, preset)
