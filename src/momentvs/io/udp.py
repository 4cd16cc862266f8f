"""UDP link between the vision computer and the robot controller (thesis 3.3.3, Fig. 3.11).

Two datagram formats share one socket wrapper, :class:`UDPLink`:

Raw (Simulink / QUARC)
    One datagram is one Simulink vector: ``N`` IEEE-754 float64, little-endian, back to back,
    no header (``8 N`` bytes; 1.0 is ``00 00 00 00 00 00 F0 3F``). This is what the Simulink
    UDP Receive/Send blocks of Fig. 3.12 and QUARC's Stream blocks exchange. A datagram of any
    other size, or holding a NaN/inf, is rejected.

Framed (our own peers)
    A 20-byte header, the payload, a CRC32 trailer, all little-endian::

        offset size field
        0      4    magic   b"MVS1"
        4      1    version 1
        5      1    kind    1 joint velocity, 2 Cartesian velocity, 3 pose, 16 joint state
        6      2    count   N (uint16), payload doubles
        8      4    seq     sequence number (uint32, +1 per datagram sent on the link)
        12     8    stamp   sender's clock [s] (float64)
        20     8N   payload N float64
        20+8N  4    crc32   zlib.crc32 of bytes [0, 20 + 8N)

    The receiver's :class:`SequenceTracker` counts lost, reordered (late) and duplicated
    datagrams and drops late and duplicate ones, so a stale command is never applied.

Payloads (SI, the controller's units): joint velocities [rad/s] (6); the camera screw
(vx, vy, vz [m/s], wx, wy, wz [rad/s]) in the camera frame (6, eq. 3.2 left to the
controller); a camera pose ``world <- camera`` (x, y, z [m], rx, ry, rz [rad], R = Rx Ry Rz)
(6); the joint state laid out by :class:`StateLayout` (``q``, ``q,qd`` or ``t,q,qd``).

Addresses default to the loopback interface 127.0.0.1; a non-loopback host is used only when
given explicitly (:func:`is_loopback` tells them apart). On Linux every link asks the kernel
for its receive-queue drops (``SO_RXQ_OVFL``): datagrams the socket's buffer had no room for
are counted in :attr:`LinkStats.kernel_drops` (None where the platform cannot tell).
"""

from __future__ import annotations

import enum
import errno
import ipaddress
import math
import select
import socket
import struct
import sys
import time
import zlib
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from momentvs.errors import InputError

__all__ = [
    "COMMAND_KINDS",
    "FRAME_HEADER",
    "LOOPBACK",
    "MAGIC",
    "MAX_DATAGRAM",
    "Kind",
    "LinkStats",
    "Packet",
    "PacketError",
    "SequenceTracker",
    "SimClock",
    "StateLayout",
    "UDPLink",
    "format_address",
    "is_loopback",
    "pack_framed",
    "pack_raw",
    "parse_address",
    "unpack_framed",
    "unpack_raw",
]

LOOPBACK = "127.0.0.1"
MAGIC = b"MVS1"
VERSION = 1
FRAME_HEADER = struct.Struct("<4sBBHId")  # magic, version, kind, count, seq, stamp: 20 bytes
_CRC = struct.Struct("<I")
MAX_DATAGRAM = 65507  # largest UDP payload over IPv4
MAX_DOUBLES = 256  # no message of ours is longer; anything above is "oversized"
#: Linux's SO_RXQ_OVFL (asm-generic/socket.h; Python does not name it): a cmsg with the
#: socket's drop count on every datagram received after a drop.
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if sys.platform.startswith("linux") else None)
_DROPS = struct.Struct("=I")


class Kind(enum.IntEnum):
    """What a datagram carries (the framed header's ``kind``)."""

    JOINT_VELOCITY = 1
    CARTESIAN_VELOCITY = 2
    POSE = 3
    JOINT_STATE = 16


#: Command modes of the CLI and their datagram kinds.
COMMAND_KINDS = {
    "joint": Kind.JOINT_VELOCITY,
    "cartesian": Kind.CARTESIAN_VELOCITY,
    "pose": Kind.POSE,
}


class PacketError(InputError):
    """A datagram that cannot be used; ``reason`` is the counter it is filed under.

    Reasons: ``size`` (wrong length), ``oversized``, ``non_finite``, ``magic``, ``version``,
    ``crc``, ``kind``.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


# ---------------------------------------------------------------------------------------------
# Addresses and the clock


def parse_address(text, default_host: str = LOOPBACK) -> tuple[str, int]:
    """``"HOST:PORT"``, ``"udp://HOST:PORT"``, ``":PORT"`` or ``"PORT"`` -> ``(host, port)``."""
    if isinstance(text, tuple):
        host, port = text
    else:
        s = str(text).strip()
        if s.startswith("udp://"):
            s = s[len("udp://") :]
        s = s.rstrip("/")
        host, sep, port = s.rpartition(":")
        if not sep:
            host, port = "", s
        host = host or default_host
    try:
        port = int(port)
    except (TypeError, ValueError):
        raise InputError(
            f"bad address {text!r}: expected HOST:PORT (e.g. 127.0.0.1:5005)"
        ) from None
    if not 0 <= port <= 65535:
        raise InputError(f"bad port {port} in {text!r}: expected 0..65535")
    return str(host), port


def format_address(addr) -> str:
    """``(host, port)`` -> ``"host:port"``."""
    return f"{addr[0]}:{addr[1]}"


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (127.0.0.0/8, ::1, ``localhost``); names are not
    looked up, so any other name counts as not loopback."""
    host = str(host).strip().strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class SimClock:
    """A clock that runs ``speed`` times faster than the wall clock (``--speed K``).

    ``clock()`` is the simulated time [s] since construction; :meth:`sleep_until` waits on the
    wall clock until the simulated time reaches ``t``.
    """

    def __init__(self, speed: float = 1.0):
        if not (speed > 0 and math.isfinite(speed)):
            raise InputError(f"speed must be a positive number, got {speed}")
        self.speed = float(speed)
        self._t0 = time.perf_counter()

    def __call__(self) -> float:
        return (time.perf_counter() - self._t0) * self.speed

    def wall(self, t: float) -> float:
        """The ``perf_counter`` value at simulated time ``t``."""
        return self._t0 + t / self.speed

    def sleep_until(self, t: float) -> None:
        delay = self.wall(t) - time.perf_counter()
        if delay > 0:
            time.sleep(delay)


# ---------------------------------------------------------------------------------------------
# Datagram formats


def pack_raw(values) -> bytes:
    """N float64, little-endian, no header (Simulink/QUARC)."""
    return np.ascontiguousarray(values, dtype="<f8").tobytes()


def _check_finite(v: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(v)):
        raise PacketError("non_finite", "datagram holds NaN or inf")
    return v


def unpack_raw(data: bytes, n: int | None = None) -> np.ndarray:
    """The float64 vector of a raw datagram; ``n`` the expected count (else any whole count)."""
    size = len(data)
    if size > 8 * MAX_DOUBLES:
        raise PacketError("oversized", f"datagram of {size} bytes (at most {8 * MAX_DOUBLES})")
    if size == 0 or size % 8 or (n is not None and size != 8 * n):
        want = f"{8 * n}" if n is not None else "a multiple of 8"
        raise PacketError("size", f"datagram of {size} bytes, expected {want}")
    return _check_finite(np.frombuffer(data, dtype="<f8").astype(float))


@dataclass(frozen=True, eq=False)
class Packet:
    """A received (or to be sent) message: payload, kind, sequence number, sender's stamp.

    Raw datagrams have ``kind=None``, ``seq=None`` and ``stamp=None``.
    """

    values: np.ndarray
    kind: Kind | None = None
    seq: int | None = None
    stamp: float | None = None


def pack_framed(kind, seq: int, stamp: float, values) -> bytes:
    """A framed datagram (module docstring)."""
    payload = pack_raw(values)
    head = FRAME_HEADER.pack(MAGIC, VERSION, int(kind), len(payload) // 8, seq & 0xFFFFFFFF,
                             float(stamp))  # fmt: skip
    body = head + payload
    return body + _CRC.pack(zlib.crc32(body))


def unpack_framed(data: bytes, n: int | None = None) -> Packet:
    """Check and decode a framed datagram; ``n`` the expected payload count."""
    size = len(data)
    if size > FRAME_HEADER.size + 8 * MAX_DOUBLES + _CRC.size:
        raise PacketError("oversized", f"datagram of {size} bytes")
    if size < FRAME_HEADER.size + _CRC.size:
        raise PacketError("size", f"framed datagram of {size} bytes is shorter than a header")
    magic, version, kind, count, seq, stamp = FRAME_HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("magic", f"bad magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise PacketError("version", f"framed version {version}, expected {VERSION}")
    if size != FRAME_HEADER.size + 8 * count + _CRC.size:
        raise PacketError("size", f"datagram of {size} bytes does not hold {count} doubles")
    (crc,) = _CRC.unpack_from(data, size - _CRC.size)
    if crc != zlib.crc32(data[: size - _CRC.size]):
        raise PacketError("crc", "CRC32 mismatch")
    try:
        kind = Kind(kind)
    except ValueError:
        raise PacketError("kind", f"unknown kind {kind}") from None
    if n is not None and count != n:
        raise PacketError("size", f"{count} doubles, expected {n}")
    if not math.isfinite(stamp):
        raise PacketError("non_finite", "stamp is NaN or inf")
    values = np.frombuffer(data, dtype="<f8", count=count, offset=FRAME_HEADER.size).astype(float)
    return Packet(_check_finite(values), kind, seq, stamp)


class SequenceTracker:
    """Loss, reordering and duplicates of a framed stream, from its sequence numbers.

    A number above the highest seen is new (the gap counted as lost); one at or below it is a
    duplicate if it was seen (within the last ``window``), else a late (reordered) datagram,
    which also takes one back from the lost count. Late and duplicate datagrams are dropped.
    """

    def __init__(self, window: int = 1024):
        self.window = int(window)
        self.highest: int | None = None
        self._seen: deque[int] = deque(maxlen=self.window)
        self._seen_set: set[int] = set()
        self.lost = self.reordered = self.duplicates = 0

    def _remember(self, seq: int) -> None:
        if len(self._seen) == self._seen.maxlen:
            self._seen_set.discard(self._seen[0])
        self._seen.append(seq)
        self._seen_set.add(seq)

    def accept(self, seq: int) -> str:
        """``"new"``, ``"late"`` or ``"duplicate"``."""
        if self.highest is None or seq > self.highest:
            if self.highest is not None:
                self.lost += seq - self.highest - 1
            self.highest = seq
            self._remember(seq)
            return "new"
        if seq in self._seen_set:
            self.duplicates += 1
            return "duplicate"
        self.reordered += 1
        self.lost = max(self.lost - 1, 0)
        self._remember(seq)
        return "late"


@dataclass
class LinkStats:
    """Counters of one link (``rejected`` by reason, see :class:`PacketError`)."""

    sent: int = 0
    received: int = 0
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)
    lost: int = 0
    reordered: int = 0
    duplicates: int = 0
    kernel_drops: int | None = None  # datagrams the kernel dropped (receive buffer full)

    def as_dict(self) -> dict:
        return {
            "sent": self.sent,
            "received": self.received,
            "accepted": self.accepted,
            "rejected": dict(self.rejected),
            "rejected_total": int(sum(self.rejected.values())),
            "lost": self.lost,
            "reordered": self.reordered,
            "duplicates": self.duplicates,
            "kernel_drops": self.kernel_drops,
        }


# ---------------------------------------------------------------------------------------------
# The joint-state layout


class StateLayout:
    """Which joint-state fields a state datagram holds, in order: ``q``, ``q,qd`` or ``t,q,qd``.

    ``t`` is the controller's clock [s], ``q`` joint angles [rad], ``qd`` joint rates [rad/s].
    """

    CHOICES = ("q", "q,qd", "t,q,qd")

    def __init__(self, spec: str = "q,qd", n_joints: int = 6):
        spec = str(spec).replace(" ", "")
        if spec not in self.CHOICES:
            raise InputError(f"unknown state layout {spec!r}; known: {', '.join(self.CHOICES)}")
        self.spec, self.n = spec, int(n_joints)
        self.fields = tuple(spec.split(","))
        self.size = sum(1 if f == "t" else self.n for f in self.fields)

    def pack(self, t: float, q, qd) -> np.ndarray:
        parts = {"t": [t], "q": q, "qd": qd}
        return np.concatenate([np.asarray(parts[f], dtype=float) for f in self.fields])

    def unpack(self, v) -> tuple[float | None, np.ndarray, np.ndarray | None]:
        """``(t or None, q, qd or None)``."""
        v = np.asarray(v, dtype=float)
        if v.shape != (self.size,):
            raise InputError(f"state of {v.size} values, layout {self.spec} needs {self.size}")
        out, i = {}, 0
        for f in self.fields:
            k = 1 if f == "t" else self.n
            out[f] = v[i : i + k]
            i += k
        t = float(out["t"][0]) if "t" in out else None
        return t, out["q"].copy(), None if "qd" not in out else out["qd"].copy()


# ---------------------------------------------------------------------------------------------
# The socket


class UDPLink:
    """One UDP socket exchanging float64 vectors, raw or framed (module docstring).

    Parameters
    ----------
    local : (host, port) or str
        Where to bind; default ``127.0.0.1:0`` (any free port on loopback).
    remote : (host, port) or str, optional
        Default destination of :meth:`send`.
    framed : bool
        Framed datagrams (sequence, stamp, CRC32) instead of raw Simulink vectors.
    recv_count : int, optional
        Expected doubles per received datagram; others are rejected (``size``/``oversized``).
    clock : callable () -> float, optional
        Stamps of framed datagrams (default ``time.monotonic``).

    Every received datagram is counted in :attr:`stats`; a bad one is filed under its reason
    and skipped, never raised; the kernel's drops are read with each datagram (Linux,
    ``stats.kernel_drops``). Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        local=(LOOPBACK, 0),
        remote=None,
        *,
        framed: bool = False,
        recv_count: int | None = None,
        clock=None,
    ):
        self.local_request = parse_address(local)
        self.remote = None if remote is None else parse_address(remote)
        self.framed = bool(framed)
        self.recv_count = recv_count
        self.clock = clock or time.monotonic
        self.stats = LinkStats()
        self.tracker = SequenceTracker()
        self.last_error: PacketError | None = None
        self._seq = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(self.local_request)
        except OSError as exc:
            self.sock.close()
            raise InputError(
                f"cannot bind UDP {format_address(self.local_request)}: {exc}"
            ) from None
        self.sock.setblocking(False)
        self._cmsg = 0
        if _SO_RXQ_OVFL is not None:
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._cmsg = socket.CMSG_SPACE(_DROPS.size)
                self.stats.kernel_drops = 0
            except (OSError, AttributeError):  # not this kernel: the drops stay unknown (None)
                pass

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        return self.sock.getsockname()[:2]

    # -- sending --------------------------------------------------------------------------------

    def encode(self, values, kind=Kind.JOINT_VELOCITY) -> bytes:
        """The datagram :meth:`send` would send next (framed: takes a sequence number)."""
        if not self.framed:
            return pack_raw(values)
        data = pack_framed(kind, self._seq, self.clock(), values)
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return data

    def send(self, values, kind=Kind.JOINT_VELOCITY, to=None) -> int:
        """Send one vector to ``to`` (default :attr:`remote`); bytes sent (0 if it failed)."""
        return self.send_bytes(self.encode(values, kind), to)

    def send_bytes(self, data: bytes, to=None) -> int:
        dest = self.remote if to is None else parse_address(to)
        if dest is None:
            raise InputError("no destination: give the link a remote address")
        try:
            n = self.sock.sendto(data, dest)
        except OSError as exc:  # e.g. ECONNREFUSED reported from an earlier datagram
            if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                return 0
            raise
        self.stats.sent += 1
        return n

    # -- receiving ------------------------------------------------------------------------------

    def recv_datagram(self) -> tuple[bytes, tuple]:
        """One waiting datagram and its sender, as ``socket.recvfrom`` (BlockingIOError when
        none waits), noting the kernel's drop count that comes with it."""
        if not self._cmsg:
            return self.sock.recvfrom(MAX_DATAGRAM + 1)
        data, anc, _flags, addr = self.sock.recvmsg(MAX_DATAGRAM + 1, self._cmsg)
        for level, kind, payload in anc:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(payload) >= 4:
                drops = _DROPS.unpack_from(payload)[0]  # the socket's total so far
                self.stats.kernel_drops = max(self.stats.kernel_drops, drops)
        return data, addr

    def recv(self, timeout: float = 0.0) -> tuple[Packet, tuple[str, int]] | None:
        """The next valid message and its sender, waiting up to ``timeout`` s; None if none.

        Bad, late and duplicate datagrams are counted and skipped.
        """
        deadline = time.perf_counter() + max(timeout, 0.0)
        while True:
            try:
                data, addr = self.recv_datagram()
            except (BlockingIOError, InterruptedError):
                left = deadline - time.perf_counter()
                if left <= 0:
                    return None
                select.select([self.sock], [], [], left)
                continue
            except ConnectionRefusedError:  # an ICMP error of an earlier send
                continue
            msg = self.decode(data)
            if msg is not None:
                return msg, addr[:2]

    def decode(self, data: bytes) -> Packet | None:
        """Check one datagram, update the counters; the packet, or None if dropped."""
        st = self.stats
        st.received += 1
        try:
            if self.framed:
                pkt = unpack_framed(data, self.recv_count)
            else:
                pkt = Packet(unpack_raw(data, self.recv_count))
        except PacketError as exc:
            st.rejected[exc.reason] += 1
            self.last_error = exc
            return None
        if pkt.seq is not None:
            verdict = self.tracker.accept(pkt.seq)
            st.lost, st.reordered = self.tracker.lost, self.tracker.reordered
            st.duplicates = self.tracker.duplicates
            if verdict != "new":
                return None
        st.accepted += 1
        return pkt

    def drain(self) -> tuple[Packet, tuple[str, int]] | None:
        """Read every waiting datagram; the newest valid one (or None)."""
        last = None
        while (msg := self.recv(0.0)) is not None:
            last = msg
        return last

    # -- lifetime -------------------------------------------------------------------------------

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> UDPLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
