"""README's Results table from a ``bench.json`` of ``make bench`` (benchmarks/run_all.py):
every figure beside the baseline measured in the same run, the gain over it and the target.

    python figures/bench_table.py [bench.json] [--out docs/bench.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _num(x, unit: str = "") -> str:
    if x is None:
        return ""
    a = abs(x)
    text = f"{x:,.0f}" if a >= 1000 else f"{x:.3g}"
    return f"{text} {unit}".strip()


def render(doc: dict) -> str:
    m = doc["machine"]
    lines = [
        "| figure | measured | baseline, same run | gain | target |",
        "|---|---|---|---|---|",
    ]
    for f in doc["figures"]:
        gain = f.get("gain")
        target = f.get("target")
        meets = f.get("meets_target")
        tgt = (
            "" if target is None else f"{_num(target, f['unit'])} ({'met' if meets else 'missed'})"
        )
        lines.append(
            f"| {f['name']} | {_num(f['value'], f['unit'])} | {f['baseline']}: "
            f"{_num(f['baseline_value'], f['unit'])} | "
            f"{'' if gain is None else f'{gain:.3g}x'} | {tgt} |"
        )
    load = [
        "?" if v is None else f"{v[0]:.1f}"
        for v in (m.get("load_average_start"), m.get("load_average"))
    ]
    lines += [
        "",
        f"Measured by `make bench` in {doc['wall_s']:.0f} s on {m.get('cpu_count')} cores "
        f"({m.get('cpu_model', 'cpu')}), load average {load[0]} at the start and {load[1]} at "
        f"the end; numpy {m.get('numpy')}, numba {m.get('numba')}, "
        f"OpenCV {m.get('opencv-python-headless')}. "
        "Gain: how many times better than the baseline (faster, smaller or more accurate).",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bench", type=Path, nargs="?", default=Path("bench.json"))
    ap.add_argument("--out", type=Path, default=Path("docs/bench.md"))
    args = ap.parse_args(argv)
    text = render(json.loads(args.bench.read_text()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
