"""Bad input a careful user would try: exit 2 with one line naming the problem, checked
before any long work, and no secret echoed."""

import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app
from momentvs.errors import InputError
from momentvs.learn.dnn.model import DEFAULT_MODEL_DIR, load_model
from momentvs.learn.dnn.tune import redact_url

runner = CliRunner()


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "d.npz"
    r = runner.invoke(app, ["dataset", "generate", "--n", "300", "--exact", "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out


def _one_line_error(r, *words):
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.mark.parametrize(
    "args",
    [
        ["dataset", "info", "{data}", "--plot", "{tmp}/missing/hist.png"],
        ["evaluate", "dnn", "--data", "{data}", "--plot", "{tmp}/missing/avp.png"],
    ],
)
def test_plots_into_a_missing_folder_are_refused_before_the_work(tmp_path, small_set, args):
    args = [a.format(data=small_set, tmp=tmp_path) for a in args]
    _one_line_error(runner.invoke(app, args), "--plot", "does not exist")


def test_a_model_with_a_nan_weight_is_named_as_such(tmp_path):
    folder = tmp_path / "model"
    shutil.copytree(DEFAULT_MODEL_DIR, folder)
    with np.load(folder / "weights.npz") as z:
        w = {k: z[k].copy() for k in z.files}
    name = sorted(w)[0]
    w[name].flat[3] = np.nan
    np.savez(folder / "weights.npz", **w)
    with pytest.raises(InputError, match=f"weight '{name}' is not all finite"):
        load_model(folder)


def test_a_storage_password_is_never_echoed():
    url = "postgresql://bob:s3cret@db.invalid:5432/optuna"
    assert redact_url(url) == "postgresql://bob:***@db.invalid:5432/optuna"
    assert "s3cret" not in redact_url("FATAL: password s3cret for bob", url)
    assert redact_url("sqlite:///study.db") == "sqlite:///study.db"


def test_an_unwritable_numba_cache_falls_back_to_a_writable_one(tmp_path):
    import os
    import subprocess
    import sys

    from momentvs.compiled import configure_numba_cache

    env = {}  # a read-only install: the package's __pycache__ cannot be written
    chosen = configure_numba_cache(env, package_dir="/proc/momentvs-read-only")
    assert chosen and env["NUMBA_CACHE_DIR"] == chosen and os.access(chosen, os.W_OK)
    env = {"NUMBA_CACHE_DIR": str(tmp_path)}  # a writable setting is left alone
    assert configure_numba_cache(env) is None and env["NUMBA_CACHE_DIR"] == str(tmp_path)
    code = (
        "import os, numpy as np, momentvs\n"
        "from momentvs import compute_features, polygon_moments\n"
        "M = polygon_moments(np.array([[-0.05, -0.04], [0.06, -0.03], [0.04, 0.05]]), order=5)\n"
        "F = compute_features(M, (0.1, 0.0, 3.0))\n"
        "print(os.environ['NUMBA_CACHE_DIR'], F['alpha'].L.shape)\n"
    )
    bad = dict(os.environ, NUMBA_CACHE_DIR="/proc/momentvs-no-cache")
    proc = subprocess.run([sys.executable, "-c", code], env=bad, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "/proc/" not in proc.stdout and "(6,)" in proc.stdout


@pytest.mark.parametrize(
    "text, said",
    [
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ('{"format": "x", "n": ' + "7" * 5000 + "}", "unreadable number"),
        ("{", "not valid JSON"),
    ],
)
def test_every_json_a_user_hands_in_is_read_by_one_careful_reader(tmp_path, text, said):
    """Targets, models, function models, tuned gains, thesis tables: one reader, one line."""
    from momentvs.experiments.tuned import load_tuned
    from momentvs.learn.function.io import load_model as load_function_model
    from momentvs.setup.reference import thesis_tables
    from momentvs.sim.targets import load_target

    path = tmp_path / "model" / "model.json"
    path.parent.mkdir()
    path.write_text(text)
    (path.parent / "weights.npz").write_bytes(b"")
    fconfig = tmp_path / "model" / "config.json"
    fconfig.write_text(text)
    for load, arg in ((load_target, path), (load_model, path.parent), (load_tuned, path),
                      (thesis_tables, path), (load_function_model, path.parent)):  # fmt: skip
        with pytest.raises(InputError, match=said):
            load(arg)


@pytest.mark.parametrize(
    "args, said",
    [
        (["tune", "gains", "--trials", "0"], "--trials"),
        (["tune", "gains", "--low", "nan"], "--low"),
        (["tune", "gains", "--low", "3"], "--low"),
        (["dataset", "generate", "--n", "10", "--out", "{tmp}/d.npz", "--chunk-size", "0"],
         "chunk size"),
        (["features", "{tmp}/disc.png", "--camera", "d415-640x480", "--a-star", "nan"], "a_star"),
    ],
)  # fmt: skip
def test_numeric_options_out_of_range_exit_2_with_one_line(tmp_path, args, said):
    import cv2

    disc = np.zeros((480, 640), np.uint8)
    cv2.circle(disc, (320, 240), 40, 255, -1)
    cv2.imwrite(str(tmp_path / "disc.png"), disc)
    args = [a.format(tmp=tmp_path) for a in args]
    _one_line_error(runner.invoke(app, args), said)
    assert not (tmp_path / "d.npz").exists()
