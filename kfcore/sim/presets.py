"""Built-in scenes (``kfcore/sim/presets/*.yaml``) and scene loading."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from kfcore.sim.scene import Scene, parse_scene, read_scene_file

__all__ = ["PRESET_DIR", "list_presets", "preset_path", "load_scene"]

PRESET_DIR = Path(__file__).resolve().parent / "presets"


def list_presets() -> list[str]:
    """Names of the built-in scenes (``paper-site``, ``kidnap-site``, ``tiny``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def preset_path(name: str) -> Path:
    path = PRESET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown preset {name!r}; presets: {', '.join(list_presets())}")
    return path


def load_scene(source) -> Scene:
    """Load a scene: a preset name, a YAML/JSON file path, or a mapping of plain data.

    Raises
    ------
    SceneError (a ValueError)
        Naming the key path and line of the problem.
    FileNotFoundError
        For a path that does not exist (and is not a preset name).
    """
    if isinstance(source, Scene):
        return source
    if isinstance(source, Mapping):
        return parse_scene(source)
    if isinstance(source, str) and source in list_presets():
        path = preset_path(source)
    elif isinstance(source, (str, Path)):
        path = Path(source)
        if not path.exists() and isinstance(source, str) and "/" not in source and \
                not source.endswith((".yaml", ".yml", ".json")):
            raise ValueError(f"unknown preset {source!r} and no such file; presets: "
                             f"{', '.join(list_presets())}")
    else:
        raise ValueError(f"expected a preset name, a scene file or a mapping, got {source!r}")
    data, lines = read_scene_file(path)
    if isinstance(data, Mapping) and "scene" in data and "simulation" in data:
        # a scene.yaml written by write_run: the scene is under 'scene'
        lines = {k[1:]: v for k, v in lines.items() if k[:1] == ("scene",)}
        data = data["scene"]
    return parse_scene(data, lines=lines, source=str(path))
