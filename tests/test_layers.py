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


# --- identify: subpackages by job -------------------------------------------------------

IDENTIFY = ROOT / "identify"
#: identify's base: the fit coordinates every layer shares
IDENTIFY_BASE = {"coords"}
#: identify layer -> the identify layers it may import (docs/architecture.md)
IDENTIFY_ALLOWED = {
    "records": set(),
    "models": {"records"},
    "fitting": {"records", "models"},
    "analysis": {"records", "models", "fitting"},
    "synth": {"records", "models"},
    "cli": {"records", "models", "fitting", "analysis", "synth"},
}


def _identify_imports(path: Path) -> list[tuple[str, str | None]]:
    """(identify layer or base module, its private module or None) of every identify
    import in a module, relative or absolute."""
    rel = path.relative_to(IDENTIFY).parts  # ('models', '_periodic.py') or ('coords.py',)
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[:2] == ["tbsjax", "identify"]:
                    targets.append(parts[2:])
            else:
                package = list(rel[:-1])
                up = package[: len(package) - (node.level - 1)]
                base = up + (node.module.split(".") if node.module else [])
                if node.module:
                    targets.append(base)
                else:
                    targets += [base + [a.name] for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[:2] == ["tbsjax", "identify"]:
                    targets.append(parts[2:])
        for t in targets:
            if t:
                out.append((t[0].removesuffix(".py"), t[1] if len(t) > 1 else None))
    return out


@pytest.mark.parametrize("layer", sorted(IDENTIFY_ALLOWED))
def test_identify_layer_imports_only_the_layers_below_it_through_their_faces(layer):
    bad = {}
    for path in sorted((IDENTIFY / layer).rglob("*.py")):
        why = []
        for target, private in _identify_imports(path):
            if target == layer or target in IDENTIFY_BASE:
                continue
            if target not in IDENTIFY_ALLOWED[layer]:
                why.append(f"imports {target}")
            elif private is not None and private.startswith("_"):
                why.append(f"reaches into {target}.{private}")
        if why:
            bad[str(path.relative_to(ROOT))] = why
    assert not bad, bad


def test_every_identify_layer_is_in_the_table():
    layers = {p.parent.name for p in IDENTIFY.glob("*/__init__.py")}
    assert layers == set(IDENTIFY_ALLOWED)


def _module_graph() -> dict[str, set[str]]:
    """{module: modules it imports} over tbsjax/ and identify/ (function-level imports
    included: a lazy import that closes a circle is still a circle)."""
    files = {}
    for top, name in (
        (ROOT / "tbsjax", "tbsjax"),
        (IDENTIFY, "tbsjax.identify"),
        (ROOT / "studies", "tbsjax.studies"),
    ):
        for path in top.rglob("*.py"):
            parts = list(path.relative_to(top).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts = parts[:-1]
            files[".".join([name, *parts])] = (path, is_pkg)
    graph = {}
    for mod, (path, is_pkg) in files.items():
        pkg = mod.split(".") if is_pkg else mod.split(".")[:-1]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg[: len(pkg) - (node.level - 1)]
                    target = ".".join(base + (node.module.split(".") if node.module else []))
                else:
                    target = node.module or ""
                for a in node.names:
                    if f"{target}.{a.name}" in files:
                        deps.add(f"{target}.{a.name}")
                    elif target in files:
                        deps.add(target)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in files}
        deps.discard(mod)
        graph[mod] = deps
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), packages'
    ``__init__`` edges to their own children left out (a face re-exports its modules)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def edges(v):
        return {w for w in graph[v] if not w.startswith(v + ".")}

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_among_modules():
    assert _cycles(_module_graph()) == []


def test_the_circle_check_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"p": {"p.x"}, "p.x": {"q"}, "q": set()}) == []


def test_no_library_module_over_600_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for top in ("tbsjax", "identify", "studies")
        for p in (ROOT / top).rglob("*.py")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > 600
    }
    assert not long, long
