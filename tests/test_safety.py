"""Safe stops of the servo loop and the robot link: signals, faults, bad numbers, the workspace
fence, the robot server's peer rule, drop counter and messages.

Loopback only (127.0.0.1): every server is shut down, every socket closed, every subprocess
reaped, every loop bounded.
"""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import time
from importlib import resources

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli import app
from momentvs.errors import InputError, check_number
from momentvs.experiments.live import LiveOptions, run_live
from momentvs.experiments.runs import SimConfig, run_sim
from momentvs.geometry import pose_from_thesis
from momentvs.io.robot_server import RobotServer, describe, initial_joints
from momentvs.io.udp import Kind, UDPLink, is_loopback, pack_framed
from momentvs.robot import vp6242
from momentvs.servo.adapters import ExactFrameSource, FreeCameraAdapter, SimDensoAdapter
from momentvs.servo.build import lab_fence
from momentvs.servo.feature_sets import get_feature_set
from momentvs.servo.interface import View
from momentvs.servo.law import IBVSLaw
from momentvs.servo.loop import (
    EXIT_CODES,
    FAULT_STOPS,
    Fence,
    ServoLoop,
    StopReason,
    exit_code,
)
from momentvs.setup.lab import DESIRED_MM_DEG, FENCE_STANDOFF_M, POSES_MM_DEG, desired_pose
from momentvs.sim.targets import Target
from momentvs.sim.truth import camera_from_target, exact_moments

from .procs import cli, reap
from .procs import wait as _wait

MODEL = vp6242()
Q_A = initial_joints(MODEL, "A")
T_DESIRED = desired_pose()
runner = CliRunner()


class RecordingServer(RobotServer):
    """A robot server that keeps every valid command with its wall time."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.history: list[tuple[float, np.ndarray]] = []

    def handle(self, data, addr):
        ok = super().handle(data, addr)
        if ok:
            self.history.append((time.perf_counter(), self.last_command.copy()))
        return ok

    def zero_after(self, t: float) -> bool:
        return any(when > t and not np.any(cmd) for when, cmd in self.history)


def _server(speed, **kw):
    return RecordingServer(q0=Q_A, speed=speed, watchdog_s=0.25, log=lambda m: None, **kw)


def _live(srv, speed, *extra):
    return subprocess.Popen(
        cli("servo", "live", "--camera", "sim", "--robot", f"udp://127.0.0.1:{srv.address[1]}",
             "--method", "pbvs", "--speed", str(speed), "--json", "--quiet",
             "--state-timeout", "2", *extra),  # a loaded host must not read as a robot fault
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _small_marker() -> dict:
    """The pin scaled to a tenth (10 mm): a marker the defaults were not made for, in view
    down to a few mm above it."""
    d = json.loads((resources.files("momentvs") / "data/targets/pin.json").read_text())
    d["name"] = "small-pin"
    d["outline_mm"] = [[0.1 * x, 0.1 * y] for x, y in d["outline_mm"]]
    plate = d["plate"]
    key = "outline_mm" if "outline_mm" in plate else "size_mm"
    plate[key] = (np.asarray(plate[key], dtype=float) * 0.1).tolist()
    return d


SMALL = Target.from_dict(_small_marker(), "small-pin")


# ---------------------------------------------------------------------------------------------
# Signals: every one ends with a zero command and the run's summary


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_ends_with_a_zero_command_and_the_summary(sig):
    signum = getattr(signal, sig)
    srv = _server(2.0).start()
    try:
        proc = _live(srv, 2.0, "--duration", "60")
        try:
            assert wait(lambda: srv.commands > 20 and srv.moving, timeout=20)
            t_sig = time.perf_counter()
            proc.send_signal(signum)
            out, err = reap(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 128 + signum, err
        s = json.loads(out)
        assert s["stop_reason"] == "interrupted" and sig in s["stop_detail"]
        assert s["live"]["signal"] == sig and s["iterations"] > 10
        assert srv.zero_after(t_sig), "no zero command after the signal"
        assert wait(lambda: not srv.moving) and srv.watchdog_trips == 0  # stopped by command
    finally:
        srv.shutdown()


def test_sigterm_while_moving_to_the_start_stops_the_move_and_summarizes():
    srv = _server(2.0).start()
    try:
        proc = _live(srv, 2.0, "--duration", "60", "--pose", "D")
        try:  # the move to pose D is joint commands (connect() sends zeros only)
            assert wait(lambda: srv.moving and srv.commands > 10, timeout=20)
            t_sig = time.perf_counter()
            proc.send_signal(signal.SIGTERM)
            out, err = reap(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 143, err
        s = json.loads(out)
        assert s["stop_reason"] == "interrupted" and s["iterations"] == 0
        assert "SIGTERM" in s["stop_detail"] and not s["converged"]
        assert srv.zero_after(t_sig) and wait(lambda: not srv.moving)
        assert srv.watchdog_trips == 0
    finally:
        srv.shutdown()


# ---------------------------------------------------------------------------------------------
# Faults exit non-zero and never converge


def test_dead_controller_exits_5_and_does_not_converge():
    srv = _server(5.0).start()
    proc = _live(srv, 5.0, "--duration", "60")
    try:  # the controller dies once the camera is within 8 mm of the goal
        goal = T_DESIRED[:3, 3]
        near = lambda: np.linalg.norm(MODEL.fkine(srv.arm.q)[:3, 3] - goal) < 0.008  # noqa: E731
        assert wait(near, timeout=30)
        srv.shutdown()
        out, err = reap(proc)
    finally:
        srv.shutdown()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 5, err
    s = json.loads(out)
    assert s["stop_reason"] == "robot_fault" and "no joint state" in s["stop_detail"]
    assert s["converged"] is False and s["time_to_converge_s"] is None
    assert np.all(np.abs(list(s["final_error"].values())[:3]) < 10)  # "converged" by pose alone


def test_failing_frame_source_exits_6():
    srv = _server(10.0).start()
    try:

        def broken(robot, K, clock):
            def source():
                raise OSError("USB camera unplugged")

            source.intrinsics = K
            return source

        res = run_live(LiveOptions(camera="sim", method="pbvs", speed=10.0, duration_s=5.0,
                                   status=False, state_timeout_s=2.0,
                                   robot=f"udp://127.0.0.1:{srv.address[1]}"),
                       source_factory=broken)  # fmt: skip
    finally:
        srv.shutdown()
    s = res["summary"]
    assert s["stop_reason"] == "bad_frame" and "unplugged" in s["stop_detail"]
    assert exit_code(s["stop_reason"], None) == 6 and not s["converged"]
    assert res["log"].verdict[-1] == "bad_frame"


def test_exit_code_table():
    assert set(EXIT_CODES) == set(StopReason)
    for reason in StopReason:
        code = exit_code(reason)
        assert (code in (3, 4, 5, 6)) == (reason in FAULT_STOPS), reason
    assert {exit_code(r) for r in ("duration", "converged", "source_ended")} == {0}
    assert exit_code("fence") == 4 and exit_code("robot_fault") == 5
    assert exit_code("interrupted", signal.SIGTERM) == 143 and exit_code("interrupted") == 130


# ---------------------------------------------------------------------------------------------
# Bad numbers exit 2 with one line

LIVE_BAD = [
    *(["--state-timeout", v] for v in ("nan", "0", "-1", "inf")),
    *(["--speed", v] for v in ("nan", "0", "-2", "inf", "1e9")),
    *(["--rate", v] for v in ("nan", "0", "inf", "5000")),
    *(["--duration", v] for v in ("nan", "0", "-5", "inf", "1e9")),
    *(["--stall-timeout", v] for v in ("nan", "0", "inf")),
    *(["--connect-timeout", v] for v in ("nan", "0", "inf")),
    ["--stop-converged", "nan"], ["--stop-converged", "-1"],
    ["--white-balance", "nan"], ["--white-balance", "100"],
    ["--fps", "0"], ["--fps", "100000"], ["--exposure", "0"], ["--max-invalid", "-1"],
    *(["--standoff", v] for v in ("nan", "0", "-10", "inf", "400")),
    ["--fence-box", "0,1,0,1,0,nan"], ["--fence-box", "500,100,-250,250,50,600"],
    ["--fence-box", "107.5,507.5,-250,250,50"], ["--initial", "300,0,400,180,0,nan"],
    ["--initial", "307.5,0,30,180,0,0"],  # under the stand-off: refused before any move
]  # fmt: skip
SIM_BAD = [
    *(["--duration", v] for v in ("nan", "0", "-1", "inf", "1e9")),
    *(["--rate", v] for v in ("nan", "0", "inf", "1e6")),
    *(["--standoff", v] for v in ("nan", "0", "-1", "inf")),
    ["--fence-box", "nan,1,2,3,4,5"], ["--fence-box", "0,1,0,1,0,0.1"],  # desired outside
    ["--gains", "nan"], ["--seed", "-1"], ["--desired", "307.5,0,inf,180,0,0"],
]  # fmt: skip
SERVER_BAD = [
    *(["--speed", v] for v in ("nan", "0", "-1", "inf", "1e9")),
    *(["--watchdog", v] for v in ("nan", "0", "-1", "inf", "1e6")),
    *(["--state-rate", v] for v in ("nan", "-1", "inf", "1e9")),
    *(["--pose-time", v] for v in ("nan", "0", "inf")),
    *(["--duration", v] for v in ("nan", "0", "-1", "inf")),
    ["--q0", "0,90,90,0,0,nan"], ["--initial", "300,0,400,180,0,inf"], ["--listen", "x:y"],
]  # fmt: skip
CASES = (
    [("servo", "live", *a) for a in LIVE_BAD]
    + [("servo", "sim", "--pose", "A", *a) for a in SIM_BAD]
    + [("robot-server", "--listen", "127.0.0.1:0", *a) for a in SERVER_BAD]
)


@pytest.mark.parametrize("args", CASES, ids=[" ".join(c) for c in CASES])
def test_bad_numeric_input_exits_2_with_one_line(args):
    r = runner.invoke(app, list(args))
    assert r.exit_code == 2, (args, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.output


def test_check_number_and_fence_refuse_non_numbers():
    assert check_number("2.5", "x", 0, 3) == 2.5
    for bad in (float("nan"), float("inf"), -1.0, 0.0, 4.0, None, "abc"):
        with pytest.raises(InputError, match="must be a finite number in"):
            check_number(bad, "x", 0, 3)
    with pytest.raises(InputError, match="whole number"):
        check_number(1.5, "n", 0, 3, integer=True)
    for standoff in (float("nan"), 0.0, -0.1, float("inf")):
        with pytest.raises(InputError):
            Fence(standoff)
    with pytest.raises(InputError, match="fence box"):
        Fence(0.05, ((0, 1), (0, 1), (1, 0)))
    with pytest.raises(InputError, match="state-timeout"):
        from momentvs.io.udp_robot import UDPRobot

        UDPRobot(("127.0.0.1", 9), state_timeout_s=float("nan"))


# ---------------------------------------------------------------------------------------------
# The workspace fence


class ConstantLaw:
    """A law that ignores the error: the same camera screw every tick."""

    def __init__(self, v):
        self.v = np.asarray(v, dtype=float)
        self.gains, self.interaction = (0.0,) * 6, "current"

    def velocity(self, e, L, L_star):
        return self.v.copy()


class CountingCamera(FreeCameraAdapter):
    """A free camera that keeps every command it was sent."""

    def __init__(self, T):
        super().__init__(T)
        self.sent = []

    def step(self, v_cam, dt):
        self.sent.append(np.array(v_cam, dtype=float))
        return super().step(v_cam, dt)


def _reference(fs, T, target=SMALL):
    Tc = camera_from_target(T)
    view = exact_moments(Tc, target)
    return fs.reference(View(view.moments, view.plane, T_cam_target=Tc))


def _tahri_law(fs):
    return IBVSLaw(fs.gains, fs.interaction, angles=fs.angles, max_linear=0.1, max_angular=0.5)


def _heights(log):
    return log.positions[:, 2]  # the target lies on the table (z = 0, facing up)


@pytest.mark.parametrize("law", ["constant", "mis-tuned"])
def test_free_camera_driven_at_the_target_stops_at_the_fence_above_the_standoff(law):
    fs = get_feature_set("tahri")
    cam = CountingCamera(T_DESIRED)
    if law == "constant":  # straight down the optical axis at the speed limit
        ctrl, ref = ConstantLaw([0, 0, 0.1, 0, 0, 0]), _reference(fs, T_DESIRED)
    else:  # the reference of a view 20 mm above the marker: the law heads for the table
        ctrl, ref = _tahri_law(fs), _reference(fs, pose_from_thesis(307.5, 0, 20, 180, 0, 0))
    loop = ServoLoop(ExactFrameSource(cam, SMALL), fs, ref, ctrl, cam, rate_hz=30.0,
                     T_desired=T_DESIRED, fence=lab_fence())  # fmt: skip
    log = loop.run(60.0)
    assert log.stop_reason is StopReason.FENCE and log.verdict[-1] == "fence"
    assert "stand-off 50.00 mm" in log.stop_detail
    assert np.all(log.verdict[:-1] == "ok")  # every frame was fine: only the fence saw it
    assert np.all(_heights(log) >= FENCE_STANDOFF_M - 1e-12)
    assert _heights(log)[-1] < FENCE_STANDOFF_M + 0.004  # within one step of it
    assert np.all(log.velocity[-1] == 0)
    # checked on the commanded pose, before sending: the refused command never went out
    assert len(cam.sent) == log.iterations
    # without the fence the same law takes the camera under the stand-off
    cam2 = FreeCameraAdapter(T_DESIRED)
    free = ServoLoop(ExactFrameSource(cam2, SMALL), fs, ref, ctrl, cam2, rate_hz=30.0,
                     T_desired=T_DESIRED).run(log.t[-1] + 1.0)  # fmt: skip
    assert _heights(free).min() < FENCE_STANDOFF_M


def test_fence_box_and_the_lagging_arm():
    fs = get_feature_set("tahri")
    cam = FreeCameraAdapter(T_DESIRED)  # sideways along the camera's x: out of the box
    box = Fence(0.05, ((0.25, 0.35), (-0.25, 0.25), (0.05, 0.6)))
    sideways = ConstantLaw([0.1, 0, 0, 0, 0, 0])
    log = ServoLoop(ExactFrameSource(cam, SMALL), fs, _reference(fs, T_DESIRED), sideways, cam,
                    rate_hz=30.0, fence=box).run(10)  # fmt: skip
    assert log.stop_reason is StopReason.FENCE and "outside the fence box" in log.stop_detail
    assert np.all((log.positions[:, 0] >= 0.25) & (log.positions[:, 0] <= 0.35))
    # the simulated Denso (a lagging drive) stops above a 200 mm stand-off
    arm = SimDensoAdapter(MODEL, initial_joints(MODEL, initial=DESIRED_MM_DEG))
    log = ServoLoop(ExactFrameSource(arm, SMALL), fs, _reference(fs, T_DESIRED),
                    ConstantLaw([0, 0, 0.1, 0, 0, 0]), arm, rate_hz=30.0,
                    fence=lab_fence(0.2)).run(10)  # fmt: skip
    assert log.stop_reason is StopReason.FENCE
    assert np.all(_heights(log) >= 0.2) and _heights(log)[-1] < 0.21


def test_servo_sim_fence_stop_exits_4_and_no_fence_runs(tmp_path):
    marker = tmp_path / "small.json"
    marker.write_text(json.dumps(_small_marker()))
    args = ["servo", "sim", "--method", "tahri", "--initial", "307.5,0,40,180,0,0",
            "--robot", "free", "--frames", "exact", "--target", str(marker), "--duration", "1",
            "--json"]  # fmt: skip
    r = runner.invoke(app, args)
    assert r.exit_code == 4, r.output
    s = json.loads(r.stdout)
    assert s["stop_reason"] == "fence" and not s["converged"] and s["iterations"] == 0
    r = runner.invoke(app, [*args, "--no-fence"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["stop_reason"] == "duration"
    r = runner.invoke(app, [*args, "--standoff", "30"])  # the box still starts at 50 mm
    assert r.exit_code == 4 and "outside the fence box" in json.loads(r.stdout)["stop_detail"]
    r = runner.invoke(app, [*args, "--standoff", "30", "--fence-box", "0,600,-300,300,30,700"])
    assert r.exit_code == 0 and json.loads(r.stdout)["stop_reason"] == "duration"


def test_live_loop_stops_at_the_fence_and_the_server_sees_zero():
    srv = _server(10.0).start()
    box = ((0.29, 0.40), (-0.25, 0.25), (0.05, 0.6))
    try:  # liu from A swings to x = 258 mm on its way to x = 307.5 mm: a box from 290 mm
        res = run_live(LiveOptions(camera="sim", method="liu", speed=10.0, duration_s=20.0,
                                   status=False, state_timeout_s=2.0, fence_box_m=box,
                                   robot=f"udp://127.0.0.1:{srv.address[1]}"))  # fmt: skip
        assert wait(lambda: not srv.moving and not np.any(srv.last_command))
    finally:
        srv.shutdown()
    s, log = res["summary"], res["log"]
    assert s["stop_reason"] == "fence" and not s["converged"]
    box_text = r"x 2[89]\d\.\d\d mm outside the fence box \[290\.00, 400\.00\] mm"
    assert re.search(box_text, s["stop_detail"]), s["stop_detail"]
    assert exit_code(s["stop_reason"]) == 4 and np.all(log.velocity[-1] == 0)
    # past the box by the arm's lag and the age of the last state (2 mm on an idle host, 6 mm
    # loaded, on the 10x clock at 0.1 m/s): the stand-off's 50 mm are the room for that
    assert log.positions[:, 0].min() > 0.29 - 0.015


def test_fence_predicts_the_pose_of_se3_exp():
    from momentvs.geometry import se3_exp

    rng = np.random.default_rng(7)
    fence = Fence(0.05)
    for _ in range(20):
        T = pose_from_thesis(*rng.uniform([200, -100, 100, 150, -30, -90],
                                          [400, 100, 500, 210, 30, 90]))  # fmt: skip
        v = rng.normal(0, [0.1, 0.1, 0.1, 1.0, 1.0, 1.0]) * rng.choice([1e-9, 1.0])
        z = (T @ se3_exp(v / 30))[2, 3]
        fence.standoff_m = z - 1e-9  # just under the exact next height: inside
        assert fence.check(T, v, 1 / 30) is None
        fence.standoff_m = z + 1e-9  # just over it: outside
        assert "under the stand-off" in fence.check(T, v, 1 / 30)


def test_default_fence_clears_the_thesis_poses():
    fence = lab_fence()
    for name, pose in {**POSES_MM_DEG, "desired": DESIRED_MM_DEG}.items():
        p = pose_from_thesis(*pose)[:3, 3]
        assert fence.check(pose_from_thesis(*pose)) is None, name
        room = min(min(x - lo, hi - x) for x, (lo, hi) in zip(p, fence.box_m, strict=True))
        assert room >= 0.1 and fence.height(p) - fence.standoff_m >= 0.19, name
    s = run_sim(SimConfig(method="tahri", initial=POSES_MM_DEG["E"], robot="free",
                          frames="exact", duration_s=20.0)).summary  # fmt: skip
    assert s["converged"] and s["stop_reason"] == "duration"  # E: 250 mm up, the lowest


# ---------------------------------------------------------------------------------------------
# The robot server: one client commands, drops are counted, messages are short


@pytest.fixture
def server():
    srv = RobotServer(q0=Q_A, speed=10.0, watchdog_s=0.2, peer_release_s=0.3,
                      log=lambda m: None).start()  # fmt: skip
    yield srv
    srv.shutdown()


def _state(link, timeout=1.0):
    return link.recv(timeout)


def test_only_the_first_client_commands_others_are_rejected_and_counted(server):
    with UDPLink(remote=server.address, recv_count=12) as a, \
            UDPLink(remote=server.address, recv_count=12) as b:  # fmt: skip
        a.send(np.zeros(6))
        assert _state(a) is not None
        b.send(np.radians([10.0, 0, 0, 0, 0, 0]))  # another local process tries to take over
        a.send(np.radians([1.0, 0, 0, 0, 0, 0]))
        assert _state(a) is not None and _state(b, 0.2) is None  # no states for b
        assert wait(lambda: server.stats()["rejected"] == {"peer": 1})
        np.testing.assert_allclose(server.last_command, np.radians([1.0, 0, 0, 0, 0, 0]))
        assert server.stats()["peer"] == f"127.0.0.1:{a.address[1]}"
        a.send(np.zeros(6))  # a stops and falls silent: after 0.3 s (simulated) b may command
        assert _state(a) is not None
        time.sleep(0.1)
        b.send(np.zeros(6))
        assert _state(b) is not None and server.stats()["peer"].endswith(str(b.address[1]))
        assert server.stats()["commands"] == 4


def test_a_configured_peer_alone_commands_and_others_do_not_disturb_its_sequence():
    with UDPLink(framed=True, recv_count=12) as a, UDPLink(framed=True, recv_count=12) as b:
        srv = RobotServer(q0=Q_A, speed=10.0, framed=True, peer=("127.0.0.1", b.address[1]),
                          log=lambda m: None).start()  # fmt: skip
        try:
            a.send(np.zeros(6), Kind.JOINT_VELOCITY, to=srv.address)  # first, but not the peer
            b.send(np.zeros(6), Kind.JOINT_VELOCITY, to=srv.address)
            assert _state(b) is not None and _state(a, 0.2) is None
            a.send_bytes(pack_framed(Kind.JOINT_VELOCITY, 5000, 0.0, np.zeros(6)), srv.address)
            b.send(np.zeros(6), Kind.JOINT_VELOCITY, to=srv.address)
            assert _state(b) is not None
            st = srv.stats()
            assert st["rejected"] == {"peer": 2} and st["commands"] == 2 and st["lost"] == 0
        finally:
            srv.shutdown()
    any_port = RobotServer(peer="127.0.0.1:0", log=lambda m: None)
    try:
        assert any_port._admit(("127.0.0.1", 4242)) and not any_port._admit(("127.0.0.2", 4242))
        assert "only 127.0.0.1 (any port)" in describe(any_port)
    finally:
        any_port.shutdown()


def test_cli_robot_server_peer_rejects_and_counts():
    with UDPLink(recv_count=12) as peer, UDPLink(recv_count=12) as other:
        proc = subprocess.Popen(
            cli("robot-server", "--listen", "127.0.0.1:0", "--pose", "A", "--duration", "1.5",
                 "--peer", f"127.0.0.1:{peer.address[1]}", "--json"),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            line = proc.stderr.readline()
            assert f"commands from only 127.0.0.1:{peer.address[1]}" in line, line
            port = int(re.search(r"udp://127\.0\.0\.1:(\d+)", line).group(1))
            other.send(np.zeros(6), to=("127.0.0.1", port))
            peer.send(np.zeros(6), to=("127.0.0.1", port))
            assert _state(peer, 2.0) is not None
            out, err = reap(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err
    stats = json.loads(out)
    assert stats["rejected"] == {"peer": 1} and stats["commands"] == 1
    assert "rejected datagram (peer, #1)" in err


def test_non_loopback_listen_warns(monkeypatch):
    assert is_loopback("127.0.0.1") and is_loopback("127.3.2.1") and is_loopback("::1")
    assert is_loopback("localhost")
    assert not any(is_loopback(h) for h in ("0.0.0.0", "192.168.1.20", "10.0.0.1", "lab-pc", ""))
    quiet = RobotServer(log=lambda m: None)
    assert quiet.warning is None
    quiet.shutdown()
    import momentvs.io.robot_server as rs

    monkeypatch.setattr(rs, "is_loopback", lambda host: False)  # as if bound to 0.0.0.0
    logged = []
    srv = RobotServer(log=logged.append)
    try:
        srv.serve(0.01)
    finally:
        srv.shutdown()
    assert srv.warning and logged[0] == srv.warning
    assert logged[0].startswith("warning: listening on 127.0.0.1:") and "--peer" in logged[0]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RXQ_OVFL is Linux's")
def test_kernel_drops_are_counted():
    srv = RobotServer(q0=Q_A, speed=10.0, log=lambda m: None)  # not serving yet
    try:
        srv.link.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)  # a tiny buffer
        assert srv.stats()["kernel_drops"] == 0
        with UDPLink(remote=srv.address, recv_count=12) as client:
            for _ in range(500):  # a flood while the server is busy: most never get queued
                client.send(np.zeros(6))
            srv.start()
            assert wait(lambda: srv.stats()["commands"] > 0)
            time.sleep(0.05)
            client.send(np.zeros(6))  # the kernel reports its drop count with the next one
            assert wait(lambda: srv.stats()["kernel_drops"] > 100)
            st = srv.stats()
            assert st["commands"] + st["kernel_drops"] == 501
    finally:
        srv.shutdown()


def test_limit_rejections_print_compact_numbers():
    cases = [("joint", [1e300, 0, 0, 0, 0, 0]), ("cartesian", [0, 0, -1e300, 0, 0, 0]),
             ("pose", [1e300, 0, 0, 0, 0, 0]), ("pose", [0.3, 0, 0.3, 0, 1e300, 0])]  # fmt: skip
    for command, huge in cases:
        logged = []
        with RobotServer(command=command, log=logged.append).start() as srv:
            with UDPLink(remote=srv.address, recv_count=12) as link:
                link.send(huge)
                assert wait(lambda s=srv: s.stats()["rejected"].get("limit") == 1)
        msg = next(m for m in logged if m.startswith("rejected datagram (limit"))
        assert len(msg) < 120 and not re.search(r"\d{10,}", msg), msg
        assert "e+30" in msg, msg


def test_a_second_signal_gives_up_at_once_and_still_stops_the_robot():
    import os

    from momentvs.servo.live import ForcedStop, LiveRunner

    calls = []

    class Robot:
        def stop(self):
            calls.append("stop")

        def close(self):
            calls.append("close")

    before = signal.getsignal(signal.SIGHUP)
    with pytest.raises(ForcedStop) as info:
        with LiveRunner(Robot(), clock=None, link=object(), status=False) as live:
            os.kill(os.getpid(), signal.SIGHUP)  # the first: a stop request (set-up goes on)
            assert wait(lambda: bool(live.stop), timeout=2.0)
            assert live.stop.signal_name == "SIGHUP" and calls == []
            os.kill(os.getpid(), signal.SIGHUP)  # the second: out at once
            time.sleep(2.0)
    assert info.value.signum == signal.SIGHUP
    assert calls == ["stop", "close"] and signal.getsignal(signal.SIGHUP) is before


def wait(cond, timeout=3.0):
    return _wait(cond, timeout)
