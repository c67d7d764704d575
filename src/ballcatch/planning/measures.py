"""The catch-point selection criteria of the paper (III-C.1): joint-limit distance and dynamic
manipulability.

* w_j (eq. 4): the product over the joints of a per-joint measure that is 1 while the joint is
  within 75 % of its admissible range and falls gradually to 0 between 75 % and 100 %.
  "Within 75 % of the range" is read as: the joint's distance from the middle of its range is at
  most 75 % of the half range. Between 75 % and 100 % the measure follows a half cosine,
  0.5 (1 + cos(pi (u - 0.75) / 0.25)) with u = |q - q_mid| / half range: continuous with a
  continuous slope at both ends (a linear ramp would have a kink the optimiser can sit on), and 0
  at the limit and beyond.
* w_d (eq. 5): Yoshikawa's dynamic manipulability sqrt(det(J (B^T B)^-1 J^T)) / w_d,max with the
  controller's Jacobian J and joint-space inertia B. For the square 6x6 J of this arm it equals
  |det J| / det B; it does not depend on joints 1 and 6 (a turn about the base or about the plate
  normal changes neither). w_d,max is the maximum over the workspace, estimated by sampling the
  joint ranges (`estimate_wd_max`).
"""

from __future__ import annotations

import numpy as np

from ballcatch.robot import DynamicsModel, Robot
from ballcatch.robot.kinematics import Array

#: Fraction of the half range within which a joint scores 1 (paper: 75 %).
FREE_FRACTION = 0.75


def joint_limit_measure(q: Array, joint_limits: Array, free: float = FREE_FRACTION) -> Array:
    """w_j of eq. (4) for joint vectors q (..., 6); joint_limits (6, 2) rad. Shape (...)."""
    q = np.asarray(q, dtype=float)
    low, high = joint_limits[:, 0], joint_limits[:, 1]
    middle, half = 0.5 * (low + high), 0.5 * (high - low)
    u = np.abs(q - middle) / half
    ramp = 0.5 * (1.0 + np.cos(np.pi * np.clip((u - free) / (1.0 - free), 0.0, 1.0)))
    per_joint = np.where(u <= free, 1.0, np.where(u >= 1.0, 0.0, ramp))
    return np.prod(per_joint, axis=-1)


def dynamic_manipulability_raw(J: Array, B: Array) -> float:
    """sqrt(det(J (B^T B)^-1 J^T)) for one Jacobian J (m, n) and inertia B (n, n): eq. (5)
    without the normalisation."""
    BtB = B.T @ B
    M = J @ np.linalg.solve(BtB, J.T)
    return float(np.sqrt(max(np.linalg.det(M), 0.0)))


class ManipulabilityModel:
    """Evaluates w_d (and w_j) on the controller's nominal model of the robot.

    Args:
        robot: kinematics and limits.
        dynamics: the controller's model for B(q) (nominal by default: the tables must not
            depend on a seed's mismatch).
        wd_max: the normalisation w_d,max; estimated with `estimate_wd_max` when not given.
    """

    def __init__(
        self, robot: Robot, dynamics: DynamicsModel | None = None, wd_max: float | None = None
    ) -> None:
        self.robot = robot
        self.dynamics = dynamics or DynamicsModel(robot)
        self.wd_max = estimate_wd_max(self) if wd_max is None else float(wd_max)

    def wd_raw(self, q: Array) -> float:
        """|det J| / det B at q (6,): eq. (5) before normalisation (equal for square J)."""
        J = self.robot.jacobian(q)
        B = self.dynamics.mass_matrix(q)
        return float(abs(np.linalg.det(J)) / np.linalg.det(B))

    def wd(self, q: Array) -> float:
        """Normalised dynamic manipulability w_d of eq. (5) at q (6,)."""
        return self.wd_raw(q) / self.wd_max

    def wj(self, q: Array) -> Array:
        """Joint-limit measure w_j of eq. (4) at q (..., 6)."""
        return joint_limit_measure(q, self.robot.joint_limits)

    def score(self, q: Array) -> float:
        """w_j + w_d at q (6,): the paper's combined criterion."""
        return float(self.wj(q)) + self.wd(q)


def estimate_wd_max(model: ManipulabilityModel, samples: int = 4000, seed: int = 0) -> float:
    """The maximum of |det J| / det B over the joint ranges, by sampling joints 2-5 (w_d does
    not depend on 1 and 6) and refining the best sample with a local search (scipy)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    limits = model.robot.joint_limits
    Q = rng.uniform(limits[:, 0], limits[:, 1], size=(samples, len(limits)))
    Q[:, [0, -1]] = 0.0
    values = np.array([model.wd_raw(q) for q in Q])
    best = Q[int(np.argmax(values))]

    def negative(x: Array) -> float:
        q = best.copy()
        q[1:5] = x
        return -model.wd_raw(q)

    result = minimize(negative, best[1:5], method="Nelder-Mead", bounds=limits[1:5])
    return float(max(values.max(), -result.fun))
