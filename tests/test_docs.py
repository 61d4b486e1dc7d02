"""The documentation follows the public faces: every name a face exports has an entry in
the API reference, and docs/architecture.md's exports table is the faces' ``__all__``
(docs/api_faces.py; ``mkdocs build`` runs the same checks as a hook)."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_faces():
    spec = importlib.util.spec_from_file_location("api_faces", ROOT / "docs" / "api_faces.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def faces():
    return _load_faces()


def test_every_exported_name_has_an_api_entry(faces):
    assert faces.missing_pages() == []


def test_architecture_page_lists_what_each_face_exports(faces):
    assert not faces.stale_architecture(), "run: python docs/api_faces.py --write"
    text = faces.ARCHITECTURE.read_text(encoding="utf-8")
    for face, names in faces.exports().items():
        assert f"`{face}`" in text
        assert all(f"`{n}`" in text for n in names)


def test_every_reference_page_is_in_the_nav(faces):
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert faces.pages_not_in_nav([line.split(":")[-1].strip() for line in nav.splitlines()]) == []


def test_the_check_catches_a_name_without_an_entry_and_a_stale_table(faces, monkeypatch):
    # the rule itself: drop one entry, or export one more name, and the check says which
    real = faces.identifiers()
    monkeypatch.setattr(
        faces, "identifiers", lambda: {k: v for k, v in real.items() if k != "tbsjax.model.restitution"}
    )
    assert faces.missing_pages() == ["tbsjax.model.restitution"]
    monkeypatch.setattr(faces, "identifiers", lambda: real)
    import tbsjax.cli

    monkeypatch.setattr(tbsjax.cli, "__all__", [*tbsjax.cli.__all__, "COMMANDS_EXTRA"])
    monkeypatch.setattr(tbsjax.cli, "COMMANDS_EXTRA", (), raising=False)
    assert faces.missing_pages() == ["tbsjax.cli.COMMANDS_EXTRA"]
    assert faces.stale_architecture()


# --- every public callable documents its parameters (Google style) ------------------------

#: the public faces: the library's (docs/api_faces.py FACES), identify's subpackages and
#: the paper study's modules (tbsjax.studies has no __all__: a module's public names are
#: the functions and classes defined in it)
DOCSTRING_FACES = [
    *_load_faces().FACES,
    "tbsjax.identify.records",
    "tbsjax.identify.models",
    "tbsjax.identify.fitting",
    "tbsjax.identify.analysis",
    "tbsjax.identify.synth",
    "tbsjax.identify.cli",
    "tbsjax.studies.claims",
    "tbsjax.studies.figures",
    "tbsjax.studies.loads",
    "tbsjax.studies.metrics",
    "tbsjax.studies.paper",
    "tbsjax.studies.runs",
]
_SECTION = re.compile(r"^(?P<indent>\s*)(?P<title>Args|Attributes):\s*$")
_ENTRY = re.compile(r"^\s*\**(?P<name>[A-Za-z_]\w*)\s*(\([^)]*\))?\s*:")


def _documented(doc: str, titles: tuple[str, ...]) -> list[str]:
    """The names a Google docstring's sections of these titles list (stars stripped)."""
    out, lines, i = [], doc.splitlines(), 0
    while i < len(lines):
        m = _SECTION.match(lines[i])
        i += 1
        if not m or m["title"] not in titles:
            continue
        base, entry_indent = len(m["indent"]), None
        while i < len(lines):
            line = lines[i]
            width = len(line) - len(line.lstrip())
            if line.strip() and width <= base:
                break
            if line.strip():
                entry_indent = width if entry_indent is None else entry_indent
                e = _ENTRY.match(line)
                if width == entry_indent and e:
                    out.append(e["name"])
            i += 1
    return out


def _public_names(face: str) -> tuple[object, list[str]]:
    mod = importlib.import_module(face)
    if hasattr(mod, "__all__"):
        return mod, list(mod.__all__)
    return mod, [
        n
        for n, v in vars(mod).items()
        if not n.startswith("_") and (inspect.isfunction(v) or inspect.isclass(v)) and v.__module__ == face
    ]


def _parameters(obj) -> tuple[list[str], tuple[str, ...]] | None:
    """(parameter names, section titles that may list them), or None if it takes none."""
    if inspect.isclass(obj):
        if dataclasses.is_dataclass(obj):  # equinox Modules too
            names = [f.name for f in dataclasses.fields(obj) if f.init]
        elif issubclass(obj, tuple) and hasattr(obj, "_fields"):  # NamedTuple
            names = list(obj._fields)
        elif "__init__" in vars(obj):
            names = [p for p in inspect.signature(obj.__init__).parameters if p != "self"]
        else:
            return None
        return names, ("Args", "Attributes")
    if not callable(obj) or isinstance(obj, (dict, tuple, list, str, int, float)):
        return None
    try:
        names = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):
        return None
    return names, ("Args",)


@pytest.mark.parametrize("face", DOCSTRING_FACES)
def test_public_callables_document_every_parameter(face):
    mod, names = _public_names(face)
    missing, unknown = {}, {}
    for name in names:
        obj = getattr(mod, name)
        found = _parameters(obj)
        if not found or not found[0]:
            continue
        params, titles = found
        listed = _documented(inspect.getdoc(obj) or "", titles)
        if absent := [p for p in params if p not in listed]:
            missing[name] = absent
        if titles == ("Args",) and (extra := [n for n in listed if n not in params]):
            unknown[name] = extra
    assert not missing, f"{face}: parameters without an Args:/Attributes: entry: {missing}"
    assert not unknown, f"{face}: Args: entries naming no parameter: {unknown}"


def test_the_docstring_check_reads_google_sections():
    def f(a, *args, b=1, **kw):
        """Summary.

        Args:
            a (int): the first,
                continued.
            *args: more.
            b: a keyword.

        Returns:
            c: not a parameter.
        """

    assert _documented(inspect.getdoc(f), ("Args",)) == ["a", "args", "b"]
    assert _parameters(f) == (["a", "args", "b", "kw"], ("Args",))
