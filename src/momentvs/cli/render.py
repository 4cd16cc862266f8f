"""``momentvs render``: one simulated RGB frame of a target, written as an image (thesis 3.2).

:func:`render_command` is a typer command; ``momentvs.cli`` registers it. The pose is the
camera's in the robot base frame as the thesis prints it (mm, degrees, R = Rx Ry Rz), with the
target on the table at (307.5 mm, 0, 0).
"""

from __future__ import annotations

from pathlib import Path

import typer

from momentvs.cli.common import numbers, seed_option
from momentvs.errors import InputError

__all__ = ["render_command"]


def render_command(
    pose: str = typer.Option(
        ...,
        "--pose",
        parser=numbers("--pose", 6),
        help="Camera pose in the base frame: x,y,z,rx,ry,rz (mm, degrees).",
    ),
    camera: str = typer.Option("d415-640x480", "--camera", help="Camera preset."),
    target: str = typer.Option("pin", "--target", help="Shipped target name or a JSON file."),
    profile: str = typer.Option("realistic", "--profile", help="realistic (default) or clean."),
    seed: int | None = seed_option(None, "Seed of the realistic profile (>= 0; default: random)."),
    output: Path = typer.Option(..., "-o", "--output", help="Image file to write (.png)."),
) -> None:
    """Render one RGB frame of the target seen from a camera pose and write it to a file."""
    import cv2

    from momentvs.geometry import pose_from_thesis
    from momentvs.sim.render import Renderer

    renderer = Renderer(target=target, intrinsics=camera, profile=profile, seed=seed)
    frame = renderer.render(camera_pose=pose_from_thesis(*pose))
    if output.suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm"):
        raise InputError(f"-o needs an image file name (.png, .jpg, ...), got {str(output)!r}")
    if not output.parent.exists():
        raise InputError(f"output folder does not exist: {output.parent}")
    if not cv2.imwrite(str(output), frame[:, :, ::-1]):
        raise InputError(f"could not write {output}")
    h, w = frame.shape[:2]
    typer.echo(f"wrote {output} ({w}x{h}, target {renderer.target.name}, {renderer.profile.name})")
