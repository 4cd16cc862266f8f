"""The tuned-gains file: per method, the gains (and interaction, plane) ``momentvs tune gains``
found, read by ``--gains tuned`` (:func:`momentvs.experiments.runs.with_tuned`).

``{"about": ..., "methods": {method: {"gains", "interaction", "plane", "features", "held_out",
"held_out_default_gains", "search"}}}``; the package ships one (:data:`TUNED_PATH`).
"""

from __future__ import annotations

import json
from pathlib import Path

from momentvs.errors import InputError
from momentvs.experiments.methods import plane_mode, template
from momentvs.jsonfile import read_json

__all__ = ["TUNED_PATH", "load_tuned", "save_tuned"]

#: Gains (and interaction, plane) found by ``momentvs tune gains`` for each method, shipped.
TUNED_PATH = Path(__file__).resolve().parents[1] / "data" / "tuned_gains.json"


def load_tuned(path=None) -> dict:
    """``{method: {"gains", "interaction", "plane", ...}}`` of a tuned-gains file."""
    p = TUNED_PATH if path is None else Path(path)
    data = read_json(p, "tuned gains")
    if not isinstance(data, dict) or not isinstance(data.get("methods"), dict):
        raise InputError(f'{p}: not a tuned-gains file (no "methods" object)')
    return data["methods"]


def save_tuned(result: dict, path) -> Path:
    """Merge a :func:`~momentvs.experiments.tuning.tune_gains` result into the tuned-gains
    file ``path`` (its other methods kept)."""
    p = Path(path)
    data = {"about": "gains found by `momentvs tune gains`, per method", "methods": {}}
    if p.is_file():
        data = read_json(p, "tuned gains")
        if not isinstance(data, dict) or not isinstance(data.get("methods"), dict):
            raise InputError(f"{p}: not a tuned-gains file; refusing to overwrite it")
    cfg, method = result["config"], result["method"]
    plane = None if plane_mode(method) == "pose" else plane_mode(method, cfg["plane"])
    data["methods"][method] = {
        "gains": [round(float(g), 4) for g in result["best_gains"]],
        "interaction": cfg["interaction"] or template(method).interaction,
        "plane": plane,  # pose sets have none
        "features": result["features"],
        "held_out": result["held_out"]["best"],
        "held_out_default_gains": result["held_out"]["default"],
        "search": {k: result[k] for k in ("trials", "n_train", "n_test", "seed")}
        | {"robot": cfg["robot"], "frames": cfg["frames"], "duration_s": cfg["duration_s"]}
        | ({"named_poses": result["named_poses"]} if result.get("named_poses") else {}),
    }
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=1) + "\n")
    return p
