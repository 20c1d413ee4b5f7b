"""The folders are the layers (DESIGN §8, docs/architecture.md): data flows one way along
exceptions → util → terrain → robot → motion → core → paper → views → cli, and no module imports
(at module level or inside a function) from a layer to its right."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "robotnik_pin"
LAYERS = ("exceptions", "util", "terrain", "robot", "motion", "core", "paper", "views", "cli")


def _layer(module: str) -> int | None:
    """Rank of ``robotnik_pin.<first>…`` in LAYERS (None for the package itself)."""
    parts = module.split(".")
    if parts[0] != "robotnik_pin" or len(parts) == 1:
        return None
    return LAYERS.index(parts[1])


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py")
                  if p.name != "__init__.py" or p.parent != PACKAGE)


def test_every_module_sits_in_a_layer():
    for path in _modules():
        rel = path.relative_to(PACKAGE).with_suffix("")
        assert rel.parts[0] in LAYERS, f"{rel} is outside the layers {LAYERS}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_flow_one_way(path: Path):
    rel = path.relative_to(PACKAGE).with_suffix("")
    own = LAYERS.index(rel.parts[0])
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{rel}: relative import (use absolute imports)"
            names = [node.module or ""]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            layer = _layer(name)
            assert layer is None or layer <= own, (
                f"{rel} (layer {LAYERS[own]}) imports {name} (layer {LAYERS[layer]}), to its right")
