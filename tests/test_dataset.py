"""Data sets of thesis 3.4: pose sampler, generation (exact and rendered), schema, loading."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli.dataset import dataset_app
from momentvs.datasets.generate import exact_samples, generate
from momentvs.datasets.info import summarize
from momentvs.datasets.sampler import PoseSampler, thesis_poses
from momentvs.datasets.split import random_split, thesis_split
from momentvs.datasets.store import SCHEMA_VERSION, concat, load_dataset, save_dataset
from momentvs.errors import InputError
from momentvs.geometry import invert, pose_to_thesis
from momentvs.moments import polygon_moments
from momentvs.setup.reference import TABLES_PATH as TABLES

runner = CliRunner()


@pytest.fixture(scope="module")
def sampler():
    return PoseSampler("pin", "d415-640x480")


@pytest.fixture(scope="module")
def exact_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "exact.npz"
    generate(out, 3000, seed=7, mode="exact", chunk_size=1000)
    return out


# -- sampler (3.4, Table 3.2) -----------------------------------------------------------------


def test_derived_tilt_limits(sampler):
    lim = sampler.limits.degrees()
    assert lim["rx_near"] < lim["rx_far"] and lim["ry_near"] < lim["ry_far"]
    assert lim["rx_near"] < lim["ry_near"]  # the vertical field of view is the narrower
    assert lim["rx_near"] == pytest.approx(7.44, abs=0.01)
    assert lim["ry_far"] == pytest.approx(22.31, abs=0.01)


def test_desired_and_poses_a_to_e_lie_in_the_distribution(sampler):
    poses = thesis_poses()
    T = np.stack(list(poses.values()))
    assert sampler.contains(T).all(), dict(zip(poses, sampler.contains(T), strict=True))
    p = sampler.parameters(poses["desired"])
    assert np.degrees(p["theta"][0]) == pytest.approx(90.0)
    assert not sampler.contains(np.eye(4))[0]  # camera at the base, looking up


def test_sampled_poses_in_view_and_within_table_5_4(sampler):
    T, rejected = sampler.sample(20000, np.random.default_rng(3))
    assert rejected > 0  # the limits do not guarantee the view: step 5 rejects some
    assert sampler.in_view(T).all() and sampler.contains(T).all()
    P = pose_to_thesis(T)
    box = [(207.5, 407.5), (-150, 150), (150, 500)]
    for k, (lo, hi) in enumerate(box):
        assert lo <= P[:, k].min() < lo + 5 and hi - 5 < P[:, k].max() <= hi
    if TABLES.is_file():
        ranges = json.loads(TABLES.read_text())["table_5_4_output_ranges"]
    else:
        ranges = {"x_mm": [157.5, 411.54], "y_mm": [-150, 150], "z_mm": [150, 500],
                  "rx_deg": [129.91, 240.5], "ry_deg": [-55.03, 56.65],
                  "rz_deg": [-117.36, 129.11]}  # fmt: skip
    for k, key in enumerate(["x_mm", "y_mm", "z_mm"]):
        lo, hi = ranges[key]
        assert lo <= P[:, k].min() and P[:, k].max() <= hi
    # rotations: the thesis' ends within 15 deg for rx, ry; rz (90 deg wide in Table 3.2)
    # inside Table 5.4's, whose 246 deg come from the real data recorded during motion
    for k, key in ((3, "rx_deg"), (4, "ry_deg")):
        lo, hi = ranges[key]
        assert abs(P[:, k].min() - lo) < 15 and abs(P[:, k].max() - hi) < 15
    lo, hi = ranges["rz_deg"]
    assert lo <= P[:, 5].min() and P[:, 5].max() <= hi


def test_sampler_is_deterministic(sampler):
    a, _ = sampler.sample(100, np.random.default_rng(1))
    b, _ = sampler.sample(100, np.random.default_rng(1))
    assert np.array_equal(a, b)


# -- generation -------------------------------------------------------------------------------


def _exact_from_stored(ds, i):
    """Moments of the stored outline seen from the stored pose, computed independently."""
    T = invert(ds["camera_pose"][i]) @ ds.target_poses()[i]
    pts = ds["outline"] @ T[:3, :2].T + T[:3, 3]
    return polygon_moments(pts[:, :2] / pts[:, 2:], order=5, check=True)


def test_exact_moments_agree_with_stored_outline_and_pose(exact_file):
    ds = load_dataset(exact_file)
    assert ds.n == 3000 and ds["valid"].all()
    for i in (0, 1234, 2999):
        mom = _exact_from_stored(ds, i)
        np.testing.assert_allclose(ds["m"][i], mom.m, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(ds["mu"][i], mom.mu, rtol=1e-7, atol=1e-15)
    np.testing.assert_allclose(ds["pose"], pose_to_thesis(ds["camera_pose"]))
    K = ds.intrinsics
    np.testing.assert_allclose(ds["area_px"], ds["m"][:, 0, 0] * K.fx * K.fy)
    # the plane: 1/Z of the target's centre at its image
    T = invert(ds["camera_pose"][5]) @ ds["target_pose"]
    x, y = T[0, 3] / T[2, 3], T[1, 3] / T[2, 3]
    A, B, C = ds["plane"][5]
    assert A * x + B * y + C == pytest.approx(1.0 / T[2, 3])
    assert ds.meta["schema_version"] == SCHEMA_VERSION and ds.meta["seed"] == 7


def test_rendered_moments_agree_with_exact(tmp_path):
    out = tmp_path / "r.npz"
    s = generate(out, 40, seed=2, mode="render", chunk_size=20, profile="clean", moments="binary")
    ds = load_dataset(out)
    assert s.n == 40 and ds.meta["source"] == "render" and ds.meta["profile"] == "clean"
    ok = np.flatnonzero(ds["valid"])
    assert len(ok) >= 38
    K = ds.intrinsics
    for i in ok[:10]:
        mom = _exact_from_stored(ds, i)
        assert ds["m"][i, 0, 0] == pytest.approx(mom.m[0, 0], rel=0.01)
        dx = (ds["m"][i, 1, 0] / ds["m"][i, 0, 0] - mom.xg) * K.fx
        dy = (ds["m"][i, 0, 1] / ds["m"][i, 0, 0] - mom.yg) * K.fy
        assert abs(dx) < 0.1 and abs(dy) < 0.1  # pixels
        assert ds["mu"][i, 2, 0] == pytest.approx(mom.mu[2, 0], rel=0.02)


def test_rendered_coverage_moments_are_stored_and_closer_to_exact(tmp_path):
    err = {}
    for moments in ("binary", "coverage"):
        out = tmp_path / f"{moments}.npz"
        generate(out, 12, seed=5, mode="render", chunk_size=12, moments=moments, profile="clean")
        ds = load_dataset(out)
        assert ds.meta["moments"] == moments
        K = ds.intrinsics
        e = []
        for i in np.flatnonzero(ds["valid"]):
            mom = _exact_from_stored(ds, i)
            e.append(abs(ds["m"][i, 1, 0] / ds["m"][i, 0, 0] - mom.xg) * K.fx)
        err[moments] = max(e)
    assert err["coverage"] < 0.01 < err["binary"]  # pixels: sub-pixel edges vs the mask
    with pytest.raises(InputError, match="moments must be"):
        generate(tmp_path / "x.npz", 4, mode="render", moments="soft")


def test_invalid_samples_keep_their_reason(sampler):
    T, _ = sampler.sample(3, np.random.default_rng(0))
    T[1, :3, 3] += T[1, :3, 0] * 0.2  # slide the camera sideways: target leaves the view
    T[2, :3, 3] += -T[2, :3, 2] * 3.0  # far away: too small
    r = exact_samples(sampler, T)
    assert r["reason"].tolist() == [0, 3, 1]


def _order_scaled_error(a, b):
    """Largest |a - b| per sample and moment order, relative to the largest |b| of that order."""
    order = np.add.outer(np.arange(6), np.arange(6))
    worst = 0.0
    for k in range(6):
        sel = order == k
        scale = np.abs(b[:, sel]).max(axis=1)
        err = np.abs(a - b)[:, sel].max(axis=1)
        assert np.all(err[scale == 0] == 0)  # mu10 = mu01 = 0 exactly
        worst = max(worst, float((err[scale > 0] / scale[scale > 0]).max(initial=0.0)))
    return worst


def test_compiled_exact_path_equals_the_numpy_reference():
    from momentvs.datasets.generate import GenerateConfig, compute_chunk

    cfg = GenerateConfig(5000, 11, "d415-640x480", "pin", "clean", "exact", 5000)
    ref = compute_chunk(cfg, 0, reference=True)
    fast = compute_chunk(cfg, 0)
    # same random numbers, same candidates accepted (BLAS may fuse multiply-adds: rounding)
    np.testing.assert_allclose(fast["camera_pose"], ref["camera_pose"], rtol=0, atol=1e-14)
    assert _order_scaled_error(fast["m"], ref["m"]) < 1e-12
    assert _order_scaled_error(fast["mu"], ref["mu"]) < 1e-12
    np.testing.assert_allclose(fast["area_px"], ref["area_px"], rtol=1e-12)
    np.testing.assert_allclose(fast["plane"], ref["plane"], rtol=1e-12)
    np.testing.assert_allclose(fast["pose"], ref["pose"], rtol=0, atol=1e-9)
    assert np.array_equal(fast["reason"], ref["reason"])
    assert np.array_equal(fast["valid"], ref["valid"])
    assert np.all(fast["mu"][:, 1, 0] == 0) and np.all(fast["mu"][:, 0, 1] == 0)
    assert set(fast) == set(ref) and all(fast[k].dtype == ref[k].dtype for k in ref)


def test_compiled_exact_fields_of_given_poses_and_threads(sampler):
    from momentvs.datasets.exact_kernel import exact_fields, sample_exact
    from momentvs.datasets.generate import MIN_AREA_PX

    T, _ = sampler.sample(203, np.random.default_rng(4))  # not a multiple of the lanes
    T[1, :3, 3] += T[1, :3, 0] * 0.5  # out of view
    T[2, :3, 3] += -T[2, :3, 2] * 3.0  # too small
    ref = exact_samples(sampler, T)
    one = exact_fields(sampler, T, MIN_AREA_PX, threads=1)
    two = exact_fields(sampler, T, MIN_AREA_PX, threads=2)
    for k in one:
        assert np.array_equal(one[k], two[k]), k  # bit for bit, whatever the threads
    assert one["reason"][:3].tolist() == [0, 3, 1]
    assert np.array_equal(one["reason"], ref["reason"])
    assert _order_scaled_error(one["m"], ref["m"]) < 1e-12
    assert _order_scaled_error(one["mu"], ref["mu"]) < 1e-12
    np.testing.assert_allclose(one["pose"], pose_to_thesis(T), rtol=0, atol=1e-9)
    a = sample_exact(sampler, 777, np.random.default_rng(9), MIN_AREA_PX, threads=1)
    b = sample_exact(sampler, 777, np.random.default_rng(9), MIN_AREA_PX, threads=2)
    assert np.array_equal(a[0], b[0]) and a[2] == b[2]
    assert all(np.array_equal(a[1][k], b[1][k]) for k in a[1])
    with pytest.raises(InputError, match="shape"):
        exact_fields(sampler, T[:, :3], MIN_AREA_PX)
    T[0, 0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        exact_fields(sampler, T, MIN_AREA_PX)


def test_sampled_fields_equal_the_fields_of_the_sampled_poses(sampler):
    from momentvs.datasets.exact_kernel import empty_outputs, exact_fields, sample_exact
    from momentvs.datasets.generate import MIN_AREA_PX

    for seed, n, threads in [(1, 9000, 1), (2, 4100, 2), (3, 31, 2), (4, 0, 1)]:
        T, fields, rejected = sample_exact(sampler, n, np.random.default_rng(seed), MIN_AREA_PX,
                                           threads=threads)  # fmt: skip
        T_ref, rejected_ref = sampler.sample(n, np.random.default_rng(seed))
        assert rejected == rejected_ref and (n < 4096 or rejected > 0)
        np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-14)
        again = exact_fields(sampler, T, MIN_AREA_PX, threads=1)
        assert all(np.array_equal(fields[k], again[k]) for k in again)  # bit for bit
        assert not np.any(fields["reason"] == 3)
    buf = empty_outputs(777)
    T, fields, _ = sample_exact(sampler, 777, np.random.default_rng(5), MIN_AREA_PX, out=buf)
    assert T is buf["camera_pose"] and fields["m"] is buf["m"]


def test_importing_momentvs_does_not_import_numba():
    import subprocess
    import sys

    code = ("import sys, momentvs, momentvs.datasets.generate, momentvs.cli; "
            "assert 'numba' not in sys.modules, 'numba imported'")  # fmt: skip
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_determinism_across_workers_exact_and_render(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    generate(a, 2500, seed=5, mode="exact", chunk_size=500, workers=1)
    generate(b, 2500, seed=5, mode="exact", chunk_size=500, workers=2)
    da, db = load_dataset(a), load_dataset(b)
    for k in ("camera_pose", "m", "mu", "plane", "pose", "reason"):
        assert np.array_equal(da[k], db[k], equal_nan=True), k
    assert a.read_bytes() == b.read_bytes()  # the same file, byte for byte
    c, d = tmp_path / "c.npz", tmp_path / "d.npz"
    generate(c, 24, seed=5, mode="render", profile="realistic", chunk_size=8, workers=1)
    generate(d, 24, seed=5, mode="render", profile="realistic", chunk_size=8, workers=2)
    dc, dd = load_dataset(c), load_dataset(d)
    for k in ("camera_pose", "m", "mu", "area_px", "reason"):
        assert np.array_equal(dc[k], dd[k], equal_nan=True), k
    assert c.read_bytes() == d.read_bytes()
    e = tmp_path / "e.npz"
    generate(e, 2500, seed=6, mode="exact", chunk_size=500)
    assert not np.array_equal(load_dataset(e)["camera_pose"], da["camera_pose"])


def test_resume_after_interruption_and_partial_chunk(tmp_path):
    ref = tmp_path / "ref.npz"
    generate(ref, 2000, seed=9, mode="exact", chunk_size=400)
    out = tmp_path / "out.npz"
    with pytest.raises(KeyboardInterrupt):
        generate(out, 2000, seed=9, mode="exact", chunk_size=400, stop_after_chunks=2)
    parts = tmp_path / "out.npz.parts"
    journal = (parts / "journal.jsonl").read_text().splitlines()
    assert not out.exists() and len(journal) == 1 + 2  # the layout, then the chunks done
    # chunk 1's rows damaged (as by a crash before they reached the disk), a line cut short
    with open(parts / "data.npz.partial", "r+b") as fh:
        fh.seek(_layout_offset(2000, "m", 400 + 7))
        fh.write(b"\0" * 64)
    with open(parts / "journal.jsonl", "a") as fh:
        fh.write("[3, [1, 2")
    with pytest.raises(InputError, match="--resume"):
        generate(out, 2000, seed=9, mode="exact", chunk_size=400)
    with pytest.raises(InputError, match="seed"):
        generate(out, 2000, seed=10, mode="exact", chunk_size=400, resume=True)
    s = generate(out, 2000, seed=9, mode="exact", chunk_size=400, resume=True)
    assert s.chunks_reused == 1 and s.chunks_done == 4 and not parts.exists()
    reasons = np.bincount(load_dataset(ref)["reason"], minlength=len(s.counts))
    assert list(s.counts.values()) == reasons.tolist()  # the reused chunk's counts included
    assert out.read_bytes() == ref.read_bytes()  # as if never interrupted


def _layout_offset(n, name, row):
    from momentvs.datasets.generate import _COLUMNS
    from momentvs.datasets.npz_writer import NpzLayout

    return NpzLayout(_COLUMNS, n).offset(name, row)


def test_interrupted_thread_pool_records_its_finished_chunks(tmp_path):
    out = tmp_path / "out.npz"
    with pytest.raises(KeyboardInterrupt):
        generate(out, 4000, seed=2, mode="exact", chunk_size=500, workers=2, stop_after_chunks=1)
    lines = (tmp_path / "out.npz.parts" / "journal.jsonl").read_text().splitlines()
    ks = [json.loads(line)[0] for line in lines[1:]]
    assert len(ks) == len(set(ks)) >= 1
    s = generate(out, 4000, seed=2, mode="exact", chunk_size=500, workers=2, resume=True)
    assert s.chunks_reused == len(ks) and s.chunks_done == 8 - len(ks)
    ref = tmp_path / "ref.npz"
    generate(ref, 4000, seed=2, mode="exact", chunk_size=500)
    assert out.read_bytes() == ref.read_bytes()


def test_generated_file_is_a_zip64_npz_with_good_crcs(exact_file):
    import struct

    from momentvs.datasets.generate import _COLUMNS

    with zipfile.ZipFile(exact_file) as zf:
        assert zf.testzip() is None  # every member's CRC-32 checks
        infos = zf.infolist()
        for info in infos:  # zip64 extra of the central directory: sizes and offset
            tag, size, usize, csize, offset = struct.unpack("<HHQQQ", info.extra)
            assert (tag, size, usize, csize) == (1, 24, info.file_size, info.compress_size)
            assert offset == info.header_offset and info.compress_type == zipfile.ZIP_STORED
        names = [i.filename for i in infos]
        assert names[: len(_COLUMNS)] == [f"{k}.npy" for k in _COLUMNS]
        m = zf.getinfo("m.npy")
        assert m.file_size > 3000 * 36 * 8 and m.file_size - 3000 * 36 * 8 <= 128  # + npy header
    raw = exact_file.read_bytes()
    assert raw[-22 - 20 - 56 : -22 - 20 - 52] == b"PK\x06\x06"  # zip64 end record, locator
    assert raw[-22 - 20 : -22 - 16] == b"PK\x06\x07"
    with np.load(exact_file, allow_pickle=False) as z:
        assert z["m"].shape == (3000, 6, 6) and z["reason"].dtype == np.uint8


def test_zip64_records_place_members_beyond_4_gib(tmp_path):
    import os

    from momentvs.datasets.generate import _COLUMNS
    from momentvs.datasets.npz_writer import NpzLayout

    n = 6_000_000  # 4.4 GiB of rows, left as a hole in a sparse file
    layout = NpzLayout(_COLUMNS, n)
    p = tmp_path / "big.npz"
    fd = os.open(p, os.O_RDWR | os.O_CREAT)
    try:
        os.ftruncate(fd, layout.size)
        rows = {k: [(0, n * layout.row_bytes(k))] for k in _COLUMNS}
        layout.finish(fd, rows, {"format": np.array("x")})
    finally:
        os.close(fd)
    with zipfile.ZipFile(p) as zf:
        info = zf.getinfo("reason.npy")
        assert info.header_offset == layout.starts["reason"] > 2**32
        assert info.file_size == n + len(layout.headers["reason"])
        with zf.open("reason.npy") as f:
            assert f.read(6) == b"\x93NUMPY"
        assert zf.read("format.npy").startswith(b"\x93NUMPY")


def test_crc32_combine_equals_the_crc_of_the_concatenation():
    import zlib

    from momentvs.datasets.npz_writer import crc32_combine

    rng = np.random.default_rng(0)
    for la, lb in [(0, 0), (0, 9), (9, 0), (1, 1), (1000, 4097), (65536, 3)]:
        a, b = rng.bytes(la), rng.bytes(lb)
        assert crc32_combine(zlib.crc32(a), zlib.crc32(b), lb) == zlib.crc32(a + b)
    # beyond 4 GiB: combining is associative
    x, y, z, ly, lz = 0x1234, 0xBEEF, 0xC0FFEE, 5 * 2**32 + 7, 2**33 + 1
    left = crc32_combine(crc32_combine(x, y, ly), z, lz)
    assert left == crc32_combine(x, crc32_combine(y, z, lz), ly + lz)
    with pytest.raises(InputError, match="length"):
        crc32_combine(1, 2, -1)


def test_the_writers_crc32_is_zlibs():
    import zlib

    from momentvs.datasets.npz_writer import crc32

    rng = np.random.default_rng(1)
    for n in (0, 1, 15, 16, 17, 1000, 65536 + 15):
        b = rng.bytes(n)
        assert crc32(b) == zlib.crc32(b) and crc32(b, 0xABC) == zlib.crc32(b, 0xABC), n
    m = rng.random((333, 6, 6))
    assert crc32(m) == zlib.crc32(m) and crc32(m[5:9]) == zlib.crc32(m[5:9].tobytes())


def test_file_size_per_sample_below_the_thesis(exact_file):
    assert exact_file.stat().st_size / 3000 < 405e6 / 434528


# -- loading with validation ------------------------------------------------------------------


def _rewrite(src: Path, dst: Path, drop=(), **replace):
    with np.load(src, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files if k not in drop}
    d.update(replace)
    np.savez(dst, **d)
    return dst


def test_bad_files_name_the_file_and_the_field(exact_file, tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_dataset(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello, not a zip file at all")
    with pytest.raises(InputError, match=r"junk\.npz: not a \.npz"):
        load_dataset(junk)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.arange(3))
    with pytest.raises(InputError, match=r"foreign\.npz.*'schema_version'"):
        load_dataset(foreign)
    with pytest.raises(InputError, match=r"nomu\.npz: missing field 'mu'"):
        load_dataset(_rewrite(exact_file, tmp_path / "nomu.npz", drop=("mu",)))
    future = _rewrite(exact_file, tmp_path / "future.npz", schema_version=np.array(99))
    with pytest.raises(InputError, match=r"future\.npz: field 'schema_version' is 99, newer"):
        load_dataset(future)
    shape = _rewrite(exact_file, tmp_path / "shape.npz", m=np.zeros((3000, 5, 5)))
    with pytest.raises(InputError, match=r"shape\.npz: field 'm' has shape"):
        load_dataset(shape)
    count = _rewrite(exact_file, tmp_path / "count.npz", plane=np.zeros((10, 3)))
    with pytest.raises(InputError, match=r"field 'plane' has shape \(10, 3\)"):
        load_dataset(count)
    obj = tmp_path / "obj.npz"
    _rewrite(exact_file, obj)
    with zipfile.ZipFile(obj, "a") as zf:  # an object array needs pickles
        import io

        buf = io.BytesIO()
        np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        zf.writestr("segment.npy", buf.getvalue())
    with pytest.raises(InputError, match="field 'segment' is not a plain array"):
        load_dataset(obj)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(exact_file.read_bytes()[: exact_file.stat().st_size // 2])
    with pytest.raises(InputError, match=r"cut\.npz"):
        load_dataset(cut)


def test_cli_bad_input_exits_2_with_one_line(exact_file, tmp_path):
    future = _rewrite(exact_file, tmp_path / "future.npz", schema_version=np.array(2))
    for args in (
        ["info", str(future)],
        ["info", str(tmp_path / "missing.npz")],
        ["generate", "--n", "0", "--out", str(tmp_path / "x.npz")],
        ["generate", "--n", "5", "--out", str(tmp_path / "x.txt")],
        ["generate", "--n", "5", "--out", str(tmp_path / "x.npz"), "--camera", "nope"],
        ["generate", "--n", "5", "--out", str(tmp_path / "x.npz"), "--profile", "nope"],
        ["clean", str(future), "--out", str(tmp_path / "y.npz")],
        ["split", str(exact_file), "--out-dir", str(tmp_path)],  # thesis rule without real
    ):
        res = runner.invoke(dataset_app, args)
        assert res.exit_code == 2, (args, res.output)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, res.output)
        assert "Traceback" not in res.output


# -- CLI, split, info -------------------------------------------------------------------------


def test_cli_generate_info_split(tmp_path):
    out = tmp_path / "g.npz"
    res = runner.invoke(dataset_app, ["generate", "--n", "600", "--out", str(out), "--exact",
                                      "--seed", "3", "--chunk-size", "200"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "600 samples, 600 valid" in res.output
    png = tmp_path / "h.png"
    res = runner.invoke(dataset_app, ["info", str(out), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    assert "rx (deg)" in res.output and "reasons: ok 600" in res.output
    assert png.is_file() and png.stat().st_size > 1000
    res = runner.invoke(dataset_app, ["split", str(out), "--rule", "random", "--out-dir",
                                      str(tmp_path), "--fractions", "0.5,0.25,0.25"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert [load_dataset(tmp_path / f"{k}.npz").n for k in ("train", "val", "test")] == [
        300, 150, 150]  # fmt: skip


def test_thesis_split_rule(exact_file):
    syn = load_dataset(exact_file)
    real = syn.take(np.arange(1000))
    real.arrays["segment"] = (np.arange(1000) // 50).astype(np.int32)
    real.meta["source"] = "record"
    parts = thesis_split([syn], [real], seed=1)
    assert parts["train"].n == 3000 + 500 and parts["val"].n == 250 and parts["test"].n == 250
    assert parts["train"]["synthetic"].sum() == 3000 and not parts["val"]["synthetic"].any()
    again = thesis_split([syn], [real], seed=1)
    assert np.array_equal(again["test"]["pose"], parts["test"]["pose"])
    g = thesis_split([syn], [real], seed=1, by_segment=True)
    tr = set(g["train"]["segment"][~g["train"]["synthetic"]])
    assert not tr & set(g["test"]["segment"]) and not tr & set(g["val"]["segment"])
    r = random_split(syn, (0.8, 0.1, 0.1), seed=0)
    assert [r[k].n for k in ("train", "val", "test")] == [2400, 300, 300]
    allp = np.concatenate([r[k]["pose"] for k in r])
    assert np.array_equal(np.unique(allp, axis=0), np.unique(syn["pose"], axis=0))


def test_save_load_roundtrip_and_summary(exact_file, tmp_path):
    ds = load_dataset(exact_file)
    sub = ds.take(np.arange(10))
    p = save_dataset(sub, tmp_path / "sub.npz")
    back = load_dataset(p)
    assert back.n == 10 and np.array_equal(back["m"], sub["m"])
    s = summarize(back)
    assert s["n_valid"] == 10 and s["reasons"]["ok"] == 10
    merged = concat([ds, sub])
    assert merged.n == 3010
