"""The `momentvs` command line: features of masks and polygons, JSON shape, clear errors."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs import (
    FEATURE_NAMES,
    __version__,
    camera_preset,
    compute_features,
    mask_moments,
    polygon_moments,
)
from momentvs.cli import app

from .shapes import random_star_polygons, rasterize

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, list(args), catch_exceptions=False)


def test_version_and_help_on_every_command():
    result = invoke("--version")
    assert result.exit_code == 0 and __version__ in result.stdout
    for cmd in ([], ["features"], ["demo"], ["robot"], ["robot", "fk"], ["robot", "ik"]):
        result = invoke(*cmd, "--help")
        assert result.exit_code == 0, cmd
        assert "Usage" in result.stdout


@pytest.fixture
def polygon_file(tmp_path):
    polys = random_star_polygons(2, 9, seed=5, radius=(0.03, 0.08))
    doc = {
        "polygons": [
            {"vertices": polys[0].tolist(), "plane": [0.2, -0.4, 3.0]},
            {"vertices": polys[1].tolist()},
        ]
    }
    path = tmp_path / "polys.json"
    path.write_text(json.dumps(doc))
    return path, polys


def test_features_json_of_polygons_matches_the_library_at_full_precision(polygon_file):
    path, polys = polygon_file
    result = invoke("features", "--polygons", str(path), "--json", "--a-star", "0.01")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert len(doc["results"]) == 2
    for res, poly, plane in zip(doc["results"], polys, ([0.2, -0.4, 3.0], [0, 0, 1]), strict=True):
        assert set(res) == {"plane", "moments", "features", "interaction"}
        M = polygon_moments(poly)
        F = compute_features(M, plane, a_star=0.01)
        assert res["moments"]["m00"] == float(M.m00)
        assert res["moments"]["mu21"] == float(M.mu[2, 1])
        assert set(res["features"]) == set(FEATURE_NAMES)
        for name in FEATURE_NAMES:
            assert res["features"][name] == float(F[name].value)
            assert res["interaction"][name] == [float(x) for x in F[name].L]


def test_features_of_a_mask_png_with_a_camera_preset(tmp_path):
    intr = camera_preset("d415-640x480")
    (poly,) = random_star_polygons(1, 11, seed=6, radius=(40, 80))
    mask = rasterize(poly + [300, 250], 640, 480)
    path = tmp_path / "mask.png"
    cv2.imwrite(str(path), mask.astype(np.uint8) * 255)
    result = invoke("features", str(path), "--camera", "d415-640x480", "--json", "--names", "xg,a")
    assert result.exit_code == 0, result.stderr
    res = json.loads(result.stdout)["results"][0]
    M = mask_moments(mask, intr)
    assert res["features"] == {"xg": float(M.xg), "a": float(M.m00)}
    # the same with explicit intrinsics and a plane
    result = invoke(
        "features", str(path), "--intrinsics", "612.4,610.6,314.3,237.8", "--plane", "0,0,2"
    )
    assert result.exit_code == 0 and "alpha" in result.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["--polygons", "missing.json"], "cannot read"),
        (["--polygons", "{bad}"], "not valid JSON"),
        (["--polygons", "{shape}"], "expected"),
        (["--polygons", "{bowtie}"], "polygon 0: self-intersecting"),
        (["--polygons", "{two}"], "polygon 0: needs at least 3 vertices"),
        (["{mask}"], "needs camera intrinsics"),
        (["{mask}", "--camera", "d999"], "unknown camera preset"),
        (["{mask}", "--intrinsics", "1,2,3"], "four numbers"),
        (["{mask}", "--camera", "d415-640x480", "--plane", "0,0"], "--plane must be 3"),
        (["{empty}", "--camera", "d415-640x480"], "empty mask"),
        (["{notimage}", "--camera", "d415-640x480"], "cannot read"),
        ([], "exactly one"),
        (["--polygons", "{ok}", "--names", "xg,nope"], "unknown feature 'nope'"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, args, message):
    files = {
        "bad": "{not json",
        "shape": json.dumps({"polys": []}),
        "bowtie": json.dumps({"polygons": [{"vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}),
        "two": json.dumps({"polygons": [{"vertices": [[0, 0], [1, 1]]}]}),
        "ok": json.dumps({"polygons": [{"vertices": [[0, 0], [1, 0], [0, 1]]}]}),
    }
    paths = {}
    for key, text in files.items():
        paths[key] = tmp_path / f"{key}.json"
        paths[key].write_text(text)
    mask = np.zeros((48, 64), np.uint8)
    mask[10:20, 10:30] = 255
    paths["mask"] = tmp_path / "mask.png"
    cv2.imwrite(str(paths["mask"]), mask)
    paths["empty"] = tmp_path / "empty.png"
    cv2.imwrite(str(paths["empty"]), mask * 0)
    paths["notimage"] = tmp_path / "notimage.png"
    paths["notimage"].write_text("hello")
    args = [a.format(**paths) if "{" in a else a for a in args]
    result = runner.invoke(app, ["features", *args])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "Traceback" not in result.output


def test_installed_entry_point_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "momentvs.cli", "--version"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and __version__ in proc.stdout
    proc = subprocess.run(
        [sys.executable, "-m", "momentvs.cli", "features", "--polygons", "/nonexistent.json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_demo_runs_and_reports_the_finite_difference_check(monkeypatch, tmp_path):
    import cv2

    import momentvs.cli.demo as demo

    monkeypatch.setattr(demo, "DEMO_DURATION_S", 1.0)  # the comparison itself: a short run
    monkeypatch.setattr(demo, "DEMO_POSES", ("A",))
    monkeypatch.chdir(tmp_path)
    result = invoke("demo")
    assert result.exit_code == 0
    out = " ".join(result.stdout.split())  # rich may wrap long lines
    assert "pose A" in out and "finite differences" in out
    assert "liu vs dnn" in out and "thesis Liu" in out and "thesis DNN" in out
    assert "thesis DNN" in out and "mm/s" in out and "rad/s" in out  # the units column
    for m in demo.DEMO_METHODS:  # a line a run: final error and stop reason in words
        assert f"{m} from A: " in out
    assert out.count("ran the full 1 s") == 2 and out.count("final error ") == 2
    # the video of the dnn run from A in the current folder: one frame every few steps (1 s
    # at 30 Hz: 31 log rows) and the last
    e = demo.DEMO_VIDEO_EVERY
    frames = len(range(0, 31, e)) + (30 % e != 0)
    cap = cv2.VideoCapture(str(tmp_path / "demo_dnn_A.mp4"))
    assert cap.isOpened() and abs(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) - frames) <= 1
    assert "wrote demo_dnn_A.mp4" in out


def test_demo_video_options(monkeypatch, tmp_path):
    import momentvs.cli.demo as demo
    from momentvs.cli.common import sub_app

    # the command as `momentvs demo` will register it (app.command("demo")(demo_command))
    calls = []
    monkeypatch.setattr(demo, "run_demo", lambda video: calls.append(video))
    cmd = sub_app("demo")
    cmd.command("demo")(demo.demo_command)
    cmd.command("other")(lambda: None)

    def run(*args):
        return runner.invoke(cmd, ["demo", *map(str, args)])

    assert run("--no-video").exit_code == 0 and calls == [None]
    assert run("--video", tmp_path / "d.mp4").exit_code == 0 and calls[-1] == tmp_path / "d.mp4"
    assert run().exit_code == 0 and calls[-1] == demo.DEMO_VIDEO
    for bad in ("d.avi", "missing/d.mp4"):
        r = run("--video", tmp_path / bad)
        assert r.exit_code == 2 and len(calls) == 3
        assert r.output.strip().startswith("error:") and len(r.output.strip().splitlines()) == 1


def test_importing_the_core_does_not_import_torch_or_cv2():
    code = (
        "import sys, momentvs, momentvs.features, momentvs.interaction; "
        "print('torch' in sys.modules, 'cv2' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.split() == ["False", "False"]


def test_features_of_a_rendered_rgb_frame_use_the_image_pipeline(tmp_path):
    from momentvs.geometry import pose_from_thesis
    from momentvs.sim.render import Renderer
    from momentvs.sim.truth import camera_from_target, exact_moments

    T_base_cam = pose_from_thesis(314.05, 37.05, 413.32, 166.21, -11.40, -16.25)  # pose A
    rgb = Renderer("pin", "d415-640x480").render(camera_pose=T_base_cam)
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    result = invoke("features", str(path), "--camera", "d415-640x480", "--json")
    assert result.exit_code == 0, result.stderr
    moments = json.loads(result.stdout)["results"][0]["moments"]
    exact = exact_moments(camera_from_target(T_base_cam), "pin").moments
    intr = camera_preset("d415-640x480")
    assert moments["m00"] == pytest.approx(float(exact.m00), rel=5e-3)
    assert abs(moments["m10"] / moments["m00"] - float(exact.xg)) * intr.fx < 0.1
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((480, 640, 3), np.uint8) + [0, 0, 90])
    result = runner.invoke(app, ["features", str(black), "--camera", "d415-640x480"])
    assert result.exit_code == 2 and "no usable target" in result.stderr


def test_features_says_which_plane_its_interaction_matrices_use(tmp_path):
    """Without --plane, L is that of a plane 1 m away: the table says so; --json carries it.
    At Z = 0.3 m, L(xg, vx) = -1/Z = -3.33 (eq. 2.37 at A = B = 0)."""
    mask = np.zeros((480, 640), np.uint8)
    cv2.circle(mask, (320, 240), 40, 255, -1)
    path = tmp_path / "disc.png"
    cv2.imwrite(str(path), mask)
    base = ["features", str(path), "--camera", "d415-640x480", "--names", "xg"]
    r = runner.invoke(app, base)
    assert r.exit_code == 0 and "Z = 1 m" in r.output and "the default --plane" in r.output
    r = runner.invoke(app, [*base, "--plane", "0,0,3.3333333333", "--json"])
    res = json.loads(r.output)["results"][0]
    assert res["plane"] == [0.0, 0.0, 3.3333333333]
    assert res["interaction"]["xg"][0] == pytest.approx(-3.3333333333)
    r = runner.invoke(app, [*base, "--plane", "0,0,3.3333333333"])
    assert "Z = 0.3 m" in r.output and "the default" not in r.output


@pytest.mark.parametrize(
    "text, message",
    [
        ('{"polygons": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
        ('{"polygons": [{"vertices": [[0, 0], [1, 0], [0, 1]], "plane": [0, 0, '
         + "1" * 5000 + "]}]}", "unreadable number"),
        ('{"polygons": [{"vertices": [[0, 0], [1e200, 0], [0, 1e200]]}]}', "moments overflow"),
        ('{"polygons": [{"vertices": [[0, 0], [0.1, 0], [0, 0.1]], "plane": [0, 0, 0]}]}',
         "behind the camera or at infinity"),
        ('{"polygons": [{"vertices": [[0, 0], [0.1, 0], [0, 0.1]], "plane": [0, 0, -1]}]}',
         "gives 1/Z = -1"),
    ],
)  # fmt: skip
def test_hostile_polygon_files_exit_2_with_one_line(tmp_path, text, message):
    path = tmp_path / "polys.json"
    path.write_text(text)
    r = runner.invoke(app, ["features", "--polygons", str(path)])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr


def test_negative_seed_is_refused_on_one_line(tmp_path):
    for args in (
        ["render", "--pose", "307.5,0,300,180,0,0", "-o", str(tmp_path / "f.png"), "--seed", "-1"],
        ["dataset", "generate", "--n", "10", "--out", str(tmp_path / "d.npz"), "--seed", "-3"],
    ):
        r = runner.invoke(app, args)
        assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
        assert r.stderr.startswith("error: ") and "--seed" in r.stderr
    assert not (tmp_path / "d.npz").exists() and not list(tmp_path.iterdir())
