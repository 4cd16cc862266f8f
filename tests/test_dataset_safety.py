"""Data-set generation never fills a disk or leaves a half-made run behind by surprise:
the room is checked before anything is written, a failure before the first finished chunk
removes what was allocated, and a second run into the same output is refused."""

import errno
import fcntl
import hashlib

import pytest
from typer.testing import CliRunner

import momentvs.datasets.generate as gen
from momentvs.cli import app
from momentvs.errors import InputError

EXACT = dict(mode="exact", seed=1, chunk_size=500)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_no_room_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    real = gen.shutil.disk_usage
    monkeypatch.setattr(gen.shutil, "disk_usage", lambda p: real(p)._replace(free=10_000))
    out = tmp_path / "d.npz"
    with pytest.raises(InputError, match="needs .* GB .* nothing was written"):
        gen.generate(out, 2000, **EXACT)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    assert gen.generate(out, 2000, **EXACT).n == 2000  # the next run works


def test_a_full_disk_while_allocating_leaves_the_disk_as_it_was(tmp_path, monkeypatch):
    def full(fd, offset, size):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(gen.os, "posix_fallocate", full)
    out = tmp_path / "d.npz"
    with pytest.raises(InputError, match="no room"):
        gen.generate(out, 2000, **EXACT)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    gen.generate(out, 2000, **EXACT)
    assert out.is_file() and not (tmp_path / "d.npz.parts").exists()


def test_a_failure_before_the_first_chunk_removes_the_run(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(gen, "_compute", broken)
    out = tmp_path / "d.npz"
    with pytest.raises(OSError):
        gen.generate(out, 2000, **EXACT)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_run_keeps_its_chunks_and_a_concurrent_resume_is_refused(tmp_path):
    whole = tmp_path / "whole.npz"
    gen.generate(whole, 2000, **EXACT)
    out = tmp_path / "d.npz"
    with pytest.raises(KeyboardInterrupt):
        gen.generate(out, 2000, stop_after_chunks=1, **EXACT)
    parts = tmp_path / "d.npz.parts"
    assert parts.is_dir()  # a finished chunk: kept for --resume
    with open(parts / "lock", "w") as held:  # another run holds the output
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(InputError, match="in use by another run"):
            gen.generate(out, 2000, resume=True, **EXACT)
    s = gen.generate(out, 2000, resume=True, **EXACT)
    assert s.chunks_reused >= 1 and _sha(out) == _sha(whole)


@pytest.mark.parametrize("n, message", [("1e11", "--n"), ("100000000000", "GB")])
def test_impossible_sizes_exit_2_and_leave_nothing(tmp_path, n, message):
    out = tmp_path / "d.npz"
    r = CliRunner().invoke(app, ["dataset", "generate", "--n", n, "--exact", "--out", str(out)])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and message in r.stderr, r.output
    assert list(tmp_path.iterdir()) == []
