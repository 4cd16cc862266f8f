"""`make bench` in small: ``benchmarks/run_all.py --quick`` runs every bench and writes a
well-formed ``bench.json``. Only the file's structure is checked, never a speed (speed targets
live in the benchmarks)."""

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIELDS = {
    "bench",
    "name",
    "value",
    "unit",
    "baseline",
    "baseline_value",
    "better",
    "ratio",
    "gain",
    "target",
    "target_ratio",
    "meets_target",
    "thesis",
    "readme",
    "note",
}


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def test_run_all_quick_writes_bench_json(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run_all.py"), "--quick", "--out", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    doc = json.loads(out.read_text())
    assert doc["schema"] == 1 and doc["quick"] is True and _finite(doc["wall_s"])
    mach = doc["machine"]
    assert mach["cpu_count"] >= 1 and mach["python"] and mach["numpy"]
    benches = {p.stem for p in (ROOT / "benchmarks").glob("bench_*.py")}
    assert set(doc["benches"]) == benches
    for name, b in doc["benches"].items():
        assert b["error"] is None, (name, b["error"])
        assert b["figures"] >= 1, name
    figs = doc["figures"]
    assert len({(f["bench"], f["name"]) for f in figs}) == len(figs)  # names unique
    for f in figs:
        where = f"{f.get('bench')}:{f.get('name')}"
        assert set(f) == FIELDS, where
        assert f["bench"] in benches and f["name"] and f["unit"] is not None, where
        assert _finite(f["value"]) and _finite(f["baseline_value"]), where
        assert f["baseline"] and f["baseline_value"] != 0, where
        assert _finite(f["ratio"]) and f["ratio"] > 0, where
        assert math.isclose(f["ratio"], f["value"] / f["baseline_value"], rel_tol=1e-12), where
        assert f["better"] in ("lower", "higher") and _finite(f["gain"]), where
        assert f["target"] is None or _finite(f["target"]), where
        assert f["meets_target"] in (None, True, False), where
    # the figures the README's Results table quotes are all there
    readme_backed = {f["name"] for f in figs if f["readme"]}
    for name in (
        "polygons_features_L",
        "mask_moments_720p",
        "pipeline_720p_full_frame",
        "render_pipeline_640_clean",
        "dataset_bytes_per_sample",
        "servo_render_denso",
        "live_frame_to_datagram_liu",
        "dnn_feature_set_measure",
        "dnn_scaled_mae_refined",
        "function_500_epochs_projected",
        "ik_median",
    ):
        assert name in readme_backed, name
