"""``momentvs robot``: forward and inverse kinematics of the simulated Denso VP6242.

Poses are the camera pose in the world frame (target table plane z = 0; see
``momentvs.robot.models``), printed as the thesis prints them: x, y, z in mm, rx, ry, rz in
degrees with R = Rx(rx) Ry(ry) Rz(rz). Joint angles are in degrees.
"""

from __future__ import annotations

import json
import math

import numpy as np
import typer

from momentvs.cli.common import numbers, sub_app
from momentvs.geometry import pose_from_thesis, pose_to_thesis
from momentvs.robot import pose_error_of, solve_ik, vp6242

robot_app = sub_app(
    "Kinematics of the Denso VP6242 with its camera (poses in mm/deg, joints in deg)."
)


@robot_app.command()
def fk(
    q: str = typer.Option(
        ..., "--q", parser=numbers("--q", 6), help="six joint angles q1,...,q6 in degrees"
    ),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
):
    """Camera pose (x, y, z mm; rx, ry, rz deg) for joint angles in degrees.

    Exit code 2 on bad input; joints outside the limits are reported (not clamped).
    """
    robot = vp6242()
    q_rad = np.radians(q)
    pose = pose_to_thesis(robot.fkine(q_rad))
    inside = bool(robot.within_limits(q_rad))
    if as_json:
        names = ("x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg")
        out = dict(zip(names, (float(v) for v in pose), strict=True))
        out["within_limits"] = inside
        typer.echo(json.dumps(out))
    else:
        typer.echo("x,y,z (mm), rx,ry,rz (deg): " + ", ".join(f"{v:.3f}" for v in pose))
        if not inside:
            typer.echo("warning: joint angles outside the joint limits")


@robot_app.command()
def ik(
    pose: str = typer.Option(
        ..., "--pose", parser=numbers("--pose", 6), help="camera pose x,y,z (mm),rx,ry,rz (deg)"
    ),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
):
    """Joint angles (deg) for a camera pose, within the joint limits.

    With --json prints {"reachable", "q_deg", "error_mm", "error_deg"} (errors of FK(q)
    against the pose) and exits 0 whether or not the pose is reachable. Without --json an
    unreachable pose prints a message and exits 1. Bad input exits 2.
    """
    T = pose_from_thesis(*pose)
    robot = vp6242()
    res = solve_ik(robot, T)
    _, em, er = pose_error_of(robot, T, res.q)
    q_deg = [float(v) for v in np.degrees(res.q)]
    if as_json:
        out = {"reachable": bool(res.reachable), "q_deg": q_deg,
               "error_mm": em * 1e3, "error_deg": math.degrees(er)}  # fmt: skip
        typer.echo(json.dumps(out))
        return
    if not res.reachable:
        typer.echo(
            f"unreachable within the joint limits: best residual {em * 1e3:.3g} mm, "
            f"{math.degrees(er):.3g} deg",
            err=True,
        )
        raise typer.Exit(code=1)
    typer.echo("q (deg): " + ", ".join(f"{v:.4f}" for v in q_deg))
