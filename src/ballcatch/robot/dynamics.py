"""The controller's own rigid-body model of the arm.

A separate MuJoCo model of the robot alone (no floor, no ball), whose link masses and inertias
differ from the plant's by a seeded mismatch: the controller never shares the plant's model or
state. It answers the questions of computed-torque control: the joint-space inertia B(q), the bias
torques and the inverse dynamics.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.robot.kinematics import Array
from ballcatch.robot.model import FT_SITE, JOINT_NAMES, Robot


@dataclass(frozen=True)
class Mismatch:
    """Per-body scale factors applied to the nominal model (1.0 = exact), one per moving body."""

    body_names: tuple[str, ...]
    mass_scale: Array
    inertia_scale: Array


class DynamicsModel:
    """Inverse dynamics of the arm from the controller's model.

    The inertia of each moving body is scaled by one factor (so that it stays a physical inertia)
    and its mass by another, both drawn from ``1 + U(-m, m)``. Armature and viscous damping are
    taken as known (they are identified easily on a real arm); dry friction and joint-limit
    constraints are not modelled.

    Args:
        robot: the robot whose model file to load.
        rng: source of the mismatch; ``None`` with both mismatches 0 gives the nominal model.
        mass_mismatch: half-width m of the uniform relative mass error.
        inertia_mismatch: half-width of the uniform relative inertia error.
        gravity: magnitude of gravity along -z, m/s^2 (the scenario's ``world.gravity``).
    """

    def __init__(
        self,
        robot: Robot,
        rng: np.random.Generator | None = None,
        mass_mismatch: float = 0.0,
        inertia_mismatch: float = 0.0,
        gravity: float = 9.81,
    ) -> None:
        for name, value in (
            ("mass_mismatch", mass_mismatch),
            ("inertia_mismatch", inertia_mismatch),
        ):
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{name}: must be in [0, 1), got {value}")
        if rng is None and (mass_mismatch or inertia_mismatch):
            raise ValueError("a model mismatch needs an explicit rng (seeded numpy Generator)")
        self.model = _robot_model(robot.robot_xml)
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        # nothing reads this model's sensors (the F/T sensor is the plant's): not computed
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        self.model.opt.gravity[:] = (0.0, 0.0, -gravity)
        self.data = mujoco.MjData(self.model)
        if self.model.nv != 6 or self.model.njnt != len(JOINT_NAMES):
            raise ValueError(
                f"robot {robot.name!r}: controller model has nv={self.model.nv}, not 6"
            )

        plate = self.model.site(FT_SITE).bodyid[0]
        if robot.plate_mass and abs(self.model.body_mass[plate] - robot.plate_mass) > 1e-12:
            # another end effector than the model file's (`ballcatch.robot.mount`)
            scale = robot.plate_mass / self.model.body_mass[plate]
            self.model.body_mass[plate] = robot.plate_mass
            self.model.body_inertia[plate] *= scale
        self.model.body_pos[plate, 2] += robot.plate_offset
        moving = np.array([b for b in range(1, self.model.nbody) if _has_dof_above(self.model, b)])
        n = len(moving)
        mass_scale = 1.0 + (rng.uniform(-mass_mismatch, mass_mismatch, n) if rng else np.zeros(n))
        inertia_scale = 1.0 + (
            rng.uniform(-inertia_mismatch, inertia_mismatch, n) if rng else np.zeros(n)
        )
        self.model.body_mass[moving] *= mass_scale
        self.model.body_inertia[moving] *= inertia_scale[:, None]
        self.mismatch = Mismatch(
            body_names=tuple(self.model.body(int(b)).name for b in moving),
            mass_scale=mass_scale,
            inertia_scale=inertia_scale,
        )

    @classmethod
    def from_config(
        cls, robot: Robot, cfg: ScenarioConfig, rng: np.random.Generator | None = None
    ) -> DynamicsModel:
        """The controller's model for a scenario: the scenario's gravity, and with ``rng`` the
        configured mass and inertia mismatch (without it, the nominal model)."""
        if rng is None:
            return cls(robot, gravity=cfg.world.gravity)
        return cls(
            robot, rng, cfg.robot.mass_mismatch, cfg.robot.inertia_mismatch, cfg.world.gravity
        )

    def _set_state(self, q: Array, qd: Array | None = None) -> None:
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0 if qd is None else qd

    def mass_matrix(self, q: Array) -> Array:
        """Joint-space inertia B(q) including armature, (6, 6), kg m^2."""
        self._set_state(q)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_crb(self.model, self.data)
        full = np.zeros((6, 6))
        mujoco.mj_fullM(self.model, self.data, full)
        return full

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array) -> Array:
        """Joint torques for a motion: B(q) qdd + C(q, qd) qd + g(q) + D qd, (6,), N m.

        Args:
            q, qd, qdd: (6,) joint positions (rad), velocities (rad/s), accelerations (rad/s^2).
        """
        return self.inverse_dynamics_view(q, qd, qdd).copy()

    def inverse_dynamics_view(self, q: Array, qd: Array, qdd: Array) -> Array:
        """`inverse_dynamics` without the copy: the model's own (6,) array of the result,
        which the next call overwrites (read it before)."""
        data = self.data
        data.qpos[:] = q
        data.qvel[:] = qd
        data.qacc[:] = qdd
        mujoco.mj_inverse(self.model, data)
        return data.qfrc_inverse

    def bias(self, q: Array, qd: Array) -> Array:
        """Bias torques C(q, qd) qd + g(q) + D qd, (6,), N m: the torques needed for zero
        joint acceleration (Coriolis, centrifugal, gravity, viscous damping)."""
        return self.inverse_dynamics(q, qd, np.zeros(6))

    def gravity(self, q: Array) -> Array:
        """Gravity torques g(q), (6,), N m."""
        return self.inverse_dynamics(q, np.zeros(6), np.zeros(6))


#: The robot-only models of this process, by (model file, its mtime in ns) (`_robot_model`).
_MODELS: dict[tuple[str, int], mujoco.MjModel] = {}


def _robot_model(robot_xml: Path) -> mujoco.MjModel:
    """A fresh copy of the model file's compiled model (each `DynamicsModel` changes its own),
    compiled once per process while the file is unchanged: copying costs less than MuJoCo's
    parser and compiler."""
    key = (str(robot_xml), Path(robot_xml).stat().st_mtime_ns)
    if key not in _MODELS:
        _MODELS[key] = mujoco.MjModel.from_xml_path(key[0])
    return copy.deepcopy(_MODELS[key])


def _has_dof_above(model: mujoco.MjModel, body: int) -> bool:
    """Whether ``body`` moves with some joint (it or an ancestor has a degree of freedom)."""
    while body > 0:
        if model.body_dofnum[body] > 0:
            return True
        body = model.body_parentid[body]
    return False
