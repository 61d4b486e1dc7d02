"""The documentation follows the code: every name a face exports has an entry in the API
reference, docs/architecture.md's exports table is the faces' ``__all__`` (docs/api_faces.py;
``mkdocs build`` runs the same checks as a hook), every public callable documents its
parameters, and every Python name, repository path, test and command-line flag the pages,
READMEs, tutorials and public docstrings write resolves."""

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


# --- every name, path and flag the docs write resolves ------------------------------------
#
# One function collects (``collect_references``: the pages, the READMEs, the tutorials and
# the public docstrings), one resolves (``unresolved``): a dotted name beginning ``tbsjax.``
# or ``identify.`` (prose's ``identify.x`` is ``tbsjax.identify.x``) imports and getattrs
# down its chain; a repository path exists (a glob matches something); a command's flag is
# one its argparse parser knows.

#: the pages read: the site's (guides, API pages, the tutorials' scripts) and the READMEs
DOC_PAGES = [
    "README.md",
    "data/README.md",
    "benchmarks/README.md",
    "tools/README.md",
    *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.md")),
    *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs" / "tutorials").glob("*.py")),
]
#: the faces whose docstrings are read: each module's own, and those of the names in its
#: ``__all__`` and of their public members (what the API reference renders)
DOCSTRING_MODULES = [m for m in DOCSTRING_FACES if not m.startswith("tbsjax.studies")]
#: what the docs write on purpose that is not in the repository: files a shown command
#: or example writes, bad input an example feeds, a module the text says is not there
NOT_IN_THE_REPOSITORY = {
    "notadir.csv/",  # a path under a file: the refused output of the examples
    "results/s.csv",  # the sweep store's example, a user's own output
    "shared/paper/tbs-joint-part1.txt",  # the paper's text: beside the checkout, not in it
    "tbsjax/sweep.py",  # docs/sweeps.md: why there is no such module
    "tbsjax.sweep.x",  # docs/sweeps.md: what mock.patch would fail on with one
    "tbsjax.X",  # docs/api/index.md: "the top-level names (tbsjax.X)"
    "MODEL.md",  # docs/conventions.md: the contract, kept outside the repository
    "no_such_scene.toml",  # docs/stability.md: the missing scene an example asks for
}
#: tables of what is no longer there (a page, the table's header): not read
HISTORY_TABLES = {("benchmarks/README.md", "| former script | now |")}
#: docstring references in identify/ that do not resolve yet, as (file, what it names): to
#: be fixed in the docstring and dropped here (one that resolves while listed fails too)
KNOWN_DOCSTRING_GAPS: set[tuple[str, str]] = set()
#: a path segment that stands for the reader's own: an output folder, a script, a record
PLACEHOLDERS = {"OUT", "SCRIPT", "REC", "DIR", "FILES", "_x"}
REPO_DIRS = (
    "tbsjax/",
    "identify/",
    "tests/",
    "data/",
    "docs/",
    "benchmarks/",
    "tools/",
    "studies/",
    "scenes/",
    ".ci/",
)
FILE_SUFFIXES = (".py", ".md", ".csv", ".json", ".png", ".txt", ".toml", ".yml")
PROGRAMS = ("tbsjax", "identify")

_FENCE = re.compile(r"^\s*(```+|~~~+)\s*\{?\.?([\w+-]*)")
_INLINE = re.compile(r"(?<!`)(`+)(?!`)(.+?)(?<!`)\1(?!`)", re.S)
_LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_XREF = re.compile(r"\]\[((?:tbsjax|identify)(?:\.\w+)*)\]")
_DIRECTIVE = re.compile(r"^:::\s+([\w.]+)", re.M)
_DOTTED = re.compile(r"(?<![\w./-])((?:tbsjax|identify)(?:\.\w+)+)")
_PATH = re.compile(r"(?<![\w./~$<>{}*-])((?:\.\.?/)*[\w.*<>{}-]+(?:/[\w.*<>{}-]*)+)")
_IMPORT = re.compile(
    r"^\s*(?:>>>\s*)?(?:from\s+((?:tbsjax|identify)[\w.]*)\s+import\s+\(?([\w\s,]+?)\)?\s*(?:#.*)?$"
    r"|import\s+((?:tbsjax|identify)[\w.]*))"
)
_COMMAND = re.compile(r"(?:^|&&|\|\||;|\||\$\(|^\$\s)\s*((?:tbsjax|identify|python3?)\s[^;&|)]*)")
_BARE_FILE = re.compile(r"(?<![\w./<>{}*-])([\w-]+(?:\.[\w-]+)*\.(?:py|md|toml|yml))(?![\w/<>{}*-])")
_TEST_ID = re.compile(r"(?<![\w./-])((?:[\w-]+/)*test_\w+\.py)::(\w+)")
_FLAG = re.compile(r"^(--?[A-Za-z][\w-]*)")


@dataclasses.dataclass(frozen=True)
class Ref:
    """One reference a page or docstring writes: ``kind`` name, path or flag."""

    kind: str
    target: str
    where: str  # file:line
    base: str = ""  # a markdown link's page folder; a flag's program and subcommand


def _line(text: str, offset: int, first: int) -> int:
    return first + text.count("\n", 0, offset)


def _is_repo_path(p: str) -> bool:
    if p.startswith(("/", "~", "$")):  # outside the checkout
        return False
    bare = p.rstrip("/")
    while bare.startswith(("./", "../")):
        bare = bare.split("/", 1)[1]
    return "/" in p and (bare.endswith(FILE_SUFFIXES) or (bare + "/").startswith(REPO_DIRS))


def _paths_in(text: str) -> list[tuple[int, str]]:
    out = []
    for m in _PATH.finditer(text):
        p = m[1].rstrip(".")
        if _is_repo_path(p):
            out.append((m.start(1), p))
    return out


def _names_in(text: str) -> list[tuple[int, str]]:
    return [
        (m.start(1), m[1])
        for m in _DOTTED.finditer(text)
        if m[1].rsplit(".", 1)[1] not in {s[1:] for s in FILE_SUFFIXES} | {"yaml", "html"}
    ]


def _imports(line: str) -> list[str]:
    """The dotted names an import line imports."""
    m = _IMPORT.match(line)
    if not m:
        return []
    if m[3]:
        return [m[3]]
    return [f"{m[1]}.{n.split()[0]}" for n in m[2].split(",") if n.strip()]


def _commands(line: str) -> list[list[str]]:
    """The tbsjax, identify and python commands a shell line runs, as argument lists."""
    import shlex

    out = []
    for m in _COMMAND.finditer(line.strip()):
        try:
            words = shlex.split(m[1], comments=True)
        except ValueError:
            words = m[1].split()
        if words and words[0].startswith("python"):
            if len(words) < 2 or not words[1].startswith(("benchmarks/", "tools/", "docs/")):
                continue
        if len(words) > 1:
            out.append(words)
    return out


def _scan(text: str, file: str, first: int, refs: list[Ref], *, code: bool = False, lang: str = "") -> None:
    """The references in text (a page, a docstring or a code block) starting at line first."""
    if code:
        for i, line in enumerate(text.splitlines()):
            at = f"{file}:{first + i}"
            refs += [Ref("name", n, at) for n in _imports(line)]
            for words in _commands(line):
                _scan_command(words, at, refs)
            if lang in ("python", "py", "pycon"):
                code_part = line.split("#", 1)[0]
                refs += [Ref("name", n, at) for _, n in _names_in(code_part) if n.startswith("tbsjax.")]
            refs += [Ref("path", p, at) for _, p in _paths_in(line)]
        return
    blank = list(text)

    def consume(m, group=0):
        for k in range(m.start(group), m.end(group)):
            if blank[k] != "\n":
                blank[k] = " "

    for m in _INLINE.finditer(text):
        at = f"{file}:{_line(text, m.start(2), first)}"
        span = " ".join(m[2].split())
        names = _imports(span)
        commands = _commands(span) if span.split(" ", 1)[0] in (*PROGRAMS, "python", "python3") else []
        if names:
            refs += [Ref("name", n, at) for n in names]
        elif commands:
            for words in commands:
                _scan_command(words, at, refs)
        else:
            refs += [Ref("name", n, at) for _, n in _names_in(span)]
            refs += [Ref("path", p, at) for _, p in _paths_in(span)]
            refs += [Ref("file", f, at) for f in _BARE_FILE.findall(span)]
        refs += [Ref("test", f"{f}::{t}", at) for f, t in _TEST_ID.findall(span)]
        consume(m)
    for m in _LINK.finditer(text):
        target = m[1].split("#", 1)[0]
        if target and not re.match(r"^[a-z][\w+.-]*:", target):
            refs.append(Ref("path", target, f"{file}:{_line(text, m.start(1), first)}", base="page"))
        consume(m, 1)
    for m in _XREF.finditer(text):
        refs.append(Ref("name", m[1], f"{file}:{_line(text, m.start(1), first)}"))
        consume(m, 1)
    for m in _DIRECTIVE.finditer(text):
        refs.append(Ref("name", m[1], f"{file}:{_line(text, m.start(1), first)}"))
        consume(m, 1)
    rest = "".join(blank)
    for i, line in enumerate(rest.splitlines()):
        refs += [Ref("name", n, f"{file}:{first + i}") for n in _imports(line)]
    refs += [Ref("path", p, f"{file}:{_line(rest, k, first)}") for k, p in _paths_in(rest)]


def _scan_command(words: list[str], at: str, refs: list[Ref]) -> None:
    prog, args = words[0], words[1:]
    if prog.startswith("python"):
        prog, args = args[0], args[1:]
        refs.append(Ref("path", prog, at))
    sub = "" if prog in PROGRAMS else None
    found = []
    for w in args:
        if w.startswith("-") and (m := _FLAG.match(w)):
            found.append(Ref("flag", m[1], at, base=f"{prog} {sub or ''}".strip()))
        elif sub == "":
            if not re.fullmatch(r"[a-z][\w-]*", w):  # an output line or an error message
                return
            sub = w
            found.append(Ref("flag", "", at, base=f"{prog} {sub}"))  # the subcommand itself
        elif _is_repo_path(w):
            found.append(Ref("path", w, at))
    refs += found


def _scan_page(rel: str, refs: list[Ref]) -> None:
    _scan_page_text((ROOT / rel).read_text(encoding="utf-8"), rel, refs)


def _scan_page_text(text: str, rel: str, refs: list[Ref]) -> None:
    """The references of a page (markdown, or a jupytext script if rel ends in .py)."""
    lines = text.splitlines()
    if rel.endswith(".py"):  # a jupytext percent script: markdown cells are comments
        lines = _jupytext_as_markdown(lines)
    first, block, lang, fence = 1, [], "", None
    prose_start, prose, skipping = 1, [], False
    for i, line in enumerate(lines, start=1):
        m = _FENCE.match(line)
        skipping = (rel, line.strip()) in HISTORY_TABLES or (skipping and line.strip() != "")
        if skipping:
            line = ""
        if fence is None and m:
            _scan("\n".join(prose), rel, prose_start, refs)
            fence, lang, first, block = m[1], m[2].lower(), i + 1, []
        elif fence is not None and line.strip().startswith(fence) and not line.strip()[len(fence) :].strip():
            _scan("\n".join(block), rel, first, refs, code=True, lang=lang)
            fence, prose_start, prose = None, i + 1, []
        elif fence is not None:
            block.append(line)
        else:
            prose.append(line)
    _scan("\n".join(prose), rel, prose_start, refs)


def _jupytext_as_markdown(lines: list[str]) -> list[str]:
    """A percent-format script as markdown, line for line: code cells fenced as python."""
    out, cell = [], "markdown"
    for line in lines:
        if line.startswith("# %%"):
            new = "markdown" if "[markdown]" in line else "code"
            out.append({("code", "markdown"): "```", ("markdown", "code"): "```python"}.get((cell, new), ""))
            cell = new
        elif cell == "markdown":
            out.append(line[2:] if line.startswith("# ") else "" if line == "#" else line)
        else:
            out.append(line)
    return out + (["```"] if cell == "code" else [])


def _checkout_path(file: Path) -> str:
    """The checkout's path of a module file, imported from the checkout or from an install.

    A plain `pip install .` (the README's test command) imports tbsjax from site-packages,
    where identify/ and studies/ live inside tbsjax/ (pyproject's package-dir).
    """
    file = file.resolve()
    if file.is_relative_to(ROOT):
        return file.relative_to(ROOT).as_posix()
    parts = file.parts
    k = len(parts) - 1 - parts[::-1].index("tbsjax")
    inner = parts[k + 1 :]
    if inner and inner[0] in ("identify", "studies"):
        return "/".join(inner)
    return "/".join(("tbsjax", *inner))


def _docstrings() -> list[tuple[str, int, str]]:
    """(file, first line, text) of each public docstring of DOCSTRING_MODULES' faces."""
    import ast

    faces = _load_faces()
    faces._configure()
    wanted: dict[Path, set[str]] = {}
    for face in DOCSTRING_MODULES:
        mod = importlib.import_module(face)
        wanted.setdefault(Path(mod.__file__), set()).add("<module>")
        folder = Path(mod.__file__).parent
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.ismodule(obj):
                wanted.setdefault(Path(obj.__file__), set()).add("<module>")
                continue
            try:
                source = Path(inspect.getsourcefile(inspect.unwrap(obj)))
                wanted.setdefault(source, set()).add(obj.__qualname__)
                continue
            except (TypeError, AttributeError):
                pass
            # a constant, or a wrapped callable: its definition in the face's own files
            for file in sorted(folder.glob("*.py") if face != "tbsjax" else [Path(mod.__file__)]):
                wanted.setdefault(file, set()).add(name)
    out = []
    for file, names in sorted(wanted.items()):
        rel = _checkout_path(file)
        tree = ast.parse((ROOT / rel).read_text(encoding="utf-8"))

        def take(node, rel=rel):
            if (
                isinstance(node, ast.Expr)
                and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)
            ):
                out.append((rel, node.lineno, node.value.value))

        if "<module>" in names and tree.body:
            take(tree.body[0])
        for body, prefix in [(tree.body, "")]:
            for k, node in enumerate(body):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    if f"{prefix}{node.name}" not in names:
                        continue
                    if node.body:
                        take(node.body[0])
                    if isinstance(node, ast.ClassDef):
                        for j, member in enumerate(node.body):
                            if isinstance(member, (ast.FunctionDef, ast.AsyncFunctionDef)):
                                if not member.name.startswith("_") or member.name == "__init__":
                                    take(member.body[0])
                            elif isinstance(member, (ast.Assign, ast.AnnAssign)) and j + 1 < len(node.body):
                                take(node.body[j + 1])
                elif isinstance(node, (ast.Assign, ast.AnnAssign)) and k + 1 < len(body):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    if any(isinstance(t, ast.Name) and t.id in names for t in targets):
                        take(body[k + 1])
    return out


def collect_references() -> list[Ref]:
    """Every name, path and flag the pages, READMEs, tutorials and public docstrings write."""
    refs: list[Ref] = []
    for rel in DOC_PAGES:
        _scan_page(rel, refs)
    for file, first, text in _docstrings():
        _scan(text, file, first, refs)
    return list(dict.fromkeys(refs))


def _resolve_name(dotted: str) -> str | None:
    """Why a dotted name does not resolve, or None if it does."""
    parts = dotted.split(".")
    if parts[0] == "identify":
        parts = ["tbsjax", *parts]
    obj, path = importlib.import_module(parts[0]), parts[0]
    for part in parts[1:]:
        path += f".{part}"
        if part == "__main__":  # importing it would run the program
            return None if (Path(obj.__file__).parent / "__main__.py").is_file() else f"no {path}"
        if hasattr(obj, part):
            obj = getattr(obj, part)
        elif inspect.ismodule(obj):
            try:
                obj = importlib.import_module(path)
            except ModuleNotFoundError:
                return f"no {path}"
        elif inspect.isclass(obj) and any(part in vars(c).get("__annotations__", {}) for c in obj.__mro__):
            return None  # a field without a class default: its type is not followed
        else:
            return f"no {path}"
    return None


def _parsers() -> dict[str, object]:
    """Program or 'program subcommand' -> its argparse parser; a script -> its flags."""
    import argparse
    import ast

    import tbsjax.cli
    from tbsjax.identify.cli import _main as identify_main

    out: dict[str, object] = {}
    for prog, parser in [("tbsjax", tbsjax.cli.build_parser()), ("identify", identify_main.build_parser())]:
        out[prog] = parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                out.update({f"{prog} {name}": p for name, p in action.choices.items()})
    # the benchmark and tool scripts: every flag their add_argument calls name (theirs and
    # their folder's private helpers'), not per subcommand
    for folder in ("benchmarks", "tools", "docs"):
        for script in (ROOT / folder).glob("*.py"):
            flags = {"-h", "--help"}
            for file in [script, *(ROOT / folder).glob("_*.py")]:
                for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
                    if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
                        flags |= {
                            a.value
                            for a in node.args
                            if isinstance(a, ast.Constant) and str(a.value).startswith("-")
                        }
            out[f"{folder}/{script.name}"] = flags
    return out


def _repo_files() -> set[str]:
    names = {p.name for p in ROOT.iterdir() if p.is_file()}
    for folder in REPO_DIRS:
        names |= {p.name for p in (ROOT / folder).rglob("*") if "__pycache__" not in p.parts}
    return names


def _resolve_path(p: str, base: Path) -> str | None:
    if any(p.startswith(x) for x in NOT_IN_THE_REPOSITORY):
        return None
    if "<" in p or "{" in p or PLACEHOLDERS & {Path(part).stem for part in p.split("/")}:
        return None
    p = p.rstrip("/")
    if "*" in p:
        return None if any(base.glob(p)) else "no file matches"
    if (base / p).exists() or any(base.glob(f"{p}.*")):  # a file, a folder or a record's stem
        return None
    return "no such file"


def _resolve_test(ref: str) -> str | None:
    file, name = ref.split("::")
    found = [ROOT / file] if "/" in file else list((ROOT / "tests").rglob(file))
    if not any(f.is_file() for f in found):
        return "no such test file"
    pattern = re.compile(rf"^\s*(?:async\s+)?(?:def|class)\s+{name}\b", re.M)
    return None if any(pattern.search(f.read_text(encoding="utf-8")) for f in found) else f"no {name} in it"


def unresolved(refs: list[Ref]) -> list[tuple[Ref, str]]:
    """Each reference that does not resolve, with why."""
    parsers, files, out = _parsers(), _repo_files(), []
    names: dict[str, str | None] = {}
    for ref in refs:
        why = None
        if ref.kind == "name":
            if ref.target in NOT_IN_THE_REPOSITORY:
                continue
            if ref.target not in names:
                names[ref.target] = _resolve_name(ref.target)
            why = names[ref.target]
        elif ref.kind == "path":
            base = (ROOT / ref.where.split(":")[0]).parent if ref.base == "page" else ROOT
            why = _resolve_path(ref.target, base)
        elif ref.kind == "file":
            if (
                ref.target in files
                or ref.target in NOT_IN_THE_REPOSITORY
                or Path(ref.target).stem in PLACEHOLDERS
            ):
                continue
            why = "no file of that name in the repository"
        elif ref.kind == "test":
            why = _resolve_test(ref.target)
        elif ref.kind == "flag":
            prog = ref.base.split()[0]
            if Path(prog).stem in PLACEHOLDERS:
                continue
            if prog in PROGRAMS:
                parser = parsers.get(ref.base)
                if parser is None:
                    why = f"no command {ref.base!r}"
                elif ref.target and ref.target not in parser._option_string_actions:
                    why = f"{ref.base!r} has no {ref.target}"
            elif prog in parsers:
                if ref.target not in parsers[prog]:
                    why = f"{prog} has no {ref.target}"
            else:
                why = f"no script {prog}"
        if why:
            out.append((ref, why))
    return out


def test_every_name_path_and_flag_the_docs_write_resolves():
    refs = collect_references()
    bad = unresolved(refs)
    known = [(r, why) for r, why in bad if (r.where.split(":")[0], r.target) in KNOWN_DOCSTRING_GAPS]
    new = [f"{r.where}: {r.target or r.base}: {why}" for r, why in bad if (r, why) not in known]
    fixed = KNOWN_DOCSTRING_GAPS - {(r.where.split(":")[0], r.target) for r, _ in known}
    assert not new, f"{len(new)} of {len(refs)} references do not resolve:\n" + "\n".join(new)
    assert not fixed, f"these resolve now: drop them from KNOWN_DOCSTRING_GAPS: {sorted(fixed)}"


def test_the_reference_check_catches_a_stale_name_path_flag_and_test():
    page = """# A page

`tbsjax.simulate` and [`fit`][identify.fit] and `identify.fitting.no_such_fit`, see
[the model](docs/model.md#x), `docs/no_such_page.md`, `kane.py`, `data/rig_*.csv`, `OUT/run.csv`,
`tests/test_docs.py::test_no_such_test`, `from tbsjax.identify import fit, analyse`:

```bash
identify fit data/qs_070um_075rpm.csv --json r.json --no-such-flag
tbsjax sweep --store s.store
python benchmarks/coverage.py record data/qs_070um_075rpm.csv --seeds 20 --no-such
```
"""
    refs: list[Ref] = []
    _scan_page_text(page, "README.md", refs)
    bad = [f"{r.target or r.base}: {why}" for r, why in unresolved(refs)]
    assert bad == [
        "identify.fitting.no_such_fit: no tbsjax.identify.fitting.no_such_fit",
        "docs/no_such_page.md: no such file",
        "kane.py: no file of that name in the repository",
        "tests/test_docs.py::test_no_such_test: no test_no_such_test in it",
        "tbsjax.identify.analyse: no tbsjax.identify.analyse",
        "--no-such-flag: 'identify fit' has no --no-such-flag",
        "--store: 'tbsjax sweep' has no --store",
        "--no-such: benchmarks/coverage.py has no --no-such",
    ], bad


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "docs" / "tutorials").glob("*.py")))
def test_the_tutorials_run_as_plain_scripts_without_ipython_or_a_subprocess(script):
    """`python docs/tutorials/X.py` must run where IPython is not installed, and every step
    is a library call: IPython only inside a function (the notebook's image display,
    behind its ipykernel check), no subprocess."""
    import ast

    tree = ast.parse((ROOT / "docs" / "tutorials" / script).read_text(encoding="utf-8"))
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = {a.name.split(".")[0] for n in top if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in top if isinstance(n, ast.ImportFrom) and n.module}
    assert "IPython" not in names and "subprocess" not in names, names
    every = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert "subprocess" not in every
