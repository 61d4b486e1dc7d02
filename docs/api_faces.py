"""The public faces of tbsjax against their documentation.

A *face* is a public module whose ``__all__`` lists what users (and identify, studies,
benchmarks) may import: ``tbsjax``, its layer subpackages and ``tbsjax.identify``. Two
pages must follow every face's ``__all__``:

* the API reference (``docs/api/*.md``): every exported name is rendered by some
  ``::: identifier`` that resolves to the same object (a top-level ``tbsjax.X`` and its
  layer's ``tbsjax.layer.X`` are one object, documented once);
* ``docs/architecture.md``: the table of what each face exports, between the
  ``exports:begin`` / ``exports:end`` markers, is this script's output.

Used three ways:

    python docs/api_faces.py           # report what is missing or stale; exit 1 if any
    python docs/api_faces.py --write   # regenerate the table in docs/architecture.md

and as a mkdocs hook (``hooks:`` in mkdocs.yml), so ``mkdocs build`` fails on either,
and by tests/test_docs.py.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
API_DIR = ROOT / "docs" / "api"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
BEGIN, END = "<!-- exports:begin (docs/api_faces.py --write) -->", "<!-- exports:end -->"

#: every public face, in the order the layers stack (tbsjax.studies is a study built on
#: the faces, not part of the API)
FACES = (
    "tbsjax",
    "tbsjax.model",
    "tbsjax.solve",
    "tbsjax.periodic",
    "tbsjax.sweeps",
    "tbsjax.io",
    "tbsjax.cli",
    "tbsjax.identify",
)
#: the reference reads identify from its source folder, so its identifiers say identify.X
SOURCE_ALIASES = {"identify": "tbsjax.identify"}


def _configure() -> None:
    import tbsjax

    tbsjax.configure(persistent_cache=False)  # importing identify builds float64 arrays
    try:
        importlib.import_module("tbsjax.identify")
    except ModuleNotFoundError:
        # From the checkout's root (``python -m mkdocs``) the source tbsjax/ shadows an
        # installed copy, and identify/ is tbsjax.identify only through the installed
        # mapping (pyproject's package-dir): load the folder under that name.
        spec = importlib.util.spec_from_file_location(
            "tbsjax.identify",
            ROOT / "identify" / "__init__.py",
            submodule_search_locations=[str(ROOT / "identify")],
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules["tbsjax.identify"] = module
        spec.loader.exec_module(module)


def exports() -> dict[str, list[str]]:
    """Face -> its ``__all__``, in the order listed."""
    _configure()
    return {face: list(importlib.import_module(face).__all__) for face in FACES}


def unlisted_faces() -> list[str]:
    """Public subpackages under tbsjax/ that FACES does not name (a new layer needs a row)."""
    found = {f"tbsjax.{p.parent.name}" for p in (ROOT / "tbsjax").glob("*/__init__.py")}
    return sorted(f for f in found if not f.split(".")[-1].startswith("_") and f not in FACES)


def identifiers() -> dict[str, str]:
    """Every ``::: identifier`` of the reference pages -> the page it is on."""
    out = {}
    for page in sorted(API_DIR.glob("*.md")):
        for m in re.finditer(r"^:::\s+(\S+)", page.read_text(encoding="utf-8"), re.M):
            out[m.group(1)] = page.name
    return out


def resolve(identifier: str):
    """The object an identifier names (``identify.X`` is ``tbsjax.identify.X``)."""
    _configure()
    head, _, rest = identifier.partition(".")
    dotted = SOURCE_ALIASES.get(head, head) + (f".{rest}" if rest else "")
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(identifier)


def missing_pages() -> list[str]:
    """``face.name`` of every exported name no reference page renders."""
    documented = {}
    for ident in identifiers():
        try:
            documented.setdefault(ident.rsplit(".", 1)[-1], []).append(resolve(ident))
        except (ImportError, AttributeError):
            continue  # mkdocs reports an identifier that does not resolve
    out = []
    for face, names in exports().items():
        mod = importlib.import_module(face)
        for name in names:
            if not any(obj is getattr(mod, name) for obj in documented.get(name, [])):
                out.append(f"{face}.{name}")
    return out + [f"{face} (a public subpackage missing from FACES)" for face in unlisted_faces()]


def pages_not_in_nav(nav_files) -> list[str]:
    """Reference pages (``api/NAME.md``, as the nav names them) that mkdocs.yml's nav does
    not list."""
    pages = (p.relative_to(API_DIR.parent).as_posix() for p in API_DIR.glob("*.md"))
    return sorted(page for page in pages if page not in set(nav_files))


def exports_table() -> str:
    """The markdown table of what each face exports (its docstring's first sentence, its names)."""
    rows = ["| face | what it is | exports (`__all__`) |", "|---|---|---|"]
    for face, names in exports().items():
        paragraph = (importlib.import_module(face).__doc__ or "").strip().split("\n\n")[0]
        first = " ".join(paragraph.split()).split(". ")[0].rstrip(".")
        rows.append(f"| `{face}` | {first} | {', '.join(f'`{n}`' for n in names)} |")
    return "\n".join(rows) + "\n"


def _table_block() -> str:
    return f"{BEGIN}\n{exports_table()}{END}"


def stale_architecture() -> bool:
    """Whether docs/architecture.md's exports table differs from the faces'."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    return _table_block() not in text


def write_architecture() -> None:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{ARCHITECTURE}: no {BEGIN} ... {END} block to fill")
    ARCHITECTURE.write_text(pattern.sub(lambda _: _table_block(), text), encoding="utf-8")


def problems() -> list[str]:
    out = [f"no API page renders {n}" for n in missing_pages()]
    if stale_architecture():
        out.append("docs/architecture.md: the exports table is stale (python docs/api_faces.py --write)")
    return out


# --- mkdocs hook -------------------------------------------------------------------------


def on_config(config):
    """Fail the build when a public name has no entry, a page is not in the nav, or the
    architecture page's table is stale."""
    from mkdocs.exceptions import PluginError

    nav_files = re.findall(r"([\w/-]+\.md)", str(config.nav))
    found = problems() + [f"{p}: not in mkdocs.yml's nav" for p in pages_not_in_nav(nav_files)]
    if found:
        raise PluginError("API coverage (docs/api_faces.py):\n  " + "\n  ".join(found))
    return config


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="regenerate docs/architecture.md's table")
    args = ap.parse_args(argv)
    if args.write:
        write_architecture()
    found = problems()
    for line in found:
        print(line, file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
