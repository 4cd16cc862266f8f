"""The thesis' reference tables, shipped as package data (``setup/data/thesis_tables.json``, a
transcription of the thesis' tables in its own units, mm and degrees).

Every figure printed beside ours as "thesis" comes from here, so a clone or a wheel shows the
same references as the project's checkout.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path

from momentvs.errors import InputError
from momentvs.jsonfile import read_json

__all__ = ["TABLES_PATH", "dnn_reference", "servo_metrics", "table", "thesis_tables"]

#: The shipped transcription of the thesis' tables.
TABLES_PATH = Path(__file__).resolve().parent / "data" / "thesis_tables.json"


@functools.lru_cache(maxsize=4)
def _read(path: str) -> dict:
    p = Path(path)
    try:
        data = read_json(p)
    except InputError as exc:
        raise InputError(f"cannot read thesis tables: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"{p}: thesis tables must be a JSON object")
    return data


def thesis_tables(path=None) -> dict:
    """All tables (a fresh copy): the shipped file, or ``path``."""
    return copy.deepcopy(_read(str(TABLES_PATH if path is None else Path(path))))


def table(name: str, path=None):
    """One table by its key in the file (e.g. ``"table_5_10_poses"``)."""
    data = _read(str(TABLES_PATH if path is None else Path(path)))
    if name not in data:
        known = ", ".join(k for k in data if not k.startswith("_"))
        raise InputError(f"no table {name!r} in the thesis tables; known: {known}")
    return copy.deepcopy(data[name])


def servo_metrics(path=None) -> dict:
    """Tables 5.12-5.14: ``{"A": {"pose_error": {dof: {"Liu": [rms, max, std], "DNN": ...}},
    "velocity": {...}}, "B": ..., "C": ...}``."""
    t = table("tables_5_12_to_5_14_metrics", path)
    return {k: v for k, v in t.items() if not k.startswith("_")}


def dnn_reference(path=None) -> dict:
    """Table 5.9 (final MAE per element and the average scaled MAE) and eq. 5.6's matrix."""
    return {
        "table_5_9": table("table_5_9_final_mae", path),
        "eq_5_6": table("eq_5_6_dnn_interaction_matrix", path),
    }
