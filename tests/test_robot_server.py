"""The simulated Denso controller behind UDP (thesis 3.3.3): validation, watchdog, CLI.

Loopback only; every server is shut down, every socket closed, every wait bounded.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.io.robot_server import RobotServer, initial_joints
from momentvs.io.udp import Kind, StateLayout, UDPLink, pack_framed, pack_raw
from momentvs.robot import vp6242

from .procs import cli

MODEL = vp6242()
Q_A = initial_joints(MODEL, "A")


def wait_for(cond, timeout=3.0, step=0.005):
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


def recv_state(link, timeout=1.0):
    msg = link.recv(timeout)
    assert msg is not None, "no state from the server"
    return msg[0].values


@pytest.fixture
def server():
    srv = RobotServer(q0=Q_A, speed=10.0, watchdog_s=0.2, log=lambda m: None).start()
    yield srv
    srv.shutdown()


@pytest.fixture
def client(server):
    link = UDPLink(remote=server.address, recv_count=12)
    yield link
    link.close()


def test_joint_command_moves_arm_and_state_comes_back(server, client):
    q0 = server.arm.q.copy()
    qd = np.radians([5.0, 0, 0, 0, 0, -5.0])
    for _ in range(20):
        client.send(qd)
        v = recv_state(client)
        time.sleep(0.005)
    t, q, qd_rep = StateLayout("q,qd").unpack(v)
    assert t is None and q.shape == (6,)
    moved = q - q0
    assert moved[0] > 0 and moved[5] < 0 and np.allclose(moved[1:5], 0, atol=1e-9)
    assert np.all(np.isfinite(qd_rep))
    st = server.stats()
    assert st["commands"] == 20 and st["rejected_total"] == 0 and st["replies"] >= 20


def test_bad_datagrams_rejected_counted_server_keeps_running(server, client):
    bad = [
        b"\x00" * 7,  # size
        pack_raw(np.zeros(7)),  # size (wrong count)
        b"\x00" * 4096,  # oversized
        pack_raw([0, 0, np.nan, 0, 0, 0]),  # NaN
        pack_raw([np.inf, 0, 0, 0, 0, 0]),  # inf
        pack_raw([0, 0, 10.0, 0, 0, 0]),  # 10 rad/s: over the joint rate limit
    ]
    for data in bad:
        client.send_bytes(data)
    client.send(np.zeros(6))  # a valid one still gets an answer
    recv_state(client)
    assert wait_for(lambda: server.stats()["rejected_total"] == 6)
    st = server.stats()
    assert st["rejected"] == {"size": 2, "oversized": 1, "non_finite": 2, "limit": 1}
    assert st["commands"] == 1
    assert server._thread.is_alive()


def test_watchdog_zeroes_velocity_when_commands_stop(server, client):
    client.send(np.radians([20.0, 0, 0, 0, 0, 0]))
    recv_state(client)
    assert server.moving
    # 0.2 simulated s = 20 ms wall at speed 10; allow scheduling slack
    assert wait_for(lambda: server.watchdog_trips == 1, timeout=2.0)
    assert not server.moving
    assert wait_for(lambda: abs(server.arm.qd[0]) < 1e-4, timeout=2.0)  # the drive has stopped
    q1 = server.arm.q.copy()
    time.sleep(0.05)
    np.testing.assert_allclose(server.arm.q, q1, atol=1e-5)


def test_framed_server_checks_crc_kind_and_sequence():
    with RobotServer(q0=Q_A, framed=True, speed=10.0, log=lambda m: None).start() as srv:
        with UDPLink(remote=srv.address, framed=True, recv_count=12) as link:
            link.send(np.zeros(6), Kind.JOINT_VELOCITY)
            recv_state(link)
            good = pack_framed(Kind.JOINT_VELOCITY, 5, 0.0, np.zeros(6))
            corrupt = bytearray(good)
            corrupt[22] ^= 0xFF
            link.send_bytes(bytes(corrupt))
            link.send_bytes(good)  # seq 5 after 0: 4 lost
            recv_state(link)
            link.send_bytes(pack_framed(Kind.POSE, 6, 0.0, np.zeros(6)))  # wrong kind
            link.send_bytes(pack_raw(np.zeros(6)))  # raw to a framed server: bad magic
            link.send_bytes(good)  # duplicate
            assert wait_for(lambda: srv.stats()["duplicates"] == 1)
            st = srv.stats()
            assert st["rejected"] == {"crc": 1, "kind": 1, "magic": 1}
            assert st["lost"] == 4 and st["commands"] == 2


def test_cartesian_and_pose_commands():
    with RobotServer(q0=Q_A, command="cartesian", speed=10.0, log=lambda m: None).start() as srv:
        with UDPLink(remote=srv.address, recv_count=12) as link:
            z0 = MODEL.fkine(srv.arm.q)[:3, 3]
            for _ in range(15):
                link.send([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])  # 5 cm/s along the optical axis
                recv_state(link)
                time.sleep(0.005)
            T = MODEL.fkine(srv.arm.q)
            moved = T[:3, 3] - z0
            assert moved @ T[:3, 2] > 0.002  # forwards along the camera z
            link.send([1.0, 0, 0, 0, 0, 0])  # 1 m/s: over the Cartesian limit
            link.send([0.0] * 6)
            recv_state(link)
            assert wait_for(lambda: srv.stats()["rejected"].get("limit") == 1)
    from momentvs.geometry import matrix_to_pose

    target = MODEL.fkine(initial_joints(MODEL, "B"))
    with RobotServer(q0=Q_A, command="pose", speed=10.0, watchdog_s=5.0,
                     log=lambda m: None).start() as srv:  # fmt: skip
        with UDPLink(remote=srv.address, recv_count=12) as link:
            link.send(matrix_to_pose(target))
            recv_state(link)
            link.send([5.0, 0, 0, 0, 0, 0])  # 5 m away: out of reach
            err = lambda: np.linalg.norm(MODEL.fkine(srv.arm.q)[:3, 3] - target[:3, 3])  # noqa: E731
            assert wait_for(lambda: err() < 1e-3, timeout=3.0)
            assert srv.stats()["rejected"] == {"limit": 1}


def test_initial_joints_and_bad_options():
    np.testing.assert_allclose(MODEL.fkine(Q_A)[:3, 3], [0.31405, 0.03705, 0.41332], atol=1e-4)
    with pytest.raises(InputError, match="unknown --pose"):
        initial_joints(MODEL, "Z")
    with pytest.raises(InputError, match="outside the limits"):
        initial_joints(MODEL, q0_deg=[0, 0, 0, 0, 0, 0])  # J3 must be in [19, 160]
    with pytest.raises(InputError):
        RobotServer(command="torque")
    with pytest.raises(InputError):
        RobotServer(speed=0)


def _start_cli_server(*args):
    proc = subprocess.Popen(
        cli("robot-server", "--listen", "127.0.0.1:0", *args),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    line = proc.stderr.readline()  # "robot-server: listening on udp://127.0.0.1:PORT ..."
    m = re.search(r"udp://127\.0\.0\.1:(\d+)", line)
    assert m, line
    return proc, int(m.group(1))


def test_cli_robot_server_duration_and_ctrl_c_exit_cleanly():
    proc, port = _start_cli_server("--speed", "5", "--pose", "A", "--duration", "1.5", "--json")
    try:
        with UDPLink(remote=("127.0.0.1", port), recv_count=12) as link:
            link.send(np.zeros(6))
            recv_state(link, 2.0)
            link.send_bytes(b"garbage")
            time.sleep(0.05)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    stats = json.loads(out)
    assert stats["commands"] == 1 and stats["rejected"] == {"size": 1}
    assert "rejected datagram (size" in err
    proc, port = _start_cli_server()
    try:
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "stopped at" in err and "Traceback" not in err


def test_cli_robot_server_bad_option_exits_2():
    r = subprocess.run(cli("robot-server", "--listen", "127.0.0.1:0", "--pose", "Q"),
                       capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 2 and r.stderr.startswith("error: unknown --pose")
