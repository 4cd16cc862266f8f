"""Saved function-feature models: ``weights.npz`` and a versioned ``config.json``.

A model folder holds ``weights.npz`` (the parameters as plain float64 arrays named as in the
model, ``"A.w1"`` ... ``"B.w6"``; loaded with ``allow_pickle=False``, nothing is ever
unpickled), ``config.json`` (format ``momentvs-function-feature``, version 1: the structure,
the :class:`~momentvs.learn.function.config.TrainConfig` and the training outcome) and, for a
trained model, ``history.json`` (the per-epoch costs).

Importing this module does not import torch; :func:`load_model` does, :func:`read_model`
never (its arrays evaluate with
:func:`momentvs.learn.function.structure.value_and_interaction`).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from momentvs.errors import InputError
from momentvs.jsonfile import read_json
from momentvs.learn.function.config import CostWeights, TrainConfig, TrainResult
from momentvs.learn.function.structure import MOMENTS, FunctionStructure, dof_index

if TYPE_CHECKING:  # pragma: no cover
    from momentvs.learn.function.model import FunctionFeature

__all__ = ["load_model", "read_model", "save_model", "train_config_from_meta"]

WEIGHTS_FILE = "weights.npz"
CONFIG_FILE = "config.json"
HISTORY_FILE = "history.json"
FORMAT = "momentvs-function-feature"
VERSION = 1


def _config_json(cfg: TrainConfig) -> dict:
    d = asdict(cfg)
    d["structure_literature"] = list(cfg.structure_literature)
    return d


def save_model(out, result, config: TrainConfig | None = None, extra: dict | None = None) -> Path:
    """Write ``weights.npz``, ``config.json`` (and ``history.json`` of a TrainResult) to ``out``.

    Parameters
    ----------
    out : the model folder (created)
    result : a :class:`~momentvs.learn.function.config.TrainResult` or a
        :class:`~momentvs.learn.function.model.FunctionFeature`
    config : the options stored with a bare model (default ``TrainConfig()``)
    extra : more entries for ``config.json``
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(result, TrainResult):
        model, config = result.model, result.config
    else:
        model, config = result, config or TrainConfig()
    state = {k: v.detach().double().cpu().numpy() for k, v in model.state_dict().items()}
    tmp = out / (WEIGHTS_FILE + ".tmp.npz")
    np.savez(tmp, **state)
    tmp.replace(out / WEIGHTS_FILE)
    st = model.structure
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "n_parameters": model.n_parameters,
        "breakdown": model.breakdown(),
        "axis": config.axis,
        "dof_index": dof_index(config.axis),
        "cost_function": config.cost,
        "structure": {
            "scales": list(st.scales),
            "literature": list(st.literature),
            "signed_powers": st.signed_powers,
            "moments": list(MOMENTS),
        },
        "train": _config_json(config),
    }
    if isinstance(result, TrainResult):
        meta.update(
            best_epoch=result.best_epoch,
            best_val_cost=result.best_val_cost,
            train_seconds=result.seconds,
        )
        (out / HISTORY_FILE).write_text(json.dumps(result.history) + "\n")
    meta.update(extra or {})
    (out / CONFIG_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    return out


def read_model(path) -> tuple[FunctionStructure, dict[str, np.ndarray], dict]:
    """The structure, the parameter arrays and the ``config.json`` of a saved model (no torch).

    Raises InputError for a folder that is not a model, an unreadable or unknown config and
    unreadable weights.
    """
    path = Path(path)
    cfg_p, w_p = path / CONFIG_FILE, path / WEIGHTS_FILE
    if not cfg_p.is_file() or not w_p.is_file():
        raise InputError(
            f"{path}: not a function-feature model (needs {CONFIG_FILE}, {WEIGHTS_FILE})"
        )
    meta = read_json(cfg_p)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{cfg_p}: not a {FORMAT} config")
    if meta.get("version", VERSION) != VERSION:
        raise InputError(
            f"{cfg_p}: {FORMAT} version {meta.get('version')!r}; this momentvs reads {VERSION}"
        )
    try:
        st = meta["structure"]
        structure = FunctionStructure(
            tuple(float(s) for s in st["scales"]),
            tuple(st["literature"]),
            bool(st["signed_powers"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{cfg_p}: bad structure entry ({exc!r})") from None
    try:
        with np.load(w_p, allow_pickle=False) as z:
            state = {k: np.array(z[k]) for k in z.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"{w_p}: unreadable ({exc})") from None
    return structure, state, meta


def load_model(path) -> tuple[FunctionFeature, dict]:
    """A saved model (float64) and its ``config.json``: ``(FunctionFeature, meta)``.

    Raises InputError for a bad folder (see :func:`read_model`) and for weights that do not
    match the config. Imports torch.
    """
    import torch

    from momentvs.learn.function.model import FunctionFeature

    structure, state, meta = read_model(path)
    model = FunctionFeature(structure)
    try:
        model.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()}, strict=True)
    except RuntimeError as exc:
        w_p = Path(path) / WEIGHTS_FILE
        raise InputError(f"{w_p}: weights do not match the config ({exc})") from None
    return model.double(), meta


def train_config_from_meta(meta: dict) -> TrainConfig:
    """The :class:`~momentvs.learn.function.config.TrainConfig` stored in ``config.json``."""
    d = dict(meta["train"])
    d["weights"] = CostWeights(**d["weights"])
    d["structure_literature"] = tuple(d["structure_literature"])
    return TrainConfig(**d)
