"""The ``[terrain]`` table of a scenario or terrain file → a surface (docs/terrain.md, "In a file").

Every kind's keys are its constructor's arguments; an unknown kind or key, a missing or ill-typed
value, a value out of range or a bad heightmap file is a :class:`~robotnik_pin.exceptions.TerrainError`
naming the key and the file.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from robotnik_pin.exceptions import TerrainError
from robotnik_pin.terrain.planes import PlaneTerrain
from robotnik_pin.terrain.surfaces import CosineBump, Heightmap, Ramp, Step, Surface, Waves
from robotnik_pin.util.io import read_toml

__all__ = ["KINDS", "load_terrain", "terrain_from_table"]

_INF = math.inf

#: Per kind: its required keys, its optional keys with their defaults, and its constructor.
KINDS: dict[str, tuple[tuple[str, ...], dict[str, float | None], Callable[..., Surface]]] = {
    "plane": ((), {"slope": 0.0, "cross_slope": 0.0, "height": 0.0}, PlaneTerrain.sloping),
    "bump": (("height", "length"), {"x_start": 0.0, "y_min": -_INF, "y_max": _INF, "edge": 0.1},
             CosineBump),
    "waves": (("amplitude_x", "wavelength_x"),
              {"amplitude_y": 0.0, "wavelength_y": _INF, "phase_x": 0.0, "phase_y": 0.0}, Waves),
    "ramp": (("height", "x_start", "length", "blend"), {}, Ramp),
    "step": (("height", "x_start", "width"), {}, Step),
    "heightmap": (("file", "x_min", "x_max", "y_min", "y_max"), {"z_min": None, "z_max": None},
                  Heightmap),
}


def terrain_from_table(table: Any, base: Path | None = None, source: Any = None) -> Surface:
    """The surface of a ``[terrain]`` table.

    Args:
        table: The table's contents (a mapping with ``kind`` and the kind's keys).
        base: Folder a heightmap's ``file`` is relative to (the TOML file's).
        source: The TOML file, named in the errors.

    Raises:
        TerrainError: An unknown kind or key, a missing or ill-typed value, a bad heightmap.
    """
    if not isinstance(table, Mapping):
        raise TerrainError(f"must be a table, got {type(table).__name__}", key="terrain",
                           source=source)
    kind = table.get("kind")
    if kind not in KINDS:
        raise TerrainError(f"must be one of {', '.join(KINDS)}, got {kind!r}", key="kind",
                           source=source)
    required, optional, build = KINDS[kind]
    unknown = sorted(set(table) - {"kind", *required, *optional})
    if unknown:
        raise TerrainError(f"unknown key(s) for kind {kind!r}: {', '.join(unknown)} (known: "
                           f"{', '.join((*required, *optional))})", key=unknown[0], source=source)
    missing = [k for k in required if k not in table]
    if missing:
        raise TerrainError(f"kind {kind!r} needs {', '.join(missing)}", key=missing[0],
                           source=source)
    args = {k: table.get(k, default) for k, default in {**dict.fromkeys(required),
                                                        **optional}.items()}
    try:
        if kind == "heightmap":
            return _heightmap(args, base, source)
        return build(**args)
    except TerrainError as exc:
        if exc.source is None:  # the constructors know the key, the file is ours
            raise TerrainError(exc.detail, key=exc.key, source=source) from None
        raise


def _heightmap(args: dict[str, Any], base: Path | None, source: Any) -> Heightmap:
    file = args.pop("file")
    if not isinstance(file, str) or not file:
        raise TerrainError(f"must be a file name, got {file!r}", key="file", source=source)
    path = Path(file) if base is None else base / file
    suffix = path.suffix.lower()
    z_min, z_max = args.pop("z_min"), args.pop("z_max")
    if suffix == ".npy":
        if z_min is not None or z_max is not None:
            key = "z_min" if z_min is not None else "z_max"
            raise TerrainError("is for PNG heightmaps only (an NPY array holds heights in m)",
                               key=key, source=source)
        return Heightmap.from_npy(path, **args)
    if suffix == ".png":
        for key, value in (("z_min", z_min), ("z_max", z_max)):
            if value is None:
                raise TerrainError("a PNG heightmap needs z_min and z_max (m)", key=key,
                                   source=source)
        return Heightmap.from_png(path, z_min=z_min, z_max=z_max, **args)
    raise TerrainError(f"must end in .npy or .png, got {file!r}", key="file", source=source)


def load_terrain(path: str | Path) -> Surface:
    """The surface of a TOML file that holds a ``[terrain]`` table (``drive --terrain``).

    Raises:
        TerrainError: No such file, no ``[terrain]`` table, or a bad table (see
            :func:`terrain_from_table`).
    """
    path = Path(path)
    data = read_toml(path, lambda m: TerrainError(m, source=path))
    extra = sorted(set(data) - {"terrain"})
    if "terrain" not in data or extra:
        raise TerrainError("must hold just a [terrain] table" + (
            f" (also: {', '.join(extra)})" if extra else ""), source=path)
    return terrain_from_table(data["terrain"], path.parent, path)
