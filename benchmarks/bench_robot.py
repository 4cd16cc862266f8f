"""Robot kinematics timings: IK per pose over the Table 3.2 workspace, FK and Jacobian."""

from __future__ import annotations

import time

import numpy as np

from momentvs.datasets.sampler import sample_workspace_poses
from momentvs.robot import solve_ik, vp6242


def _median_time(fn, items) -> float:
    ts = []
    for it in items:
        t0 = time.perf_counter()
        fn(it)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main(n: int = 200, seed: int = 0) -> dict:
    """Print and return median times [s] of IK, FK and Jacobian."""
    robot = vp6242()
    poses = sample_workspace_poses(n, np.random.default_rng(seed))
    results = [solve_ik(robot, T) for T in poses]
    reach = sum(r.reachable for r in results)
    t_ik = _median_time(lambda T: solve_ik(robot, T), poses)
    qs = [r.q for r in results]
    t_fk = _median_time(robot.fkine, qs)
    t_j = _median_time(robot.jacobian, qs)
    qb = np.array(qs)
    t0 = time.perf_counter()
    robot.fkine(qb)
    t_fkb = (time.perf_counter() - t0) / n
    print(f"IK  median {t_ik * 1e3:.3f} ms/pose over {n} workspace poses ({reach}/{n} reachable)")
    print(f"FK  median {t_fk * 1e6:.1f} us/config (batched: {t_fkb * 1e6:.2f} us/config)")
    print(f"Jacobian median {t_j * 1e6:.1f} us/config")
    return {"ik_s": t_ik, "fk_s": t_fk, "fk_batched_s": t_fkb, "jacobian_s": t_j,
            "reachable": reach, "n": n}  # fmt: skip


if __name__ == "__main__":
    main()
