"""identify, studies and benchmarks use tbsjax's public faces only, and benchmarks use
tbsjax.identify's public names only (a module's ``__all__``).

Every ``from tbsjax... import name``, ``import tbsjax...`` and ``tbsjax.x.y`` attribute
chain in those folders is read from the source (ast, nothing is imported from them) and
checked against the public faces: no module path with a private (``_x``) component, and
every name taken from a tbsjax module is in that module's ``__all__``. The toolkit's own
packages (tbsjax.identify, tbsjax.studies) are not checked from inside."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("identify", "studies", "benchmarks")
OWN = ("tbsjax.identify", "tbsjax.studies")
#: uses that remain, each with its reason; the test fails when one is no longer needed
KNOWN = {
    (
        "benchmarks/accuracy.py",
        "private name tbsjax.model._equations",
    ): "times the vector field with its 3x3 mass-matrix solve swapped at trace time",
}
#: the same for tbsjax.identify: (benchmark file name, violation) -> why it is allowed
IDENTIFY_KNOWN = {
    (
        "coverage.py",
        "private name tbsjax.identify.synth._generate",
    ): "coverage.py design wraps the generator's noise step to keep each record's clean channels (no public hook yet)",
}


def _uses(tree):
    """(lineno, module, name or None) of every tbsjax reference in a module's tree."""
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and node.module
            and node.module.split(".")[0] == "tbsjax"
        ):
            for a in node.names:
                yield node.lineno, node.module, a.name
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "tbsjax":
                    yield node.lineno, a.name, None
        elif isinstance(node, ast.Attribute):
            chain = []
            cur = node
            while isinstance(cur, ast.Attribute):
                chain.append(cur.attr)
                cur = cur.value
            if (
                isinstance(cur, ast.Name)
                and cur.id == "tbsjax"
                and not isinstance(getattr(node, "ctx", None), ast.Store)
            ):
                chain.reverse()
                yield node.lineno, "tbsjax", ".".join(chain)


def _violation(module: str, name: str | None) -> str | None:
    if module.startswith(OWN):
        return None
    if any(part.startswith("_") for part in module.split(".")):
        return f"private module {module}"
    if name is None:
        return None
    mod = importlib.import_module(module)
    parts = name.split(".")
    for depth, part in enumerate(parts):
        if part.startswith("_") and part != "__version__":
            return f"private name {module}.{'.'.join(parts[: depth + 1])}"
        exported = getattr(mod, "__all__", None)
        sub = f"{mod.__name__}.{part}"
        if sub.startswith(OWN):
            return None
        child = getattr(mod, part, None)
        is_subpackage = getattr(child, "__name__", None) == sub and hasattr(child, "__path__")
        if exported is not None and part not in exported and not is_subpackage and part != "__version__":
            return f"{sub} is not in {mod.__name__}.__all__"
        if child is None:
            try:
                child = importlib.import_module(sub)
            except ImportError:
                return f"{sub} does not exist"
        if not hasattr(child, "__all__") and not hasattr(child, "__path__"):
            return None  # a function or class: its attributes are its own business
        mod = child
    return None


def _files():
    for folder in FOLDERS:
        yield from sorted((ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("path", list(_files()), ids=lambda p: str(p.relative_to(ROOT)))
def test_uses_only_public_tbsjax(path):
    tree = ast.parse(path.read_text())
    rel = str(path.relative_to(ROOT))
    found = {(line, why) for line, module, name in _uses(tree) if (why := _violation(module, name))}
    bad = sorted(f"{rel}:{line}: {why}" for line, why in found if (rel, why) not in KNOWN)
    assert not bad, "\n".join(bad)
    stale = [why for (f, why) in KNOWN if f == rel and why not in {w for _, w in found}]
    assert not stale, f"{rel}: no longer needed, remove from KNOWN: {stale}"


def _identify_violation(module: str, name: str) -> str | None:
    """A benchmark's use of tbsjax.identify: a public module and a name in its __all__
    (or, from the package, a public module)."""
    if any(part.startswith("_") for part in module.split(".")) or name.startswith("_"):
        return f"private name {module}.{name}"
    mod = importlib.import_module(module)
    if name in getattr(mod, "__all__", ()):
        return None
    if module == "tbsjax.identify":
        try:
            importlib.import_module(f"{module}.{name}")
            return None
        except ImportError:
            pass
    return f"{module}.{name} is not in {module}.__all__"


@pytest.mark.parametrize(
    "path", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: str(p.relative_to(ROOT))
)
def test_benchmarks_use_only_public_identify_names(path):
    tree = ast.parse(path.read_text())
    bad = [
        f"{path.name}:{line}: {why}"
        for line, module, name in _uses(tree)
        if module.startswith("tbsjax.identify")
        and name
        and (why := _identify_violation(module, name))
        and (path.name, why) not in IDENTIFY_KNOWN
    ]
    assert not bad, "\n".join(bad)


def test_the_check_catches_private_and_unexported_names():
    # the rule itself: a private module, a private name, a name a face does not export
    assert _violation("tbsjax.solve._simulate", "simulate") == "private module tbsjax.solve._simulate"
    assert _violation("tbsjax.solve", "_compiled_solver") == "private name tbsjax.solve._compiled_solver"
    assert "not in tbsjax.model.__all__" in _violation("tbsjax.model", "jnp")
    assert _violation("tbsjax", "model.Params") is None
    assert _violation("tbsjax", "periodic.flow") is None
    assert _violation("tbsjax", "periodic._orbit") == "private name tbsjax.periodic._orbit"
    assert _violation("tbsjax.identify.models", "anything") is None
    assert _identify_violation("tbsjax.identify", "fit") is None  # in __all__
    assert _identify_violation("tbsjax.identify", "records") is None  # a public subpackage
    assert _identify_violation("tbsjax.identify.models._periodic", "SteadyConfig") is not None  # private
    assert _identify_violation("tbsjax.identify.models", "SAVE_BUCKET") is not None  # not exported
    src = "import tbsjax\nfrom tbsjax.solve._pool import run_pool\nx = tbsjax.solve.stepping\n"
    uses = list(_uses(ast.parse(src)))
    assert (2, "tbsjax.solve._pool", "run_pool") in uses and (3, "tbsjax", "solve.stepping") in uses
