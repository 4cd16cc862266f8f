"""README's SiLU-against-ReLU figure, regenerated: the ``ours`` network (``momentvs.learn.dnn.
model.PRESETS``) trained on exact outline moments of the thesis lab with ReLU units and with
SiLU units, the same data, seed and epochs, scored on exact moments of held-out poses. Exact
moments carry no pixel noise, so what is left is the network's fit of the moments-to-pose map.

    python figures/dnn_activation.py [--out docs/dnn_activation.md] [--epochs 20]

A fixed number of epochs (not a time budget): the figures do not depend on the machine's
load. One torch thread. Writes the Markdown (and prints it); `make figures` runs it. About
3 minutes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from momentvs.datasets.generate import generate
from momentvs.datasets.store import load_dataset
from momentvs.learn.dnn.evaluate import mae_tables
from momentvs.learn.dnn.inputs import POSE_NAMES
from momentvs.learn.dnn.model import PRESETS
from momentvs.learn.dnn.train import train

ROOT = Path(__file__).resolve().parents[1]
SETS = {"train": (204_800, 2001), "val": (16_384, 2002), "test": (16_384, 2003)}


def run(epochs: int, work: Path) -> dict:
    data = {}
    for name, (n, seed) in SETS.items():
        generate(work / f"{name}.npz", n, seed=seed, mode="exact", setup="thesis-lab")
        data[name] = load_dataset(work / f"{name}.npz")
    test = data["test"]
    rows = {}
    for act in ("relu", "silu"):
        cfg = replace(PRESETS["ours"], activation=act, epochs=epochs, seed=0)
        t = time.perf_counter()
        res = train(data["train"], data["val"], cfg, None, threads=1)
        seconds = time.perf_counter() - t
        ok = np.asarray(test["valid"], bool)
        pred = res.model.predict(test["m"][ok], test["mu"][ok])
        rows[act] = (mae_tables(np.asarray(test["pose"], float)[ok], pred), seconds)
        print(f"{act}: {rows[act][0]['average_scaled_mae']:.3g} in {seconds:.0f} s",
              file=sys.stderr)  # fmt: skip
    return rows


def markdown(rows: dict, epochs: int) -> str:
    n = {k: v[0] for k, v in SETS.items()}
    head = "| units | average scaled MAE | " + " | ".join(POSE_NAMES) + " | training s |"
    lines = [
        "# The `ours` network with ReLU and with SiLU units",
        "",
        f"`python figures/dnn_activation.py --epochs {epochs}`: the `ours` network trained "
        f"{epochs} epochs on {n['train']:,} exact-moment rows of the thesis lab (validation "
        f"{n['val']:,}, cosine schedule, seed 0, one torch thread), then scored on exact "
        f"moments of {n['test']:,} held-out poses: the network's fit of the map from moments "
        "to pose, without pixel noise. MAE per element in mm and deg.",
        "",
        head,
        "|" + "---|" * (len(POSE_NAMES) + 3),
    ]
    for act, (tab, s) in rows.items():
        cells = " | ".join(f"{tab['mae'][k]:.3g}" for k in POSE_NAMES)
        lines.append(f"| {act} | {tab['average_scaled_mae']:.3g} | {cells} | {s:.0f} |")
    r, q = rows["relu"][0]["average_scaled_mae"], rows["silu"][0]["average_scaled_mae"]
    lines += ["", f"SiLU's error is {r / q:.1f} times lower than ReLU's at the same epochs "
              "(a piecewise-linear network fits a smooth map more coarsely), which is why "
              "the `ours` preset and `train pipeline` use SiLU.", ""]  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "dnn_activation.md")
    ap.add_argument("--epochs", type=int, default=20)
    a = ap.parse_args(argv)
    if a.epochs < 1:
        ap.error(f"--epochs must be >= 1, got {a.epochs}")
    with tempfile.TemporaryDirectory() as tmp:
        text = markdown(run(a.epochs, Path(tmp)), a.epochs)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
