"""One reader for the versioned JSON files of a model (``model.json``, ``refine.json``)."""

from __future__ import annotations

from pathlib import Path

from momentvs import jsonfile
from momentvs.errors import InputError

__all__ = ["read_json"]


def read_json(path: Path, fmt: str, version: int, kind: str) -> dict:
    """A JSON object of format ``fmt``, refused (InputError naming ``path``) when unreadable,
    of another format, or of a version newer than ``version``."""
    doc = jsonfile.read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise InputError(f"{path}: not a {fmt} {kind}")
    if int(doc.get("version", 0)) > version:
        raise InputError(f"{path}: {kind} version {doc['version']} is newer than {version}")
    return doc
