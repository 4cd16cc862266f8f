"""The ``momentvs`` command line (typer)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import typer

from momentvs import __version__
from momentvs.camera import CAMERA_PRESETS, Intrinsics, camera_preset, parse_intrinsics
from momentvs.cli.common import name_list, numbers, sub_app
from momentvs.cli.dataset import dataset_app
from momentvs.cli.function import evaluate_function_command, train_function_command
from momentvs.cli.learn import evaluate_app, train_app, tune_dnn_command
from momentvs.cli.render import render_command
from momentvs.cli.robot import robot_app
from momentvs.cli.servo import compare_command, servo_app, tune_app
from momentvs.errors import InputError
from momentvs.features import EQUATIONS, FEATURE_NAMES, compute_features
from momentvs.io.robot_server import robot_server_command
from momentvs.moments import Moments, mask_moments, polygon_moments

app = sub_app(
    "momentvs: image-moment-based visual servoing (moments, interaction matrices, features)."
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"momentvs {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Show the version."
    ),
) -> None:
    """momentvs: image-moment-based visual servoing."""


def _finite_or_none(x: float):
    x = float(x)
    return x if math.isfinite(x) else None


def _result_json(moments: Moments, features: dict) -> dict:
    return {
        "moments": {k: _finite_or_none(v) for k, v in moments.as_dict().items()},
        "features": {k: _finite_or_none(f.v) for k, f in features.items()},
        "interaction": {k: [_finite_or_none(x) for x in f.L] for k, f in features.items()},
    }


def _load_polygons(path: Path) -> list[tuple[np.ndarray, tuple[float, float, float]]]:
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict) or not isinstance(data.get("polygons"), list):
        raise InputError(f'{path}: expected {{"polygons": [{{"vertices": [[x, y], ...]}}, ...]}}')
    if not data["polygons"]:
        raise InputError(f"{path}: the polygons list is empty")
    out = []
    for k, entry in enumerate(data["polygons"]):
        if not isinstance(entry, dict) or "vertices" not in entry:
            raise InputError(f'{path}: polygon {k} must be an object with "vertices"')
        try:
            verts = np.asarray(entry["vertices"], dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                f"{path}: polygon {k}: vertices must be [[x, y], ...] numbers"
            ) from None
        if verts.ndim != 2 or verts.shape[1] != 2:
            raise InputError(f"{path}: polygon {k}: vertices must be [[x, y], ...] pairs")
        plane = entry.get("plane", [0.0, 0.0, 1.0])
        try:
            plane_arr = np.asarray(plane, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{path}: polygon {k}: plane must be [A, B, C] numbers") from None
        if plane_arr.shape != (3,) or not np.all(np.isfinite(plane_arr)):
            raise InputError(f"{path}: polygon {k}: plane must be three finite numbers [A, B, C]")
        out.append((verts, tuple(plane_arr)))
    return out


def read_mask(path: Path) -> np.ndarray:
    """Read a PNG/JPEG binary mask; pixels brighter than mid-grey belong to the object."""
    import cv2

    if not path.is_file():
        raise InputError(f"image file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot read {path} as an image (PNG or JPEG expected)")
    if img.ndim == 3:
        colour = img[..., :3]
        if not (
            np.array_equal(colour[..., 0], colour[..., 1])
            and np.array_equal(colour[..., 1], colour[..., 2])
        ):
            return None  # an RGB frame, not a mask
        img = colour[..., 0]
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) / np.iinfo(img.dtype).max * 255).astype(np.uint8)
    return img > 127


def _image_moments(path: Path, intrinsics: Intrinsics, order: int) -> Moments:
    mask = read_mask(path)
    if mask is None:
        try:
            from momentvs.vision.pipeline import ImagePipeline
        except ImportError:
            raise InputError(f"{path} is a colour frame; only binary masks are supported") from None
        import cv2

        rgb = cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        result = ImagePipeline(intrinsics=intrinsics).process(rgb)
        if not result.valid:
            raise InputError(f"{path}: no usable target in the frame ({result.reason})")
        return result.moments
    if not mask.any():
        raise InputError(f"{path}: empty mask, no pixel belongs to the object")
    return mask_moments(mask, intrinsics, order=order)


def _print_table(index: int, label: str, moments: Moments, features: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=max(Console().width, 150))
    table = Table(title=f"[{index}] {label}", title_justify="left")
    table.add_column("feature")
    table.add_column("eq.")
    table.add_column("value", justify="right")
    for axis in ("vx", "vy", "vz", "wx", "wy", "wz"):
        table.add_column(f"L {axis}", justify="right")
    for name, f in features.items():
        table.add_row(name, EQUATIONS[name], f"{float(f.v): .6g}", *(f"{x: .4g}" for x in f.L))
    console.print(table)
    m = moments
    console.print(
        f"  m00={m.m00:.6g}  xg={m.xg:.6g}  yg={m.yg:.6g}  "
        f"mu20={m.mu[2, 0]:.6g}  mu11={m.mu[1, 1]:.6g}  mu02={m.mu[0, 2]:.6g}"
    )


@app.command("features")
def features_command(
    image: Path = typer.Argument(
        None, help="Binary mask (PNG/JPEG) or RGB frame.", show_default=False
    ),
    polygons: Path = typer.Option(
        None,
        "--polygons",
        help='JSON {"polygons": [{"vertices": [[x, y], ...], "plane": [A, B, C]}]}'
        " in normalized image coordinates.",
    ),
    intrinsics: str = typer.Option(None, "--intrinsics", help="fx,fy,cx,cy in pixels."),
    camera: str = typer.Option(
        None, "--camera", help=f"Camera preset: {', '.join(CAMERA_PRESETS)}."
    ),
    plane: str = typer.Option(
        "0,0,1",
        "--plane",
        parser=numbers("--plane", 3),
        help="A,B,C of 1/Z = A x + B y + C (eq. 2.29).",
    ),
    a_star: float = typer.Option(1.0, "--a-star", help="Desired area a* of an, xn, yn."),
    z_star: float = typer.Option(1.0, "--z-star", help="Desired depth Z* of an, xn, yn."),
    names: str = typer.Option(None, "--names", help="Comma-separated subset of features."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Moments, features and their interaction matrices of a mask, frame or polygons."""
    selected = FEATURE_NAMES if names is None else name_list(names)
    for n in selected:
        if n not in EQUATIONS:
            raise InputError(f"unknown feature {n!r}; known: {', '.join(FEATURE_NAMES)}")
    if (image is None) == (polygons is None):
        raise InputError("give either an IMAGE or --polygons FILE.json (exactly one)")
    inputs: list[tuple[str, Moments, tuple]] = []
    if polygons is not None:
        for k, (verts, pl) in enumerate(_load_polygons(polygons)):
            try:
                moments = polygon_moments(verts, order=5)
            except InputError as exc:
                raise InputError(
                    f"{polygons}: polygon {k}: {str(exc).split(': ', 1)[-1]}"
                ) from None
            inputs.append((f"{polygons} polygon {k}", moments, pl))
    else:
        if intrinsics is not None and camera is not None:
            raise InputError("give --intrinsics or --camera, not both")
        if intrinsics is None and camera is None:
            raise InputError(
                "an image needs camera intrinsics: --intrinsics fx,fy,cx,cy or --camera"
            )
        intr = parse_intrinsics(intrinsics) if intrinsics is not None else camera_preset(camera)
        pl = tuple(plane)
        inputs.append((str(image), _image_moments(image, intr, 5), pl))
    results = []
    for label, moments, pl in inputs:
        feats = compute_features(moments, pl, selected, a_star=a_star, z_star=z_star)
        results.append((label, moments, feats))
    if as_json:
        doc = {"results": [_result_json(m, f) for _, m, f in results]}
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
        return
    for k, (label, moments, feats) in enumerate(results):
        _print_table(k, label, moments, feats)


@app.command("demo")
def demo_command() -> None:
    """The main job on built-in defaults: features of the built-in target seen by the D415."""
    from momentvs.cli.demo import run_demo

    run_demo()


app.add_typer(robot_app, name="robot", help="Forward and inverse kinematics of the arm.")
app.command("render")(render_command)
app.add_typer(servo_app, name="servo")
app.command("compare")(compare_command)
app.add_typer(tune_app, name="tune")
tune_app.command("dnn")(tune_dnn_command)
train_app.command("function")(train_function_command)
evaluate_app.command("function")(evaluate_function_command)
app.add_typer(train_app, name="train")
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(dataset_app, name="dataset")
app.command("robot-server")(robot_server_command)
