import numpy as np
import pytest

from momentvs.errors import InputError
from momentvs.geometry import (
    adjoint,
    euler_to_matrix,
    invert,
    look_at,
    look_at_rotation,
    matrix_to_euler,
    matrix_to_pose,
    pose_from_thesis,
    pose_to_matrix,
    pose_to_thesis,
    rotx,
    roty,
    rotz,
    se3_exp,
    skew,
    wrap_angle,
)  # fmt: skip

rng = np.random.default_rng(42)


def test_elementary_rotations_known_values():
    a = 0.3
    c, s = np.cos(a), np.sin(a)
    assert np.allclose(rotx(a), [[1, 0, 0], [0, c, -s], [0, s, c]])
    assert np.allclose(roty(a), [[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert np.allclose(rotz(a), [[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert rotz(np.zeros(5)).shape == (5, 3, 3)


def test_euler_round_trip_and_order():
    e = rng.uniform(-np.pi, np.pi, (2000, 3))
    e[:, 1] /= 2.0
    R = euler_to_matrix(*e.T)
    assert np.allclose(R[7], rotx(e[7, 0]) @ roty(e[7, 1]) @ rotz(e[7, 2]))
    assert np.allclose(matrix_to_euler(R), e, atol=1e-12)


def test_euler_gimbal_lock_deterministic():
    for ry in (np.pi / 2, -np.pi / 2):
        R = euler_to_matrix(0.3, ry, 0.2)
        e = matrix_to_euler(R)
        assert e[2] == 0.0 and np.isclose(e[1], ry)
        assert np.allclose(euler_to_matrix(*e), R, atol=1e-12)


def test_thesis_pose_round_trip():
    p = np.array([308.93, -57.99, 434.48, 200.75, -8.26, 10.25])  # Table 5.10, pose B
    assert np.allclose(pose_to_thesis(pose_from_thesis(*p)), p)
    down = pose_from_thesis(307.5, 0, 300, 180, 0, 0)
    assert np.allclose(down[:3, :3], np.diag([1, -1, -1]))
    assert np.allclose(down[:3, 3], [0.3075, 0, 0.3])
    q = rng.normal(size=6)
    assert np.allclose(matrix_to_pose(pose_to_matrix(*q))[:3], q[:3])


def test_invert_and_wrap():
    T = pose_to_matrix(*rng.normal(size=6))
    assert np.allclose(invert(T) @ T, np.eye(4))
    assert np.isclose(wrap_angle(3 * np.pi), np.pi) and np.isclose(wrap_angle(-np.pi), np.pi)


def test_adjoint_matches_explicit_screw_transform():
    T = pose_to_matrix(*rng.normal(size=6))  # T_a_b
    v_b, w_b = rng.normal(size=3), rng.normal(size=3)
    R, p = T[:3, :3], T[:3, 3]
    # velocity of a's origin: v of b's origin plus w x (o_a - o_b), all in frame a
    w_a = R @ w_b
    v_a = R @ v_b + np.cross(w_a, -p)
    assert np.allclose(adjoint(T) @ np.r_[v_b, w_b], np.r_[v_a, w_a])
    assert np.allclose(adjoint(invert(T)), np.linalg.inv(adjoint(T)))
    w = rng.normal(size=3)
    assert np.allclose(skew(w) @ p, np.cross(w, p))


def test_se3_exp_integrates_constant_screw():
    xi = rng.normal(size=6)
    # fine Euler integration of dT/dt = T [xi]
    T = np.eye(4)
    n = 20000
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = skew(xi[3:]), xi[:3]
    for _ in range(n):
        T = T @ (np.eye(4) + M / n + M @ M / (2 * n * n))
    assert np.allclose(se3_exp(xi), T, atol=1e-6)
    assert np.allclose(se3_exp(np.r_[1.0, 2, 3, 0, 0, 0])[:3, 3], [1, 2, 3])
    assert np.allclose(se3_exp(xi * 1e-10)[:3, :3], np.eye(3))


def test_look_at_points_optical_axis_at_target():
    eyes = rng.uniform(-1, 1, (100, 3))
    tgt = np.array([0.3, 0.0, -0.2])
    T = look_at(eyes, tgt)
    z = T[:, :3, 2]
    d = (tgt - eyes) / np.linalg.norm(tgt - eyes, axis=1, keepdims=True)
    assert np.allclose(z, d)
    R = T[:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3))
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(T[:, :3, 3], eyes)
    # eq. 3.7 gives the rows V', U', F'; the pose holds them as columns
    assert np.allclose(look_at_rotation(eyes[0], tgt), R[0].T)
    # U' is the projection of U = e_y, so the camera y axis has a non-negative y component
    assert np.all(T[:, 1, 1] >= 0)


def test_look_at_straight_down_and_fallback():
    T = look_at([0.3075, 0, 0.3], [0.3075, 0, 0])
    assert np.allclose(T[:3, :3], np.diag([-1, 1, -1]))
    # view direction along U = e_y: U' falls back to F = e_z
    T = look_at([0, 0, 0], [0, 2.0, 0])
    assert np.allclose(T[:3, 1], [0, 0, 1]) and np.allclose(T[:3, 2], [0, 1, 0])
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    with pytest.raises(InputError):
        look_at([1, 2, 3], [1, 2, 3])
