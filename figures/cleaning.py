"""README's cleaning figures, regenerated: what `dataset clean` (thesis 3.4.1) removes from
clean data sets, whether the kept poses keep their distribution (two-sample KS test per pose
coordinate), and how many planted gross outliers it catches.

    python figures/cleaning.py [--out docs/cleaning.md]

About a minute on 2 cores; `make figures` runs it.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from scipy.stats import ks_2samp

from momentvs.datasets.clean import clean
from momentvs.datasets.generate import generate
from momentvs.datasets.outliers import KINDS, catch_rates, inject_gross_outliers
from momentvs.datasets.store import load_dataset

SETS = {  # name -> generate() arguments
    "exact, 100,000 samples (seed 11)": dict(n=100_000, seed=11, mode="exact"),
    "rendered realistic, 20,000 samples (seed 12)": dict(n=20_000, seed=12, mode="render"),
}
POSE = ("x", "y", "z", "rx", "ry", "rz")
PLANTED = 100  # of each kind


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/cleaning.md"))
    args = ap.parse_args(argv)
    lines = [
        "# Cleaning (`make figures`: figures/cleaning.py)",
        "",
        "`dataset clean` with the thesis' parameters (IQR 1.5, DBSCAN MinPts 4, eps 1, a sample "
        "removed when both flag it).",
        "",
        "| data set | removed | smallest KS p-value of the kept poses | "
        + " | ".join(f"{k} caught ({PLANTED} planted)" for k in KINDS)
        + " |",
        "|---" * (3 + len(KINDS)) + "|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw in SETS.items():
            path = Path(tmp) / "set.npz"
            generate(path, kw.pop("n"), workers=2, **kw)
            ds = load_dataset(path)
            kept, rep, _ = clean(ds, n_jobs=-1)
            p = min(ks_2samp(kept["pose"][:, j], ds["pose"][:, j]).pvalue for j in range(6))
            planted, kind = inject_gross_outliers(ds, PLANTED)
            _, _, removed = clean(planted, n_jobs=-1)
            caught = catch_rates(removed, kind)
            lines.append(
                f"| {name} | {rep.removed} ({100 * rep.removed / rep.n_tested:.2f} %) | {p:.4f} | "
                + " | ".join(f"{100 * caught[k]:.0f} %" for k in KINDS)
                + " |"
            )
            path.unlink()
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
