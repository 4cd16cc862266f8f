"""The UDP link (thesis 3.3.3): raw Simulink vectors, framed datagrams, sequence tracking.

Loopback only: every socket binds 127.0.0.1 and is closed.
"""

from __future__ import annotations

import socket
import struct
import sys
import time

import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.io.udp import (
    FRAME_HEADER,
    LOOPBACK,
    Kind,
    PacketError,
    SequenceTracker,
    SimClock,
    StateLayout,
    UDPLink,
    pack_framed,
    pack_raw,
    parse_address,
    unpack_framed,
    unpack_raw,
)


def test_raw_is_little_endian_float64_without_header():
    assert pack_raw([1.0]) == bytes.fromhex("000000000000f03f")
    v = [0.5, -2.0, 3.25, 1e-9, 0.0, 7.0]
    data = pack_raw(v)
    assert len(data) == 48
    assert data == struct.pack("<6d", *v)
    np.testing.assert_array_equal(unpack_raw(data, 6), v)


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"\x00" * 7, "size"),
        (pack_raw(np.zeros(5)), "size"),
        (pack_raw(np.zeros(7)), "size"),
        (b"", "size"),
        (b"\x00" * 5000, "oversized"),
        (pack_raw([0, 0, np.nan, 0, 0, 0]), "non_finite"),
        (pack_raw([0, np.inf, 0, 0, 0, 0]), "non_finite"),
    ],
)
def test_raw_rejects(data, reason):
    with pytest.raises(PacketError) as info:
        unpack_raw(data, 6)
    assert info.value.reason == reason


def test_framed_round_trip_and_layout():
    data = pack_framed(Kind.JOINT_STATE, 41, 1.5, np.arange(12.0))
    assert len(data) == FRAME_HEADER.size + 12 * 8 + 4 == 20 + 96 + 4
    assert data[:4] == b"MVS1"
    pkt = unpack_framed(data, 12)
    assert (pkt.kind, pkt.seq, pkt.stamp) == (Kind.JOINT_STATE, 41, 1.5)
    np.testing.assert_array_equal(pkt.values, np.arange(12.0))


def test_framed_rejects():
    good = pack_framed(Kind.JOINT_VELOCITY, 1, 0.0, np.zeros(6))
    flipped = bytearray(good)
    flipped[25] ^= 0x01
    cases = {
        "crc": bytes(flipped),
        "magic": b"XXXX" + good[4:],
        "size": good[:-9],
        "oversized": good + b"\x00" * 4000,
        "non_finite": pack_framed(Kind.JOINT_VELOCITY, 2, 0.0, [np.nan] * 6),
    }
    for reason, data in cases.items():
        with pytest.raises(PacketError) as info:
            unpack_framed(data, 6)
        assert info.value.reason == reason, reason
    with pytest.raises(PacketError) as info:
        unpack_framed(pack_framed(Kind.JOINT_VELOCITY, 3, 0.0, np.zeros(5)), 6)
    assert info.value.reason == "size"


def test_sequence_tracker_counts_loss_reordering_duplicates():
    tr = SequenceTracker()
    verdicts = [tr.accept(s) for s in (0, 1, 3, 4, 2, 4, 7, 8, 8)]
    assert verdicts == ["new", "new", "new", "new", "late", "duplicate", "new", "new", "duplicate"]
    assert tr.reordered == 1  # 2 came after 4
    assert tr.duplicates == 2
    assert tr.lost == 2  # 5 and 6 (2 arrived late, so it is not lost)


def test_parse_address_defaults_to_loopback():
    assert parse_address("5005") == (LOOPBACK, 5005)
    assert parse_address(":5005") == (LOOPBACK, 5005)
    assert parse_address("udp://127.0.0.1:6000") == ("127.0.0.1", 6000)
    for bad in ("127.0.0.1:x", "127.0.0.1:70000", "host:"):
        with pytest.raises(InputError):
            parse_address(bad)


def test_state_layouts():
    q, qd = np.arange(6.0), -np.arange(6.0)
    for spec, size in (("q", 6), ("q,qd", 12), ("t,q,qd", 13)):
        lay = StateLayout(spec)
        assert lay.size == size
        t, q2, qd2 = lay.unpack(lay.pack(2.5, q, qd))
        np.testing.assert_array_equal(q2, q)
        assert (t == 2.5) if "t" in spec else t is None
        assert (qd2 is None) if "qd" not in spec else np.array_equal(qd2, qd)
    with pytest.raises(InputError):
        StateLayout("qd,q")


def test_sim_clock_runs_k_times_faster():
    clk = SimClock(20.0)
    t0 = time.perf_counter()
    clk.sleep_until(1.0)  # 1 simulated second = 50 ms
    wall = time.perf_counter() - t0
    assert 0.045 <= wall < 0.5
    assert clk() >= 1.0
    with pytest.raises(InputError):
        SimClock(0.0)


@pytest.mark.parametrize("framed", [False, True])
def test_link_loopback_counts_bad_datagrams(framed):
    with UDPLink(framed=framed, recv_count=6) as rx, UDPLink(remote=None, framed=framed) as tx:
        assert rx.address[0] == LOOPBACK and tx.address[0] == LOOPBACK
        tx.remote = rx.address
        tx.send(np.arange(6.0), Kind.JOINT_VELOCITY)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            raw.sendto(b"\x01\x02\x03", rx.address)  # malformed
            raw.sendto(b"\x00" * 3000, rx.address)  # oversized
            raw.sendto(pack_raw([np.nan] * 6), rx.address)  # NaN (raw) / bad magic (framed)
        finally:
            raw.close()
        tx.send(np.ones(6), Kind.JOINT_VELOCITY)
        got = []
        deadline = time.perf_counter() + 2.0
        while len(got) < 2 and time.perf_counter() < deadline:
            msg = rx.recv(0.1)
            if msg is not None:
                got.append(msg[0].values)
        np.testing.assert_array_equal(got[0], np.arange(6.0))
        np.testing.assert_array_equal(got[1], np.ones(6))
        st = rx.stats
        assert st.accepted == 2 and st.received == 5
        assert sum(st.rejected.values()) == 3
        assert st.rejected["oversized"] == 1
        assert st.rejected["non_finite" if not framed else "magic"] == 1
        if framed:
            assert got and st.lost == 0


def test_link_framed_drops_late_and_duplicate():
    with UDPLink(framed=True, recv_count=6) as rx, UDPLink(framed=True) as tx:
        datagrams = [tx.encode(np.full(6, float(i))) for i in range(5)]
        for i in (0, 2, 1, 2, 4):  # 1 late, 2 duplicated, 3 lost
            tx.send_bytes(datagrams[i], rx.address)
        vals = []
        deadline = time.perf_counter() + 2.0
        while rx.stats.received < 5 and time.perf_counter() < deadline:
            msg = rx.recv(0.05)
            if msg is not None:
                vals.append(msg[0].values[0])
        assert vals == [0.0, 2.0, 4.0]
        st = rx.stats
        assert (st.reordered, st.duplicates, st.lost) == (1, 1, 1)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RXQ_OVFL is Linux's")
def test_link_counts_the_kernels_drops():
    with UDPLink(recv_count=6) as rx, UDPLink() as tx:
        assert rx.stats.kernel_drops == 0 and rx.stats.as_dict()["kernel_drops"] == 0
        rx.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)  # room for a few
        for _ in range(200):
            tx.send(np.zeros(6), to=rx.address)
        while rx.recv(0.0) is not None:  # what was queued carries no drop count yet
            pass
        tx.send(np.ones(6), to=rx.address)
        msg = rx.recv(1.0)
        assert msg is not None and msg[0].values[0] == 1.0
        assert 150 < rx.stats.kernel_drops < 200
        assert rx.stats.accepted + rx.stats.kernel_drops == 201
