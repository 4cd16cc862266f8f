"""Robot kinematics timings (VP6242): IK per pose over the Table 3.2 workspace, FK, Jacobian.

Run: ``python benchmarks/bench_robot.py [--quick] [--out FILE]``. Medians over ``n`` (200;
quick 20) sampled workspace poses and their IK solutions, each beside a baseline timed on the
same inputs in the same run:

* IK (:func:`~momentvs.robot.solve_ik`: analytic candidates, DLS polish; target < 1 ms) against
  damped least squares alone from the home configuration (:func:`~momentvs.robot.ik_dls`);
* FK of one configuration against a textbook chain of elementary matrices
  ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` a joint; batched FK against single-configuration calls;
* the geometric Jacobian against central finite differences of FK (12 FK calls).
"""

from __future__ import annotations

import time

import numpy as np

from _figures import standalone
from momentvs.datasets.sampler import sample_workspace_poses
from momentvs.robot import ik_dls, solve_ik, vp6242

README_IK = "inverse kinematics of the VP6242, median over 200 workspace poses"


def _median_time(fn, items) -> float:
    ts = []
    for it in items:
        t0 = time.perf_counter()
        fn(it)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _elementary(kind: str, x: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(x), np.sin(x)
    if kind == "rz":
        T[:2, :2] = [[c, -s], [s, c]]
    elif kind == "rx":
        T[1:3, 1:3] = [[c, -s], [s, c]]
    elif kind == "tx":
        T[0, 3] = x
    else:  # "tz"
        T[2, 3] = x
    return T


def textbook_fk(robot, q) -> np.ndarray:
    """``base @ prod_i Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i) @ tool`` (the baseline)."""
    T = robot.base.copy()
    for qi, off, d, a, al in zip(q, robot.offset, robot.d, robot.a, robot.alpha, strict=True):
        T = T @ _elementary("rz", qi + off) @ _elementary("tz", d)
        T = T @ _elementary("tx", a) @ _elementary("rx", al)
    return T @ robot.tool


def fd_jacobian(robot, q, h: float = 1e-6) -> np.ndarray:
    """World-frame screw Jacobian by central differences of FK (the baseline)."""
    R0 = robot.fkine(q)[:3, :3]
    J = np.empty((6, robot.n))
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        Tp, Tm = robot.fkine(q + dq), robot.fkine(q - dq)
        W = (Tp[:3, :3] - Tm[:3, :3]) @ R0.T / (2 * h)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        J[3:, i] = W[2, 1], W[0, 2], W[1, 0]
    return J


def run(report, quick: bool = False, seed: int = 0) -> None:
    """Add the IK, FK and Jacobian figures to ``report``."""
    n = 20 if quick else 200
    robot = vp6242()
    poses = sample_workspace_poses(n, np.random.default_rng(seed))
    results = [solve_ik(robot, T) for T in poses]
    reach = sum(r.reachable for r in results)
    t_ik = _median_time(lambda T: solve_ik(robot, T), poses)
    t_dls = _median_time(lambda T: ik_dls(robot, T, robot.q_home), poses)
    dls_ok = sum(ik_dls(robot, T, robot.q_home)[1] < 1e-6 for T in poses[: min(n, 50)])
    report.add(
        "ik_median",
        t_ik * 1e3,
        "ms",
        "damped least squares alone, from home",
        t_dls * 1e3,
        target=1.0,
        readme=README_IK,
        note=f"{reach}/{n} reachable; DLS alone converges on {dls_ok}/{min(n, 50)}",
    )
    qs = [r.q for r in results]
    assert np.allclose(textbook_fk(robot, qs[0]), robot.fkine(qs[0]), atol=1e-12)
    t_fk = _median_time(robot.fkine, qs)
    t_tb = _median_time(lambda q: textbook_fk(robot, q), qs)
    report.add(
        "fk_single", t_fk * 1e6, "us", "textbook chain Rz Tz Tx Rx (4 matrices a joint)", t_tb * 1e6
    )
    qb = np.array(qs)
    robot.fkine(qb)
    t0 = time.perf_counter()
    robot.fkine(qb)
    t_fkb = (time.perf_counter() - t0) / n
    report.add(
        "fk_batched_per_config",
        t_fkb * 1e6,
        "us",
        "fkine one configuration a call",
        t_fk * 1e6,
        note=f"batch of {n}",
    )
    t_j = _median_time(robot.jacobian, qs)
    t_fd = _median_time(lambda q: fd_jacobian(robot, q), qs)
    report.add("jacobian", t_j * 1e6, "us", "central finite differences of FK", t_fd * 1e6)


def main(argv: list[str] | None = None):
    return standalone("bench_robot", run, argv)


if __name__ == "__main__":
    main()
