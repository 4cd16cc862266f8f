"""``dataset record`` through the hardware interface: UDP to ``robot-server`` (thesis 3.3, 3.4).

Loopback only: a simulated controller in a thread, the recorder on real UDP sockets with the
renderer as its camera. Every server is shut down and every socket closed; runs are short.
"""

from __future__ import annotations

import socket

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli.dataset import dataset_app
from momentvs.datasets.record import UDPRecordingRobot, record, udp_recorder
from momentvs.datasets.store import load_dataset
from momentvs.errors import InputError
from momentvs.geometry import invert
from momentvs.io.robot_server import RobotServer, initial_joints
from momentvs.moments import polygon_moments
from momentvs.robot import vp6242

from .test_live import _udp, wait

SPEED = 8.0
Q_A = initial_joints(vp6242(), "A")
WAIT = 4.0  # loop seconds (0.5 s wall): a loaded test host must not read as a robot fault


@pytest.fixture
def server():
    srv = RobotServer(q0=Q_A, speed=SPEED, watchdog_s=0.5, log=lambda m: None).start()
    yield srv
    srv.shutdown()


def _exact(ds, i):
    """Exact moments of the stored outline seen from the stored pose."""
    T = invert(ds["camera_pose"][i]) @ ds["target_pose"]
    pts = ds["outline"] @ T[:3, :2].T + T[:3, 3]
    return polygon_moments(pts[:, :2] / pts[:, 2:], order=5)


def test_record_over_udp_moves_the_arm_and_keeps_valid_frames(server):
    robot, pipe, sampler = udp_recorder(_udp(server), profile="clean", seed=2, speed=SPEED,
                                        state_timeout_s=WAIT)  # fmt: skip
    try:
        assert isinstance(robot, UDPRecordingRobot)
        ds, s = record(robot, pipe, sampler, 2, seed=2, max_steps=150)
    finally:
        robot.close()
    assert s.goals == 2 and s.kept == ds.n > 20 and s.frames == s.kept + sum(s.skipped.values())
    assert ds["valid"].all() and (ds["area_px"] > 500).all()
    assert set(np.unique(ds["segment"])) <= {0, 1}
    # the arm really moved, driven over the socket, and nothing was rejected
    travelled = np.linalg.norm(np.diff(ds["camera_pose"][:, :3, 3], axis=0), axis=1).sum()
    assert travelled > 0.02
    st = server.stats()
    assert st["commands"] >= s.frames and st["rejected_total"] == 0
    assert wait(lambda: not np.any(server.last_command))  # close() stopped the arm
    # moments measured on the frames agree with the exact moments of the recorded poses
    K = ds.intrinsics
    for i in np.linspace(0, ds.n - 1, 5).astype(int):
        mom = _exact(ds, i)
        assert ds["m"][i, 0, 0] == pytest.approx(mom.m[0, 0], rel=0.01)
        assert abs(ds["m"][i, 1, 0] / ds["m"][i, 0, 0] - mom.xg) * K.fx < 0.1
        assert abs(ds["m"][i, 0, 1] / ds["m"][i, 0, 0] - mom.yg) * K.fy < 0.1


def test_cli_record_udp_writes_a_loadable_file(server, tmp_path):
    out = tmp_path / "rec.npz"
    res = CliRunner().invoke(dataset_app, [
        "record", "--robot", _udp(server), "--goals", "1", "--out", str(out), "--seed", "4",
        "--profile", "clean", "--speed", str(SPEED), "--max-steps", "120",
        "--state-timeout", str(WAIT),
    ])  # fmt: skip
    assert res.exit_code == 0, res.output
    ds = load_dataset(out)
    assert ds.meta["source"] == "record" and ds.meta["profile"] == "clean"
    assert ds.n > 10 and "segment" in ds
    mom = _exact(ds, ds.n - 1)
    assert ds["m"][-1, 0, 0] == pytest.approx(mom.m[0, 0], rel=0.01)


def test_cli_record_bad_robot_and_silent_controller(tmp_path):
    runner = CliRunner()
    out = str(tmp_path / "x.npz")
    res = runner.invoke(dataset_app, ["record", "--robot", "tcp://x", "--goals", "1",
                                      "--out", out])  # fmt: skip
    assert res.exit_code == 2 and "unknown --robot" in res.output
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:  # a port nobody answers on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        res = runner.invoke(dataset_app, ["record", "--robot", f"udp://127.0.0.1:{port}",
                                          "--goals", "1", "--out", out,
                                          "--connect-timeout", "0.3"])  # fmt: skip
    assert res.exit_code == 2 and "no joint state" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_udp_recorder_needs_joint_commands(server):
    from momentvs.io.udp_robot import UDPRobot

    with UDPRobot(_udp(server), command="cartesian") as udp:
        with pytest.raises(InputError, match="joint commands"):
            UDPRecordingRobot(udp)
