"""Kinematics benchmark: the cost of inverse kinematics per pose for every solver and arm.

For each model folder (`ballcatch.robot.known_robots`): the analytic solver's eight branches
and the numerical solver's multi-start damped least squares (64 starts; target <= 1 ms per
pose, every branch) on 1000 random reachable poses, one core; how many of the analytic
solutions inside the joint ranges the numerical one finds; and the ratio of the two costs
measured in the same run. Writes ``out/bench/kinematics.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.robot import known_robots, load_robot
from ballcatch.robot.solver import AnalyticKinematics

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "kinematics.json"


def per_pose_ms(robot, P, R, repeats: int = 3) -> float:
    """Best of ``repeats`` batched `ik_branches` calls, ms per pose (after one warm call)."""
    robot.kinematics.ik_branches(P[:2], R[:2])
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        robot.kinematics.ik_branches(P, R)
        best = min(best, (time.perf_counter() - start) / len(P) * 1e3)
    return float(best)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000, help="random poses per arm")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    rows = []
    for name in known_robots():
        robot = load_robot(name)
        numerical = load_robot(name, "numerical")
        rng = np.random.default_rng(0)
        Q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (args.n, 6))
        P, R = robot.fk(Q)
        row = {"robot": name, "solver": robot.kinematics.name, "poses": args.n}
        row["numerical_ms_per_pose"] = per_pose_ms(numerical, P, R)
        if isinstance(robot.kinematics, AnalyticKinematics):
            row["analytic_ms_per_pose"] = per_pose_ms(robot, P, R)
            row["ratio_numerical_to_analytic"] = (
                row["numerical_ms_per_pose"] / row["analytic_ms_per_pose"]
            )
            analytic, valid_a = robot.ik_batch(P, R, reference=Q)
            found, valid_n = numerical.ik_batch(P, R, reference=Q)
            missing = sum(
                int(not (np.abs(found[k][valid_n[k]] - q).max(axis=1) < 1e-6).any())
                for k in range(len(Q))
                for q in analytic[k][valid_a[k]]
            )
            row["analytic_solutions_in_range"] = int(valid_a.sum())
            row["numerical_missed"] = missing
        rows.append(row)
        analytic = row.get("analytic_ms_per_pose")
        line = f"{name}: IK per pose, numerical {row['numerical_ms_per_pose']:.3f} ms (target <= 1)"
        if analytic:
            line += (
                f", analytic {analytic * 1e3:.1f} us, "
                f"ratio {row['ratio_numerical_to_analytic']:.0f}"
                f"; numerical missed {row['numerical_missed']} of "
                f"{row['analytic_solutions_in_range']} in-range analytic solutions"
            )
        print(line)
    write_report({"rows": rows}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
