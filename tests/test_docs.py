"""The documentation follows the public faces: every name a face exports has an entry in
the API reference, and docs/architecture.md's exports table is the faces' ``__all__``
(docs/api_faces.py; ``mkdocs build`` runs the same checks as a hook)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def faces():
    spec = importlib.util.spec_from_file_location("api_faces", ROOT / "docs" / "api_faces.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
