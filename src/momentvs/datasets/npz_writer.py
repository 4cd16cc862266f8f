"""An uncompressed ``.npz`` written in place: layout first, rows at their offsets, headers last.

A ``.npz`` is a zip archive (stored, not compressed) of ``.npy`` members. When the dtype and
shape of every large member are known in advance, so are the offset of its data and of each of
its rows in the file: writers put their rows there with ``os.pwrite`` (which releases the GIL)
and take the CRC-32 of what they wrote; a member's CRC is then combined from those of its
pieces (:func:`crc32_combine`) and the zip records come last (:meth:`NpzLayout.finish`). Every
member has zip64 sizes and offsets (PKWARE APPNOTE 4.5.3), so members and the file may exceed
4 GiB. Records and the fixed time stamp (1980-01-01) make the file a function of its contents.
"""

from __future__ import annotations

import functools
import io
import os
import struct
import zipfile

import numpy as np

from momentvs.errors import InputError

__all__ = ["NpzLayout", "crc32", "crc32_combine", "pread_crc32", "pwrite_all"]

try:  # ISA-L's CRC-32 (the same checksum, 3x zlib's speed with carry-less multiplies)
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same values
    from zlib import crc32

_POLY = 0xEDB88320  # CRC-32 (zip, zlib), bit-reflected
_U32, _U16 = 0xFFFFFFFF, 0xFFFF
_VERSION = 45  # zip64
_DATE = (1 << 5) | 1  # 1980-01-01, MS-DOS date; time 00:00
_ATTR = 0o600 << 16  # -rw------- (as zipfile's writer)
_LOCAL_EXTRA = struct.Struct("<HHQQ")  # zip64 extra of a local header: sizes
_CENTRAL_EXTRA = struct.Struct("<HHQQQ")  # of a central directory entry: sizes, offset


# ---------------------------------------------------------------------------------------------
# CRC-32 of a concatenation (zlib's crc32_combine, the GF(2) matrix method)


def _gf2_times(mat: list[int], vec: int) -> int:
    """The 32x32 GF(2) matrix ``mat`` (columns as integers) times the vector ``vec``."""
    out, i = 0, 0
    while vec:
        if vec & 1:
            out ^= mat[i]
        vec >>= 1
        i += 1
    return out


def _gf2_square(mat: list[int]) -> list[int]:
    return [_gf2_times(mat, col) for col in mat]


@functools.cache
def _zero_ops() -> tuple[list[int], ...]:
    """Operators that run a CRC register over ``2^k`` zero bytes, k = 0 .. 63."""
    op = [_POLY] + [1 << i for i in range(31)]  # one zero bit: shift right, fold bit 0 in
    for _ in range(3):  # 2, 4, 8 bits
        op = _gf2_square(op)
    ops = [op]
    for _ in range(63):
        ops.append(_gf2_square(ops[-1]))
    return tuple(ops)


def crc32_combine(crc1: int, crc2: int, len2: int) -> int:
    """CRC-32 of ``A + B`` from ``crc1 = crc32(A)``, ``crc2 = crc32(B)`` and ``len(B)``.

    ``crc32(A + B)`` is ``crc1`` run over ``len(B)`` zero bytes, xor ``crc2`` (the register's
    initial and final inversions cancel); running over ``2^k`` zero bytes is a linear map of
    the register, squared from one zero bit.
    """
    if len2 < 0 or len2 >= 1 << 64:
        raise InputError(f"length must be in [0, 2^64), got {len2}")
    k = 0
    while len2:
        if len2 & 1:
            crc1 = _gf2_times(_zero_ops()[k], crc1)
        len2 >>= 1
        k += 1
    return crc1 ^ crc2


# ---------------------------------------------------------------------------------------------
# Layout and records


def pwrite_all(fd: int, data, offset: int) -> None:
    """Write all of the buffer ``data`` at ``offset`` (``os.pwrite`` may write less)."""
    view = memoryview(data).cast("B")
    while view:
        k = os.pwrite(fd, view, offset)
        view, offset = view[k:], offset + k


def pread_crc32(fd: int, offset: int, length: int, piece: int = 1 << 23) -> int:
    """CRC-32 of ``length`` bytes of the file at ``offset``, read in pieces (a short file
    gives the CRC of what is there)."""
    crc = 0
    while length > 0:
        data = os.pread(fd, min(piece, length), offset)
        if not data:
            break
        crc = crc32(data, crc)
        offset, length = offset + len(data), length - len(data)
    return crc


def _npy_header(dtype: np.dtype, shape: tuple) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {
        "descr": np.lib.format.dtype_to_descr(np.dtype(dtype)),
        "fortran_order": False,
        "shape": tuple(int(s) for s in shape),
    })  # fmt: skip
    return buf.getvalue()


def _local_header(name: bytes, crc: int, size: int) -> bytes:
    head = struct.pack(zipfile.structFileHeader, zipfile.stringFileHeader, _VERSION, 0, 0,
                       zipfile.ZIP_STORED, 0, _DATE, crc, _U32, _U32, len(name),
                       _LOCAL_EXTRA.size)  # fmt: skip
    return head + name + _LOCAL_EXTRA.pack(1, 16, size, size)


def _local_size(name: bytes) -> int:
    return zipfile.sizeFileHeader + len(name) + _LOCAL_EXTRA.size


def _central_entry(name: bytes, crc: int, size: int, offset: int) -> bytes:
    head = struct.pack(zipfile.structCentralDir, zipfile.stringCentralDir, _VERSION, 3, _VERSION,
                       0, 0, zipfile.ZIP_STORED, 0, _DATE, crc, _U32, _U32, len(name),
                       _CENTRAL_EXTRA.size, 0, 0, 0, _ATTR, _U32)  # fmt: skip
    return head + name + _CENTRAL_EXTRA.pack(1, 24, size, size, offset)


def _end_records(count: int, cd_offset: int, cd_size: int) -> bytes:
    """Zip64 end of central directory record and locator, then the classic end record."""
    rec64 = struct.pack(zipfile.structEndArchive64, zipfile.stringEndArchive64,
                        zipfile.sizeEndCentDir64 - 12, _VERSION, _VERSION, 0, 0, count, count,
                        cd_size, cd_offset)  # fmt: skip
    loc = struct.pack(zipfile.structEndArchive64Locator, zipfile.stringEndArchive64Locator, 0,
                      cd_offset + cd_size, 1)  # fmt: skip
    end = struct.pack(zipfile.structEndArchive, zipfile.stringEndArchive, 0, 0,
                      min(count, _U16), min(count, _U16), min(cd_size, _U32),
                      min(cd_offset, _U32), 0)  # fmt: skip
    return rec64 + loc + end


class NpzLayout:
    """Where the rows of the ``.npz`` members ``columns`` go: ``name -> (dtype, row shape)``,
    ``n`` rows each, in this order at the start of the file; small members follow at
    :meth:`finish`."""

    def __init__(self, columns: dict[str, tuple], n: int):
        self.n = int(n)
        self.columns = {k: (np.dtype(dt), tuple(shape)) for k, (dt, shape) in columns.items()}
        self.headers, self.starts, self.data = {}, {}, {}
        pos = 0
        for name, (dt, shape) in self.columns.items():
            self.headers[name] = _npy_header(dt, (self.n, *shape))
            self.starts[name] = pos
            self.data[name] = pos + _local_size(self._arc(name)) + len(self.headers[name])
            pos = self.data[name] + self.n * self.row_bytes(name)
        self.size = pos

    @staticmethod
    def _arc(name: str) -> bytes:
        return f"{name}.npy".encode("ascii")

    def row_bytes(self, name: str) -> int:
        dt, shape = self.columns[name]
        return dt.itemsize * int(np.prod(shape, dtype=np.int64))

    def offset(self, name: str, row: int) -> int:
        """File offset of row ``row`` of member ``name``."""
        return self.data[name] + row * self.row_bytes(name)

    def signature(self) -> list:
        """What the offsets depend on (for a journal to check)."""
        return [self.n, [[k, str(dt), list(s)] for k, (dt, s) in self.columns.items()]]

    def finish(self, fd: int, crcs: dict[str, list[tuple[int, int]]],
               small: dict[str, np.ndarray]) -> int:  # fmt: skip
        """Write the records: ``crcs[name]`` are the ``(crc, length)`` of the member's rows in
        file order (all of them), ``small`` the members that follow. The file's size."""
        entries, pos = [], self.size
        for name in self.columns:
            head = self.headers[name]
            crc, total = crc32(head), len(head)
            for c, length in crcs[name]:
                crc, total = crc32_combine(crc, c, length), total + length
            if total != len(head) + self.n * self.row_bytes(name):
                raise InputError(f"member {name!r}: rows written do not cover the array")
            pwrite_all(fd, _local_header(self._arc(name), crc, total) + head, self.starts[name])
            entries.append(_central_entry(self._arc(name), crc, total, self.starts[name]))
        for name, arr in small.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            body = buf.getvalue()
            crc = crc32(body)
            pwrite_all(fd, _local_header(self._arc(name), crc, len(body)) + body, pos)
            entries.append(_central_entry(self._arc(name), crc, len(body), pos))
            pos += _local_size(self._arc(name)) + len(body)
        cd = b"".join(entries)
        tail = cd + _end_records(len(entries), pos, len(cd))
        pwrite_all(fd, tail, pos)
        os.ftruncate(fd, pos + len(tail))
        return pos + len(tail)
