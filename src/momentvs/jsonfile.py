"""One reader of JSON text for every file a user can hand in (targets, polygons, models,
tuned gains, set-ups): whatever is wrong with it ends as an InputError naming the file."""

from __future__ import annotations

import json
from pathlib import Path

from momentvs.errors import InputError

__all__ = ["parse_json", "read_json"]


def parse_json(text: str, source: str):
    """The JSON value of ``text`` (read from ``source``), or InputError: invalid JSON, nesting
    too deep for the parser, or a number Python refuses (an integer of thousands of digits)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{source} is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    except RecursionError:
        raise InputError(f"{source}: JSON nested too deeply") from None
    except ValueError as exc:  # e.g. int("1" * 5000): the integer digit limit
        why = str(exc).split(";")[0]
        raise InputError(f"{source}: unreadable number in the JSON ({why})") from None


def read_json(path, what: str = "") -> object:
    """The JSON value of the file ``path`` (``what`` it is, for the messages, e.g. "tuned
    gains"); InputError for a missing or unreadable file or bad JSON (:func:`parse_json`)."""
    p = Path(path)
    name = f"{what} {p}" if what else str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"cannot read {name}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, "strerror", None) or exc
        raise InputError(f"cannot read {name}: {why}") from None
    return parse_json(text, name)
