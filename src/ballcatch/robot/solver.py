"""The `Kinematics` protocol: what the planner, the tables and the oracle know of an arm's
geometry, and its registry of solvers.

`Robot` delegates fk, Jacobian and inverse kinematics to one `Kinematics`; nothing above it
reads link lengths. Two solvers implement it:

* ``analytic`` (`AnalyticKinematics`): closed form for a six-axis arm with a spherical wrist,
  a shoulder offset and a lateral offset (`ballcatch.robot.kinematics`; the RX90B and TX90
  class), eight IK branches, compiled kernels;
* ``numerical`` (`ballcatch.robot.numerical.NumericalKinematics`): damped least squares on the
  kinematic chain read from the MuJoCo model, multi-start for the branches, for any six-joint
  serial arm.

`load_robot` picks ``analytic`` when the model has that structure and ``numerical``
otherwise; ``[robot] kinematics`` forces one. The conformance test (tests/robot/
test_conformance.py) holds every solver of every model folder to MuJoCo's own kinematics.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np

from ballcatch.robot import kinematics
from ballcatch.robot.kinematics import ArmGeometry, Array


@runtime_checkable
class Kinematics(Protocol):
    """Kinematics of a six-joint arm's tool frame (the plate centre, z = plate normal).

    Joint vectors are (..., 6) rad, positions m, rotations (3, 3), world frame. A *branch* is
    a label (int) of one family of IK solutions that a smooth motion stays on; the solver
    decides what the labels mean (the analytic one: shoulder, elbow and wrist signs).
    """

    #: registry name of the solver ("analytic", "numerical").
    name: str
    #: how many IK solutions (slots) `ik_branches` returns per pose.
    n_branches: int

    def fk(self, q: Array) -> tuple[Array, Array]:
        """Tool pose ``(p (..., 3), R (..., 3, 3))``."""
        ...

    def jacobian(self, q: Array) -> Array:
        """Geometric Jacobian (..., 6, 6), linear rows first (``mj_jacSite`` convention)."""
        ...

    def ik_branches(self, P: Array, R: Array) -> tuple[Array, Array]:
        """Every IK solution of poses (N, 3), (N, 3, 3): Q (N, B, 6) in (-pi, pi] and
        reachable (N, B) with B = `n_branches`; joint limits not applied."""
        ...

    def ik_on_branch(
        self, P: Array, R: Array, branch: Array, reference: Array
    ) -> tuple[Array, Array]:
        """One solution per pose on branch ``branch`` (N,), near ``reference`` ((6,) or
        (N, 6)): Q (N, 6) in (-pi, pi] (2 pi twins are the caller's) and reachable (N,)."""
        ...

    def ik_solutions(self, p: Array, R: Array, joint_limits: Array) -> list[Array]:
        """Every solution (6,) of one finite pose (3,), (3, 3) inside ``joint_limits`` (6, 2),
        with the 2 pi twins of joints whose range exceeds a turn; [] if unreachable."""
        ...

    def branch_of(self, q: Array) -> Array:
        """The branch labels (N,) of joint vectors (N, 6)."""
        ...

    def follow_path(self, q_start: Array, P: Array, R: Array) -> tuple[Array, Array]:
        """Joint angles (N, 6) along a tool path (N, 3), (N, 3, 3) on the branch of
        ``q_start``, unwrapped along the path from the 2 pi twin nearest ``q_start``, and
        reachable (N,)."""
        ...

    def wrist_points(self, q: Array) -> Array:
        """The wrist centre (the point the base keep-out guards besides the plate), (..., 3)."""
        ...

    def extended(self, length: float) -> Kinematics:
        """The same arm with the tool frame ``length`` m further along its z axis."""
        ...


class PoseMemo:
    """The tool poses of the last few joint vectors (6,) a solver's fk was asked for, alone or
    in a batch of at most ``size``.

    In one control period the balancer (with the plan's angles, in one batch), the safety
    supervisor and its wrist check all ask for the pose of the same measured angles; the memo
    answers the repeats. A joint vector matches only if bit-equal (its bytes) to one
    remembered, and the compiled kernel computes a batch's rows as it computes one vector, so
    the answer is the pose to the bit; each answer is a fresh copy, so a caller may change
    what it gets. The entries are swapped in one assignment (a thread reading the memo sees a
    consistent set); a copied or pickled memo starts empty.

    Args:
        size: how many joint vectors to remember (the newest first).
    """

    def __init__(self, size: int = 2) -> None:
        self.size = size
        self._entries: tuple[tuple[bytes, Array, Array], ...] = ()

    @staticmethod
    def key(q: Array) -> bytes | None:
        """What identifies a single joint vector (6,) of floats, None for anything else."""
        if type(q) is np.ndarray and q.shape == (6,) and q.dtype == np.float64:
            return q.tobytes()
        return None

    def lookup(self, key: bytes) -> tuple[Array, Array] | None:
        """A copy of the pose (p (3,), R (3, 3)) remembered for ``key``, or None."""
        for known, p, R in self._entries:
            if known == key:
                return p.copy(), R.copy()
        return None

    def remember(self, key: bytes, p: Array, R: Array) -> None:
        """Keep (copies of) the pose for ``key``, forgetting the oldest beyond ``size``."""
        self._entries = ((key, p.copy(), R.copy()), *self._entries[: self.size - 1])

    def remember_rows(self, Q: Array, P: Array, R: Array) -> None:
        """Keep (copies of) the poses (N, 3), (N, 3, 3) of a batch of joint vectors Q (N, 6) of
        floats if N <= ``size`` (a larger batch, or another shape, is not kept)."""
        if not (type(Q) is np.ndarray and Q.dtype == np.float64 and Q.ndim == 2):
            return
        if Q.shape[1] != 6 or not 0 < len(Q) <= self.size:
            return
        rows = tuple((Q[i].tobytes(), P[i].copy(), R[i].copy()) for i in range(len(Q)))
        self._entries = (*rows, *self._entries[: self.size - len(rows)])

    def __getstate__(self) -> dict:
        return {"size": self.size}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["size"])


@dataclasses.dataclass(frozen=True)
class AnalyticKinematics:
    """Closed-form kinematics of a spherical-wrist arm (`ballcatch.robot.kinematics`); fk
    keeps the poses of single joint vectors and small batches in a `PoseMemo`."""

    geometry: ArmGeometry
    name: str = "analytic"
    n_branches: int = 8
    _poses: PoseMemo = dataclasses.field(
        default_factory=PoseMemo, init=False, repr=False, compare=False
    )

    def fk(self, q: Array) -> tuple[Array, Array]:
        key = PoseMemo.key(q)
        if key is None:
            P, R = kinematics.forward_kinematics(self.geometry, q)
            self._poses.remember_rows(q, P, R)
            return P, R
        pose = self._poses.lookup(key)
        if pose is None:
            pose = kinematics.forward_kinematics(self.geometry, q)
            self._poses.remember(key, *pose)
        return pose

    def jacobian(self, q: Array) -> Array:
        return kinematics.geometric_jacobian(self.geometry, q)

    def remember_pose(self, q: Array, p: Array, R: Array) -> None:
        """Keep (copies of) the pose p (3,), R (3, 3) of the joint vector q (6,) for `fk`'s
        memo: a caller that computed it with the compiled `ballcatch.kernels.fk` itself (the
        balancer's fused call, `plate_kernels.poses_and_jacobians`), so `fk`'s answer from
        the memo has the same bits. Anything but a (6,) float vector is not kept."""
        key = PoseMemo.key(q)
        if key is not None:
            self._poses.remember(key, p, R)

    def ik_branches(self, P: Array, R: Array) -> tuple[Array, Array]:
        return kinematics.ik_branches(self.geometry, P, R)

    def ik_on_branch(
        self, P: Array, R: Array, branch: Array, reference: Array
    ) -> tuple[Array, Array]:
        from ballcatch import kernels

        P = kernels.dense(np.asarray(P, dtype=float).reshape(-1, 3))
        R = kernels.dense(np.asarray(R, dtype=float).reshape(-1, 3, 3))
        b = kernels.dense(np.broadcast_to(np.asarray(branch, dtype=np.int64), len(P)), np.int64)
        return kernels.ik_branch(self.geometry.vector, P, R, b)

    def ik_solutions(self, p: Array, R: Array, joint_limits: Array) -> list[Array]:
        # the list form, exact at the singularities (`kinematics.inverse_kinematics`)
        return kinematics.inverse_kinematics(self.geometry, p, R, joint_limits)

    def branch_of(self, q: Array) -> Array:
        from ballcatch import kernels

        Q = kernels.dense(np.asarray(q, dtype=float).reshape(-1, 6))
        return kernels.branch_of(self.geometry.vector, Q)

    def follow_path(self, q_start: Array, P: Array, R: Array) -> tuple[Array, Array]:
        return kinematics.follow_path(self.geometry, q_start, P, R)

    def wrist_points(self, q: Array) -> Array:
        P, R = self.fk(q)
        return P - self.geometry.d6 * R[..., :, 2]

    def extended(self, length: float) -> AnalyticKinematics:
        g = self.geometry
        return dataclasses.replace(self, geometry=dataclasses.replace(g, d6=g.d6 + length))


#: Solver names for ``[robot] kinematics`` (``auto``: analytic where the structure allows).
SOLVERS = ("auto", "analytic", "numerical")
