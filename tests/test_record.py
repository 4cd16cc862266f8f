"""Recording during robot motion (second half of thesis 3.4) against the simulated robot."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from momentvs.cli.dataset import dataset_app
from momentvs.datasets.record import RecordingRobot, RobotSample, record, simulated_recorder
from momentvs.datasets.store import load_dataset
from momentvs.errors import InputError
from momentvs.geometry import invert
from momentvs.moments import polygon_moments


def test_simulated_robot_implements_the_interface():
    robot, _, sampler = simulated_recorder(profile="clean")
    assert isinstance(robot, RecordingRobot)
    goal, _ = sampler.sample(1, np.random.default_rng(0))
    robot.move_to(goal[0])
    s = robot.step()
    assert isinstance(s, RobotSample) and s.moving and s.frame.shape == (480, 640, 3)
    assert robot.state() is s
    with pytest.raises(InputError):
        far = np.eye(4)
        far[0, 3] = 5.0  # 5 m away: out of reach
        robot.move_to(far)


def test_record_keeps_valid_frames_with_their_pose():
    robot, pipe, sampler = simulated_recorder(profile="clean", seed=3)
    ds, s = record(robot, pipe, sampler, 3, seed=3)
    assert s.goals == 3 and s.kept == ds.n > 50 and s.frames >= s.kept
    assert s.frames == s.kept + sum(s.skipped.values())
    assert ds["valid"].all() and (ds["area_px"] > 500).all()
    assert set(np.unique(ds["segment"])) <= {0, 1, 2}
    # the moments are those of the outline seen from the recorded (measured, noise-free) pose
    K = ds.intrinsics
    for i in (0, ds.n // 2, ds.n - 1):
        T = invert(ds["camera_pose"][i]) @ ds["target_pose"]
        pts = ds["outline"] @ T[:3, :2].T + T[:3, 3]
        mom = polygon_moments(pts[:, :2] / pts[:, 2:], order=5)
        assert ds["m"][i, 0, 0] == pytest.approx(mom.m[0, 0], rel=0.01)
        assert abs(ds["m"][i, 1, 0] / ds["m"][i, 0, 0] - mom.xg) * K.fx < 0.1


def test_record_is_deterministic_and_cli_writes_a_loadable_file(tmp_path):
    a, _ = record(*simulated_recorder(seed=1), 2, seed=1)
    b, _ = record(*simulated_recorder(seed=1), 2, seed=1)
    assert np.array_equal(a["m"], b["m"]) and np.array_equal(a["camera_pose"], b["camera_pose"])
    out = tmp_path / "rec.npz"
    res = CliRunner().invoke(dataset_app, ["record", "--goals", "2", "--out", str(out),
                                           "--seed", "1"])  # fmt: skip
    assert res.exit_code == 0, res.output
    ds = load_dataset(out)
    assert ds.meta["source"] == "record" and ds.meta["profile"] == "realistic"
    assert ds.n == a.n and "segment" in ds


def test_bad_robot_and_goal_count():
    _, pipe, sampler = simulated_recorder()
    with pytest.raises(InputError, match="move_to"):
        record(object(), pipe, sampler, 1)
    with pytest.raises(InputError, match="n_goals"):
        record(simulated_recorder()[0], pipe, sampler, 0)
