"""The live runtime of the servo loop (thesis 3.3): pacing, timing, dry runs, safe stop.

:class:`LiveRunner` runs a loop assembled by :func:`~.build.build_loop` in real time on a
clock (``SimClock``, possibly sped up): :class:`Pacer` is its frame source, pacing the ticks,
timing the capture, drawing a status line (and a preview window), and checking the
:class:`StopRequest` that a signal (SIGINT, SIGTERM, SIGHUP: Ctrl-C, systemd, docker, a closed
terminal) or the preview's ``q`` raise; :class:`TimedLaw` and :class:`TimedRobot` time the
control law and note when each command went out (:class:`Timing`, PC 2's budget of thesis
3.3.3). The signal handlers are in place for the whole ``with LiveRunner(...)`` block, set-up
included: the first signal asks for a stop (the loop ends at its next tick, the robot gets
zero velocity and the run its summary), a second gives up at once (:class:`ForcedStop`, zero
velocity still sent). Whatever ends the run (the duration, a stop of the loop, a signal, an
exception), the robot gets zero velocity and the camera and link are closed.
:class:`DryRobot` computes the commands of an in-process robot and moves nothing.

The robot, the camera and their link come from outside (:mod:`momentvs.io`, assembled by
:mod:`momentvs.experiments.live`).
"""

from __future__ import annotations

import csv
import math
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from momentvs.robot import camera_to_joint_velocity
from momentvs.servo.build import build_loop
from momentvs.servo.loop import ServoLog, StopReason

__all__ = [
    "STOP_SIGNALS",
    "DryRobot",
    "ForcedStop",
    "LiveRunner",
    "Pacer",
    "StopRequest",
    "TimedLaw",
    "TimedRobot",
    "Timing",
    "display_available",
]


def _warn(message: str) -> None:
    sys.stderr.write(f"warning: {message}\n")
    sys.stderr.flush()


_STAGES = ("capture", "features", "control", "send", "frame_to_datagram")

#: The signals that stop a live run safely (those this platform has).
STOP_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class ForcedStop(KeyboardInterrupt):
    """A second signal during a stop: the run gives up at once (zero velocity still sent)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


class StopRequest:
    """Why the operator asked the live loop to stop: the first request wins (``cause``, and
    ``signum`` when a signal asked)."""

    def __init__(self):
        self.cause: str | None = None
        self.signum: int | None = None

    def __call__(self, cause: str, signum: int | None = None) -> None:
        if self.cause is None:
            self.cause, self.signum = cause, signum

    def __bool__(self) -> bool:
        return self.cause is not None

    @property
    def signal_name(self) -> str | None:
        return None if self.signum is None else signal.Signals(self.signum).name


class Timing:
    """Per-tick wall times [s] of the live loop's stages (thesis 3.3.3: PC 2's budget)."""

    def __init__(self):
        self.rows: list[list[float]] = []  # wall, capture, features, control, send, f2d, |e|
        self.frame_at = self.law_at = self.law_done = math.nan
        self.e_norm = math.nan

    def tick(self, wall: float, capture: float, frame_at: float) -> None:
        self.rows.append([wall, capture, math.nan, math.nan, math.nan, math.nan, math.nan])
        self.frame_at, self.law_at, self.law_done = frame_at, math.nan, math.nan

    def law(self, t0: float, t1: float, e) -> None:
        if self.rows:
            r = self.rows[-1]
            r[2], r[3] = t0 - self.frame_at, t1 - t0
            r[6] = float(np.linalg.norm(e))
            self.law_done, self.e_norm = t1, r[6]

    def sent(self, t_sent: float) -> None:
        if self.rows and math.isfinite(self.law_done):
            r = self.rows[-1]
            r[4], r[5] = t_sent - self.law_done, t_sent - self.frame_at
            self.law_done = math.nan

    def array(self) -> np.ndarray:
        return np.array(self.rows, dtype=float).reshape(-1, 7)

    def medians_ms(self, last: int | None = None) -> dict:
        a = self.array()
        if last:
            a = a[-last:]
        out = {}
        for i, name in enumerate(_STAGES, start=1):
            col = a[:, i][np.isfinite(a[:, i])] if len(a) else np.empty(0)
            out[name] = float(np.median(col) * 1e3) if col.size else None
        return out

    def summary(self) -> dict:
        a = self.array()
        out = {}
        for i, name in enumerate(_STAGES, start=1):
            col = a[:, i][np.isfinite(a[:, i])] if len(a) else np.empty(0)
            out[name] = (
                {"median": float(np.median(col) * 1e3), "p95": float(np.percentile(col, 95) * 1e3),
                 "max": float(col.max() * 1e3), "n": int(col.size)}
                if col.size else None
            )  # fmt: skip
        return out

    def to_csv(self, path: Path) -> Path:
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["tick", "wall_s", *(f"{s}_ms" for s in _STAGES), "feature_error_norm"])
            a = self.array()
            w0 = a[0, 0] if len(a) else 0.0
            for k, r in enumerate(a):
                w.writerow([k, f"{r[0] - w0:.6f}", *(f"{x * 1e3:.4f}" for x in r[1:6]),
                            f"{r[6]:.6g}"])  # fmt: skip
        return path


class TimedLaw:
    """The control law, timing its call and keeping the feature error for the status line."""

    def __init__(self, law, timing: Timing):
        self._law, self._timing = law, timing

    def velocity(self, e, L, L_star):
        t0 = time.perf_counter()
        v = self._law.velocity(e, L, L_star)
        self._timing.law(t0, time.perf_counter(), e)
        return v

    def __getattr__(self, name):
        return getattr(self._law, name)


class TimedRobot:
    """A robot adapter, noting when each command went out (``last_sent_at`` or step's end)."""

    def __init__(self, robot, timing: Timing):
        self.robot, self._timing = robot, timing

    def state(self):
        return self.robot.state()

    def step(self, v_cam, dt):
        st = self.robot.step(v_cam, dt)
        sent = getattr(self.robot, "last_sent_at", None)
        self._timing.sent(sent if sent is not None else time.perf_counter())
        return st

    def stop(self):
        return self.robot.stop()


class DryRobot:
    """A dry run of an in-process robot: commands computed, nothing moves (t from the clock)."""

    def __init__(self, robot, clock):
        self.robot, self.clock = robot, clock
        self.last_sent_at = None
        self.model = getattr(robot, "robot", None) or getattr(robot, "model", None)

    def state(self):
        return replace(self.robot.state(), t=self.clock())

    def step(self, v_cam, dt):
        st = self.state()
        if self.model is not None and st.q is not None:
            camera_to_joint_velocity(self.model, st.q, v_cam)  # computed, not sent
        self.last_sent_at = time.perf_counter()
        return st

    def stop(self):
        return self.state()


class Pacer:
    """The frame source of the live loop: paces ticks on the (``--speed``) clock, times the
    capture, checks the :class:`StopRequest` (a signal, preview 'q'), draws the status line
    and preview."""

    def __init__(self, source, clock, period, timing, *, status=True, preview=False, link=None,
                 stop: StopRequest | None = None):  # fmt: skip
        self.source, self.clock, self.period, self.timing = source, clock, period, timing
        self.status, self.preview, self.link = status, preview, link
        self.stop = stop if stop is not None else StopRequest()
        self._k = 0
        self._t0: float | None = None
        self._last_status = -math.inf
        self._tty = sys.stderr.isatty()
        self._wall_hist: list[float] = []

    @property
    def stop_cause(self) -> str | None:
        return self.stop.cause

    def request_stop(self, cause: str) -> None:
        self.stop(cause)

    def __call__(self):
        if self.stop:
            raise StopIteration
        if self._t0 is None:
            self._t0 = self.clock()
        due = self._t0 + self._k * self.period
        if self.clock() > due + self.period:  # behind: do not try to catch up
            self._t0 += self.clock() - due
            due = self.clock()
        self.clock.sleep_until(due)
        self._k += 1
        if self.stop:
            raise StopIteration
        w0 = time.perf_counter()
        frame = self.source()
        w1 = time.perf_counter()
        self.timing.tick(w0, w1 - w0, w1)
        self._wall_hist.append(w0)
        if self.preview and frame is not None and frame.image is not None:
            self._show(frame.image)
        if self.status and w1 - self._last_status >= (0.25 if self._tty else 1.0):
            self._last_status = w1
            self._print_status()
        return frame

    def _show(self, rgb) -> None:
        import cv2

        try:
            cv2.imshow("momentvs servo live", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            key = cv2.waitKey(1) & 0xFF
        except cv2.error as exc:
            _warn(f"preview disabled ({str(exc).splitlines()[0]})")
            self.preview = False
            return
        if key in (ord("q"), 27):
            self.request_stop("preview closed")

    def status_line(self) -> str:
        h = self._wall_hist[-31:]
        rate = (len(h) - 1) / (h[-1] - h[0]) if len(h) > 1 and h[-1] > h[0] else float("nan")
        m = self.timing.medians_ms(last=30)
        lat = " ".join(
            f"{k.replace('frame_to_datagram', 'f2d')} {'-' if v is None else f'{v:.2f}'}"
            for k, v in m.items()
        )
        line = (f"t {self.clock():7.2f} s | {rate:6.1f} Hz | ms: {lat} | "
                f"|e| {self.timing.e_norm:.4g}")  # fmt: skip
        if self.link is not None:
            s = self.link.stats
            line += f" | tx {s.sent} rx {s.accepted} bad {sum(s.rejected.values())}"
            if self.link.framed:
                line += f" lost {s.lost}"
            if s.kernel_drops:
                line += f" dropped {s.kernel_drops}"
        return line

    def _print_status(self) -> None:
        line = self.status_line()
        sys.stderr.write(("\r" + line + "\x1b[K") if self._tty else line + "\n")
        sys.stderr.flush()

    def finish(self) -> None:
        if self.status and self._tty:
            sys.stderr.write("\n")
        if self.preview:
            import cv2

            try:
                cv2.destroyAllWindows()
            except cv2.error:
                pass


def display_available() -> bool:
    """Whether a preview window can open (Linux: a DISPLAY or WAYLAND_DISPLAY)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class LiveRunner:
    """Runs one servo loop live; a context manager that always ends in a safe stop.

    Parameters
    ----------
    robot : RobotAdapter
        The robot (its commands are timed); on leaving the ``with`` block through an exception
        it gets zero velocity, and with a ``link`` it is closed.
    clock : SimClock
        The loop clock (``clock()``, ``clock.sleep_until(t)``).
    link : UDPLink, optional
        The robot's link, for the status line and the report.
    status, preview : bool
        Draw the status line on stderr; show the frames (needs a display).

    Entering the block (in the main thread) installs the handlers of :data:`STOP_SIGNALS`
    (restored on leaving): a signal during the set-up (connecting, moving to the start,
    opening the camera) is kept in :attr:`stop` and the run then stops at its first tick.
    Set :attr:`source` (a frame source with ``close()``, e.g. :class:`~momentvs.io.cameras.
    GuardedSource`) as soon as it is open, then call :meth:`run`.
    """

    def __init__(self, robot, clock, *, link=None, status: bool = True, preview: bool = False):
        self.robot, self.clock, self.link = robot, clock, link
        self.status, self.preview = status, preview
        self.timing = Timing()
        self.source = None
        self.pacer: Pacer | None = None
        self.stop = StopRequest()
        self._old_handlers: dict = {}

    def _on_signal(self, signum, frame) -> None:
        if self.stop:  # a second request: give up at once (__exit__ still stops the robot)
            raise ForcedStop(signum)
        self.stop(f"interrupted ({signal.Signals(signum).name})", signum)

    def __enter__(self) -> LiveRunner:
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._old_handlers[sig] = signal.signal(sig, self._on_signal)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            try:  # whatever happened, the robot gets zero velocity
                self.robot.stop()
            except BaseException:  # noqa: BLE001 - a ForcedStop too: the rest must run
                pass
        for sig, old in self._old_handlers.items():
            signal.signal(sig, old)
        self._old_handlers.clear()
        if self.pacer is not None:
            self.pacer.finish()
        if self.source is not None:
            self.source.close()
        if self.link is not None:
            self.robot.close()
        return False

    def run(self, fs, reference, law, pipeline, *, duration_s: float, rate_hz: float,
            reconnect=None, on_ready=None, **options) -> ServoLog:  # fmt: skip
        """Run the loop of ``fs``, ``reference``, ``law`` (an IBVSLaw) and ``pipeline`` on
        :attr:`source` for ``duration_s`` loop seconds.

        ``options`` are the loop's (stall_timeout_s, max_invalid_frames, T_desired,
        stop_on_converged, fence); ``reconnect()`` is called just before the start (a fresh
        robot state after the set-up), then ``on_ready(pacer)``. A stop request (a signal)
        ends the loop at its next tick, before the frame is taken; the loop then sends zero
        velocity. The log's stop is the real one (:meth:`stop_override`).
        """
        preview = self.preview and display_available()
        if self.preview and not preview:
            _warn("no display; running without the preview window")
        pacer = self.pacer = Pacer(self.source, self.clock, 1.0 / rate_hz, self.timing,
                                   status=self.status, preview=preview, link=self.link,
                                   stop=self.stop)  # fmt: skip
        loop = build_loop(fs, reference, TimedLaw(law, self.timing),
                          TimedRobot(self.robot, self.timing), pacer, pipeline,
                          rate_hz=rate_hz, **options)  # fmt: skip
        if reconnect is not None and not self.stop:
            reconnect()
        if on_ready is not None:
            on_ready(pacer)
        log = loop.run(duration_s)
        stop = self.stop_override(log)
        if stop is not None:
            log.stop_reason, log.stop_detail = stop
            log.verdict[-1] = stop[0].value
        return log

    def stop_override(self, log: ServoLog | None = None) -> tuple[StopReason, str] | None:
        """Why the run really ended when the loop saw only its source end (or, without a
        ``log``, whatever it saw): the camera's fault (BAD_FRAME) or the operator
        (INTERRUPTED); None otherwise."""
        if log is not None and log.stop_reason is not StopReason.SOURCE_ENDED:
            return None
        fault = getattr(self.source, "fault", None)
        if fault is not None:
            return StopReason.BAD_FRAME, fault
        if self.stop:
            return StopReason.INTERRUPTED, self.stop.cause
        return None

    def report(self, log: ServoLog) -> dict:
        """Loop rate on the wall clock, stage latencies (ms), link counters, frames without
        the target."""
        a = self.timing.array()
        wall = a[-1, 0] - a[0, 0] if len(a) > 1 else math.nan
        return {
            "signal": self.stop.signal_name,
            "rate_hz_wall": float((len(a) - 1) / wall) if wall and wall > 0 else None,
            "latency_ms": self.timing.summary(),
            "link": None if self.link is None else self.link.stats.as_dict(),
            "frames_without_target": int(np.sum(log.verdict != "ok")) - 1,
        }
