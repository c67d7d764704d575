"""The compliant end effector: the plate on a sprung, damped linear guide along its normal.

The paper's future work (section V): "a mechanical spring will be used to introduce an elastic
coupling between robot and end effector". The rigid plate sits on the F/T sensor on the flange;
the compliant one adds a linear guide between the sensor and the plate: a carriage that slides
along the plate normal, pushed out by a compression spring and braked by a viscous damper, with
end stops ``travel`` below and at the spring's free length above, carrying a lighter plate of
the same radius (``moving_mass`` in all: what the spring carries decides how much of an impact
comes back, the README's "Compliant mount"). The sensor stays on the flange, before the spring:
it measures the force the mount passes on, the plate's weight and inertia and the ball's push as
the spring and damper transmit them. Optionally two tilt axes through the sensor face with their
own stiffness and damping (a sprung gimbal).

In the MuJoCo model (`add_compliant_mount`) this is a slide joint (and two hinges) on the
``plate`` body, with MuJoCo's joint ``stiffness``, ``damping``, ``springref`` and ``range``, and
the body's mass and inertia scaled to ``moving_mass``. The F/T site stays on the plate body:
MuJoCo's force/torque sensor there reads the force passed through the joint, which is what a
flange-side sensor reads; its torque is taken about a point that moves with the plate, which
differs from the flange-side reading by (deflection x normal) x force: below 0.5 mm of contact
point for a ball at rest. The joint's zero is where the plate rests normal-up with nothing on
it, `MountParameters.extension` (the stroke and the guide's ends) further from the flange than
the rigid plate, which is where the robot's kinematics put the plate (`with_end_effector`: the
tool offset d6 grows by it); the spring is compressed by ``m_plate g / k`` at that point
(`static_deflection`). Numbers and the
real parts they come from: the robot model's README ("Compliant mount").

The controller never reads the joint: `ballcatch.control.mount_observer` infers the plate's
deflection from the F/T sensor, as a real system would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from ballcatch.config import RobotConfig
from ballcatch.robot.model import Robot

#: Names of the mount's joints in the plant (ground truth for the judge and tests only).
MOUNT_JOINT = "mount"
MOUNT_TILT_JOINTS = ("mount_tilt_x", "mount_tilt_y")
PLATE_BODY = "plate"
#: Length the guide adds beyond its stroke (end blocks, carriage), m.
GUIDE_CLEARANCE = 0.015


@dataclass(frozen=True)
class MountParameters:
    """The compliant mount along the plate normal.

    Attributes:
        stiffness: spring rate k, N/m.
        damping: viscous damping c, N s/m.
        travel: stroke below the rest point (normal-up, empty plate), m.
        moving_mass: what the spring carries: plate and carriage, kg.
        tilt_stiffness, tilt_damping: the tilt axes, N m/rad and N m s/rad (0: rigid in tilt).
    """

    stiffness: float
    damping: float
    travel: float
    moving_mass: float
    tilt_stiffness: float = 0.0
    tilt_damping: float = 0.0

    @classmethod
    def from_config(cls, robot: RobotConfig) -> MountParameters:
        return cls(
            stiffness=robot.mount_stiffness,
            damping=robot.mount_damping,
            travel=robot.mount_travel,
            moving_mass=robot.mount_moving_mass,
            tilt_stiffness=robot.mount_tilt_stiffness,
            tilt_damping=robot.mount_tilt_damping,
        )

    @property
    def extension(self) -> float:
        """How much further from the flange the plate sits than on the rigid mount, m: the
        guide's stroke plus `GUIDE_CLEARANCE`, so that the plate pushed in to its bottom stop
        stays clear of the sensor and the flange."""
        return self.travel + GUIDE_CLEARANCE

    @property
    def natural_frequency(self) -> float:
        """omega_n = sqrt(k / m) of the plate on its spring, rad/s."""
        return math.sqrt(self.stiffness / self.moving_mass)

    @property
    def damping_ratio(self) -> float:
        """zeta = c / (2 sqrt(k m)), dimensionless."""
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.moving_mass))

    def static_deflection(self, gravity: float, load: float = 0.0) -> float:
        """Compression of the spring under the moving mass plus ``load`` kg, normal-up, m."""
        return (self.moving_mass + load) * gravity / self.stiffness


def add_compliant_mount(spec: mujoco.MjSpec, robot: RobotConfig, gravity: float) -> MountParameters:
    """Put the ``plate`` body of a robot spec on the compliant mount (in place).

    The slide joint's ``springref`` is the spring's free length, `static_deflection` above the
    joint's zero, which is therefore the plate's rest point normal-up; its range runs from
    ``-travel`` (the bottom stop) to the free length (the top stop: the spring never pulls).

    Returns:
        the mount's parameters.
    """
    plate = spec.body(PLATE_BODY)
    if plate is None:
        raise ValueError(f"the robot model has no body {PLATE_BODY!r} to mount compliantly")
    mount = MountParameters.from_config(robot)
    scale = mount.moving_mass / float(plate.mass)
    plate.mass = mount.moving_mass
    plate.inertia = [scale * float(x) for x in plate.inertia]
    plate.pos = [plate.pos[0], plate.pos[1], plate.pos[2] + mount.extension]
    free_length = mount.static_deflection(gravity)
    plate.add_joint(
        name=MOUNT_JOINT,
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[0.0, 0.0, 1.0],
        stiffness=[mount.stiffness, 0.0, 0.0],
        springref=free_length,
        damping=[mount.damping, 0.0, 0.0],
        range=[-mount.travel, free_length],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=0.0,
        frictionloss=0.0,
    )
    if mount.tilt_stiffness > 0.0:
        for name, axis in zip(MOUNT_TILT_JOINTS, ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), strict=True):
            plate.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=axis,
                stiffness=[mount.tilt_stiffness, 0.0, 0.0],
                damping=[mount.tilt_damping, 0.0, 0.0],
                range=[-0.2, 0.2],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=0.0,
                frictionloss=0.0,
            )
    return mount


def with_end_effector(robot: Robot, cfg: RobotConfig) -> Robot:
    """The robot as the controller knows it with the scenario's end effector: the rigid one
    unchanged; with the compliant mount the plate's mass and inertia are the moving mass's (the
    same disc, scaled), and the plate sits `MountParameters.extension` further out (the kinematics'
    tool frame is the mount's rest point normal-up)."""
    if cfg.end_effector == "rigid":
        return robot
    import dataclasses

    scale = cfg.mount_moving_mass / robot.plate_mass
    extension = MountParameters.from_config(cfg).extension
    return dataclasses.replace(
        robot,
        kinematics=robot.kinematics.extended(extension),
        plate_mass=cfg.mount_moving_mass,
        plate_inertia=robot.plate_inertia * scale,
        end_effector=cfg.end_effector,
        plate_offset=extension,
    )
