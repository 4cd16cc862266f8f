"""Behaviour pins of data-set generation across refactors.

The figures below were computed by the code as it stood before the house redesign (commit
5e17478), with `momentvs dataset generate` and the same arguments: a refactor must give the
same samples. The byte-for-byte check of the whole file holds where the numerical libraries
are the ones the pin was made with (numpy 2.4.6, numba 0.68.1) on the kind of CPU it was made
on (tests/pins.py); elsewhere the values are compared to 1e-12.

``render_realistic_coverage`` was pinned again when the coverage image's colours became affine
models (figures/coverage_colour.py): its moments moved by design (m00 sum 9.5805 -> 9.5787), on
an AMD EPYC (:data:`PIN_CPU`).
"""

import hashlib

import numba
import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app

from .pins import PINNING_CPU, cpu_vendor

PINS = {
    "exact": (
        ["--n", "3000", "--seed", "7", "--exact"],
        dict(n=3000, valid=3000, m00_sum=132.87943727303062, row=3,
             m=(0.018742327701042123, 0.0002823952301944013, -6.633178041353362e-06),
             area_px_sum=49687799.32589401, source="exact", profile="none"),
        "cec6f144d3a2d612d026647f2c520a1f584d97507f95a2ef6d672b24abf31474",
    ),
    "render_clean": (
        ["--n", "300", "--seed", "3", "--render", "--profile", "clean", "--moments", "binary"],
        dict(n=300, valid=300, m00_sum=12.591067496223362, row=3,
             m=(0.04937268714286228, 0.0020721637065869328, -4.805558147455139e-05),
             area_px_sum=4631376.5, source="render", profile="clean"),
        "43b53532a3397eea05d572080e539451fe5cf35267fe623a7f6c60be348dfbe1",
    ),
    "render_realistic_coverage": (
        ["--n", "200", "--seed", "4", "--render", "--profile", "realistic", "--moments",
         "coverage"],
        dict(n=200, valid=200, m00_sum=9.578675984569195, row=3,
             m=(0.05012658451607822, 0.0005146825168968483, 2.6360566275381734e-05),
             area_px_sum=3525521.0, source="render", profile="realistic"),
        "5168f0c9783ce1b8a55df0b5f47c864886178bb9393c984083a68fd280e5d9c0",
    ),
}  # fmt: skip
#: The CPU vendor a pin was made on, where it is not the pinning CPU of tests/pins.py.
PIN_CPU = {"render_realistic_coverage": "AuthenticAMD"}
SAME_LIBRARIES = np.__version__ == "2.4.6" and numba.__version__ == "0.68.1"


def same_platform(name: str) -> bool:
    """Whether the file's bytes of pin ``name`` can be compared: the libraries and the CPU are
    those it was made with (tests/pins.py)."""
    if not SAME_LIBRARIES:
        return False
    return cpu_vendor() == PIN_CPU[name] if name in PIN_CPU else PINNING_CPU


@pytest.mark.parametrize("name", list(PINS))
def test_generated_data_set_equals_the_pinned_one(name, tmp_path):
    args, want, sha = PINS[name]
    out = tmp_path / f"{name}.npz"
    r = CliRunner().invoke(app, ["dataset", "generate", *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = np.load(out, allow_pickle=False)
    v = d["valid"]
    assert (len(v), int(v.sum())) == (want["n"], want["valid"])
    assert str(d["source"]) == want["source"] and str(d["profile"]) == want["profile"]
    np.testing.assert_allclose(np.nansum(d["m"][v][:, 0, 0]), want["m00_sum"], rtol=1e-12)
    np.testing.assert_allclose(d["area_px"][v].sum(), want["area_px_sum"], rtol=1e-12)
    i = int(np.flatnonzero(v)[want["row"]])
    m = d["m"][i]
    np.testing.assert_allclose((m[0, 0], m[1, 0], m[2, 1]), want["m"], rtol=1e-12)
    if same_platform(name):
        assert hashlib.sha256(out.read_bytes()).hexdigest() == sha
