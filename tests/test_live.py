"""``momentvs servo live`` over real UDP sockets to the simulated controller (thesis 3.3).

Loopback only. Every run is bounded (``--duration`` on the sped-up clock, subprocess
timeouts), every server shut down, every socket closed, every subprocess reaped.
"""

from __future__ import annotations

import json
import re
import select
import signal
import socket
import subprocess
import threading
from dataclasses import replace

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.experiments.live import LiveOptions, run_live
from momentvs.io.robot_server import RobotServer, initial_joints
from momentvs.robot import vp6242
from momentvs.servo.loop import Frame

from .procs import cli, reap
from .procs import wait as _wait

SPEED = 10.0
Q_A = initial_joints(vp6242(), "A")
# a generous state timeout (loop seconds): a loaded test host must not read as a robot fault
BASE = LiveOptions(camera="sim", method="pbvs", speed=SPEED, duration_s=8.0, status=False,
                   stop_converged_s=1.0, state_timeout_s=2.0)  # fmt: skip


@pytest.fixture
def server():
    srv = RobotServer(q0=Q_A, speed=SPEED, watchdog_s=0.25, log=lambda m: None).start()
    yield srv
    srv.shutdown()


def _udp(srv) -> str:
    return f"udp://127.0.0.1:{srv.address[1]}"


def _stopped(srv) -> bool:
    """The server holds zero velocity after a zero command."""
    return srv.last_command is not None and not np.any(srv.last_command) and not srv.moving


# ---------------------------------------------------------------------------------------------
# End to end


def test_cli_servo_live_converges_against_cli_robot_server(tmp_path):
    srv = subprocess.Popen(
        cli("robot-server", "--listen", "127.0.0.1:0", "--speed", str(SPEED), "--pose", "A",
             "--duration", "20"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        port = int(re.search(r"udp://127\.0\.0\.1:(\d+)", srv.stderr.readline()).group(1))
        live = subprocess.run(
            cli("servo", "live", "--camera", "sim", "--robot", f"udp://127.0.0.1:{port}",
                 "--method", "pbvs", "--speed", str(SPEED), "--duration", "8", "--json",
                 "--out", str(tmp_path)),
            capture_output=True, text=True, timeout=40,
        )  # fmt: skip
    finally:
        srv.send_signal(signal.SIGINT)
        reap(srv)
    assert live.returncode == 0, live.stderr
    s = json.loads(live.stdout)
    assert s["converged"], s["final_error"]
    assert s["time_to_converge_s"] is not None
    assert s["stop_reason"] == "duration"
    assert {"metrics", "path_length_ratio", "iterations", "final_error"} <= set(s)
    link = s["live"]["link"]
    assert link["sent"] >= s["iterations"] and link["rejected_total"] == 0
    assert s["live"]["latency_ms"]["frame_to_datagram"]["median"] < 50
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) == s["iterations"] + 2  # header, ticks, stop row
    assert (tmp_path / "timing.csv").is_file() and (tmp_path / "summary.json").is_file()
    assert "Hz | ms: capture" in live.stderr  # the status line


class LossyProxy:
    """A UDP relay between client and server that drops, holds back (reorders) and
    duplicates datagrams at seeded random, in both directions."""

    def __init__(self, server_addr, drop=0.08, reorder=0.08, duplicate=0.04, seed=1):
        self.server = tuple(server_addr)
        self.client = None
        self.p = (drop, reorder, duplicate)
        self.rng = np.random.default_rng(seed)
        self.counts = {"forwarded": 0, "dropped": 0, "reordered": 0, "duplicated": 0}
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address = self.sock.getsockname()
        self._held = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        drop, reorder, dup = self.p
        while not self._stop.is_set():
            if not select.select([self.sock], [], [], 0.01)[0]:
                continue
            data, addr = self.sock.recvfrom(65536)
            if addr == self.server:
                dest = self.client
            else:
                self.client, dest = addr, self.server
            if dest is None:
                continue
            r = self.rng.random()
            if r < drop:
                self.counts["dropped"] += 1
                continue
            if r < drop + reorder and self._held is None:
                self._held = (data, dest)  # goes out after the next one
                self.counts["reordered"] += 1
                continue
            self.sock.sendto(data, dest)
            self.counts["forwarded"] += 1
            if self.rng.random() < dup:
                self.sock.sendto(data, dest)
                self.counts["duplicated"] += 1
            if self._held is not None:
                self.sock.sendto(*self._held)
                self._held = None

    def close(self):
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def test_loss_and_reordering_do_not_break_it_and_are_counted():
    srv = RobotServer(q0=Q_A, speed=SPEED, framed=True, log=lambda m: None).start()
    proxy = LossyProxy(srv.address)
    try:
        res = run_live(replace(BASE, robot=f"udp://127.0.0.1:{proxy.address[1]}", framed=True,
                               stop_converged_s=None))  # fmt: skip
    finally:
        proxy.close()
        srv.shutdown()
    s = res["summary"]
    assert s["converged"], s["final_error"]
    st = srv.stats()
    assert proxy.counts["dropped"] > 0 and proxy.counts["reordered"] > 0
    assert st["lost"] > 0 and st["reordered"] > 0 and st["rejected_total"] == 0
    link = s["live"]["link"]  # the client's side: the replies
    assert link["lost"] > 0 and link["reordered"] + link["duplicates"] > 0


# ---------------------------------------------------------------------------------------------
# Safe stops


class ScriptedSource:
    """Frames of the sim camera for ``good`` ticks, then ``then()`` for ever."""

    def __init__(self, robot, intrinsics, clock, good, then):
        from momentvs.io.cameras import SimCamera
        from momentvs.sim.render import Renderer

        self.cam = SimCamera(robot, Renderer("pin", intrinsics), clock)
        self.clock, self.good, self.then, self.n = clock, good, then, 0
        self.intrinsics = intrinsics

    def __call__(self):
        self.n += 1
        return self.cam() if self.n <= self.good else self.then(self)


@pytest.mark.parametrize(
    "then, reason",
    [
        (lambda s: Frame(s.clock(), image=np.zeros((480, 640, 3), np.float32)), "bad_frame"),
        (lambda s: Frame(s.clock(), image=np.zeros((10, 10, 3), np.uint8)), "bad_frame"),
        (lambda s: None, "stalled_source"),
        (lambda s: Frame(s.clock(), image=np.full((480, 640, 3), 200, np.uint8)), "target_lost"),
        (lambda s: 1 / 0, "bad_frame"),
    ],
    ids=["float-image", "wrong-size", "stall", "no-target", "source-raises"],
)
def test_bad_or_stalled_source_stops_safely(server, then, reason):
    def factory(robot, K, clock):
        return ScriptedSource(robot, K, clock, 15, then)

    res = run_live(replace(BASE, robot=_udp(server), method="liu"), source_factory=factory)
    s = res["summary"]
    assert s["stop_reason"] == reason, s["stop_detail"]
    assert 15 <= s["iterations"] <= 15 + 16  # the stall timeout is 15 ticks at 30 Hz
    assert res["log"].velocity[-1].tolist() == [0.0] * 6
    assert res["log"].velocity[:15].any()  # it was moving before
    assert wait(lambda: _stopped(server))


def _start_live_subprocess(srv, *extra):
    return subprocess.Popen(
        cli("servo", "live", "--camera", "sim", "--robot", _udp(srv), "--method", "pbvs",
             "--speed", "2", "--duration", "60", "--json", *extra),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_watchdog_catches_dead_client():
    """A client killed without a word (SIGKILL) leaves the stop to the server's watchdog; the
    signals a client can answer are test_safety's."""
    srv = RobotServer(q0=Q_A, speed=2.0, watchdog_s=0.25, log=lambda m: None).start()
    try:
        proc = _start_live_subprocess(srv)
        try:
            assert wait(lambda: srv.moving, timeout=20)
            proc.kill()
            proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert wait(lambda: srv.watchdog_trips == 1, timeout=3.0)
        assert not srv.moving
        assert wait(lambda: np.max(np.abs(srv.arm.qd)) < 1e-3, timeout=3.0)
    finally:
        srv.shutdown()


# ---------------------------------------------------------------------------------------------
# Other robots and cameras


def test_sim_robot_live_and_dry_run():
    res = run_live(replace(BASE, robot="sim", speed=20.0, stop_converged_s=0.5))
    s = res["summary"]
    assert s["converged"] and s["stop_reason"] == "converged"
    dry = run_live(replace(BASE, robot="sim", speed=20.0, duration_s=1.0, dry_run=True,
                           stop_converged_s=None))  # fmt: skip
    d = dry["summary"]
    assert d["live"]["dry_run"] and d["stop_reason"] == "duration"
    assert np.ptp(dry["log"].positions, axis=0).max() == 0.0  # nothing moved
    assert np.abs(dry["log"].velocity[:-1]).max() > 0  # but commands were computed


def test_live_runner_stops_and_closes_whatever_ends_the_set_up():
    """servo.live.LiveRunner: an exception before or during the run sends zero velocity and
    closes the camera and the link; a normal end closes them and leaves the stop to the loop."""
    from momentvs.servo.live import LiveRunner

    calls = []

    class Robot:
        def stop(self):
            calls.append("stop")

        def close(self):
            calls.append("close")

    class Camera:
        def close(self):
            calls.append("camera closed")

    with pytest.raises(ZeroDivisionError):
        with LiveRunner(Robot(), clock=None, link=object(), status=False) as runner:
            runner.source = Camera()
            raise ZeroDivisionError  # e.g. the reference of the desired view fails
    assert calls == ["stop", "camera closed", "close"]
    calls.clear()
    with LiveRunner(Robot(), clock=None, status=False) as runner:
        runner.source = Camera()
    assert calls == ["camera closed"] and runner.stop_override() is None


def test_dry_run_over_udp_sends_nothing():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    srv = RobotServer(q0=Q_A, speed=SPEED, reply=("127.0.0.1", port), state_rate_hz=60.0,
                      log=lambda m: None).start()  # fmt: skip
    try:
        res = run_live(replace(BASE, robot=_udp(srv), local=f"127.0.0.1:{port}", dry_run=True,
                               duration_s=1.0, stop_converged_s=None))  # fmt: skip
    finally:
        srv.shutdown()
    assert srv.stats()["received"] == 0
    assert res["summary"]["live"]["link"]["sent"] == 0
    assert res["summary"]["iterations"] == 30


def test_recorded_frames_folder(tmp_path):
    import cv2

    from momentvs.setup.lab import desired_pose
    from momentvs.sim.render import Renderer
    from momentvs.sim.truth import camera_from_target

    img = Renderer("pin", "d415-640x480").render(camera_from_target(desired_pose()))
    for i in range(6):
        cv2.imwrite(str(tmp_path / f"f{i:03d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    res = run_live(replace(BASE, camera=f"frames:{tmp_path}", robot="sim", method="liu",
                           profile="clean",  # the recorded frames' (and the reference's)
                           dry_run=True, stop_converged_s=None, speed=20.0))  # fmt: skip
    s = res["summary"]
    assert s["stop_reason"] == "source_ended" and s["iterations"] == 6
    e = res["log"].feature_error[:-1]
    assert np.all(np.isfinite(e)) and np.abs(e).max() < 1e-6  # the desired view: no error


def test_unavailable_devices_give_clear_errors(tmp_path):
    from momentvs.io.cameras import RealSenseCamera, open_camera

    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="pyrealsense2"):
            RealSenseCamera()
    with pytest.raises(InputError, match="unsupported D415 colour mode"):
        RealSenseCamera(1920, 1080, 60)
    with pytest.raises(InputError, match="cannot open OpenCV camera 97"):
        open_camera("opencv:97")
    with pytest.raises(InputError, match="no images"):
        open_camera(f"frames:{tmp_path}")
    with pytest.raises(InputError, match="unknown camera"):
        open_camera("webcam")
    try:
        import robodk  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match="robodk"):
            run_live(replace(BASE, robot="robodk"))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # nobody answers here
        probe.bind(("127.0.0.1", 0))
        with pytest.raises(InputError, match="no joint state"):
            run_live(replace(BASE, robot=f"udp://127.0.0.1:{probe.getsockname()[1]}",
                             connect_timeout_s=0.3))  # fmt: skip
    cmd = cli("servo", "live", "--camera", "realsense", "--robot", "sim", "--method", "pbvs")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.startswith("error: pbvs needs")


def test_udp_robot_eq_3_2_matches_camera_to_joint_velocity(server):
    from momentvs.io.udp import SimClock
    from momentvs.io.udp_robot import UDPRobot
    from momentvs.robot import camera_to_joint_velocity

    model = vp6242()
    with UDPRobot(server.address, model=model, clock=SimClock(SPEED)) as robot:
        st = robot.connect()
        rng = np.random.default_rng(3)
        for _ in range(5):
            v = rng.normal(0, [0.05, 0.05, 0.05, 0.3, 0.3, 0.3])
            want = camera_to_joint_velocity(model, st.q, v)
            np.testing.assert_allclose(robot.command_for(v, 1 / 30), want, atol=1e-12)
        np.testing.assert_allclose(st.T_world_cam, model.fkine(st.q), atol=1e-12)
        with pytest.raises(InputError):
            robot.command_for([np.nan] * 6, 1 / 30)
        st = robot.step(np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.1]), 1 / 30)
        assert st.fault is None
        assert wait(lambda: server.moving)
        robot.stop()
        assert wait(lambda: _stopped(server))


@pytest.mark.parametrize("command", ["cartesian", "pose"])
def test_cartesian_and_pose_command_modes_converge(command):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    # pose mode sends nothing until it knows the pose: the server streams states to --reply
    srv = RobotServer(q0=Q_A, speed=SPEED, command=command, reply=("127.0.0.1", port),
                      state_rate_hz=60.0, log=lambda m: None).start()  # fmt: skip
    try:
        res = run_live(replace(BASE, robot=_udp(srv), local=f"127.0.0.1:{port}",
                               command=command))  # fmt: skip
        assert wait(lambda: not srv.moving or command == "pose")
    finally:
        srv.shutdown()
    s = res["summary"]
    assert s["converged"], s["final_error"]
    assert srv.stats()["rejected_total"] == 0


def wait(cond, timeout=2.0):
    return _wait(cond, timeout)
