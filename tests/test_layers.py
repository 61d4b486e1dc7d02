"""The layers import downwards only (docs/architecture.md): every module of a layer is
read (ast, nothing imported) and each tbsjax subpackage it imports must be one the
layer may use. A cycle or a shortcut upwards (the model importing the solver, the solver
importing sweeps) fails here before it becomes a tangle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the base every layer may use (``__version__``: the store records which code wrote it)
BASE = {"_errors", "_config", "_compat", "__version__"}
#: layer -> the layers it may import (docs/architecture.md's table)
ALLOWED = {
    "model": set(),
    "solve": {"model"},
    "periodic": {"model", "solve"},
    "io": {"model", "solve"},
    "sweeps": {"model", "solve", "periodic", "io"},
    "cli": {"model", "solve", "io", "sweeps", "studies"},
}


def _imported_layers(path: Path, layer: str) -> set[str]:
    """The tbsjax subpackages (or base modules) a module imports."""
    rel = path.relative_to(ROOT / "tbsjax").parts  # ('sweeps', '_plan.py') ...
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[0] == "tbsjax" and len(parts) > 1:
                    out.add(parts[1])
            else:
                # from .x / ..x / ...x: climb from the module's package
                package = list(rel[:-1])
                up = package[: len(package) - (node.level - 1)]
                target = up + (node.module.split(".") if node.module else [])
                if target and target[0] != layer:
                    out.add(target[0])
                elif not target:
                    out |= {a.name for a in node.names}
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "tbsjax" and len(parts) > 1:
                    out.add(parts[1])
    out.discard(layer)
    return out


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_only_the_layers_below_it(layer):
    bad = {}
    for path in sorted((ROOT / "tbsjax" / layer).rglob("*.py")):
        extra = _imported_layers(path, layer) - ALLOWED[layer] - BASE
        if extra:
            bad[str(path.relative_to(ROOT))] = sorted(extra)
    assert not bad, bad


def test_every_layer_is_in_the_table():
    layers = {p.parent.name for p in (ROOT / "tbsjax").glob("*/__init__.py")}
    assert layers == set(ALLOWED)


def test_the_check_sees_relative_and_absolute_imports(tmp_path, monkeypatch):
    # the rule itself, on a module written for it inside a fake tree
    fake = tmp_path / "tbsjax" / "model"
    fake.mkdir(parents=True)
    src = "from ..solve import simulate\nfrom . import _kane\nimport tbsjax.sweeps\nfrom .._errors import InputError\n"
    (fake / "_x.py").write_text(src)
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)  # the module the rule reads from
    assert _imported_layers(fake / "_x.py", "model") == {"solve", "sweeps", "_errors"}
