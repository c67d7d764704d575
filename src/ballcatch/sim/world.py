"""The plant: MuJoCo world with the robot, the basketball, the floor and the stereo cameras.

`build_world` assembles the scene in code from the robot's Menagerie-style ``scene.xml`` and the
scenario config. `World` steps it, applies quadratic air drag to the ball (its drag constant
scaled by ``[ball] plant_drag_scale``) and, with ``[ball] spin``, the Magnus force and the spin
decay torque, and answers two kinds of questions, kept apart on purpose:

* `World.sense` returns `RobotSensors` (encoders and F/T sensor, with noise): the only view of the
  plant the controller side is given;
* the ``truth_*`` methods read the simulator's ground truth, for the outcome judge, the
  evaluation and the tests only. Controller-side code must never call them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from ballcatch.ball import ball_inertia, magnus_acceleration, spin_decay_torque
from ballcatch.ball import drag_constant as ball_drag_constant
from ballcatch.config import ScenarioConfig
from ballcatch.perception.camera import StereoRig, stereo_rig
from ballcatch.robot import FT_SITE, TOOL_SITE, Robot, robot_from_config
from ballcatch.robot.mount import MOUNT_JOINT, add_compliant_mount, with_end_effector
from ballcatch.sensors import RobotSensors
from ballcatch.sim.contact import restitution_contact
from ballcatch.vector3 import cross

Array = NDArray[np.float64]

BALL_BODY = "ball"
BALL_GEOM = "ball"
#: Viewpoint like the paper's snapshots: beside the robot, looking across the throw.
OVERVIEW_CAMERA = "overview"


def drag_constant(cfg: ScenarioConfig) -> float:
    """k of the drag acceleration ``a = -k |v| v`` of the configured ball, 1/m (0 when drag is
    off): what the controller side assumes. The plant's is `plant_drag_constant`."""
    return ball_drag_constant(cfg.ball, cfg.world)


def plant_drag_constant(cfg: ScenarioConfig) -> float:
    """k of the plant's drag acceleration, 1/m: `drag_constant` times ``[ball]
    plant_drag_scale``."""
    return drag_constant(cfg) * cfg.ball.plant_drag_scale


#: The compiled plant models of this process, by `_world_key` (`compiled_world`).
_COMPILED: dict[tuple, mujoco.MjModel] = {}


def compiled_world(cfg: ScenarioConfig, robot: Robot, rig: StereoRig) -> mujoco.MjModel:
    """`build_world`'s model, compiled once per process for equal inputs: a fresh copy each
    call (an episode may change its model, a fault the actuators' limits, say). A campaign's
    episodes share one scenario, and MuJoCo's compiler costs more than copying its model."""
    key = _world_key(cfg, robot, rig)
    if key not in _COMPILED:
        if len(_COMPILED) >= 8:  # a sweep over ball or world settings: keep few models
            _COMPILED.clear()
        _COMPILED[key] = build_world(cfg, robot, rig)
    return copy.deepcopy(_COMPILED[key])


def _world_key(cfg: ScenarioConfig, robot: Robot, rig: StereoRig) -> tuple:
    """What `build_world` reads: the scenario (all of it, as JSON), the robot's scene file and
    the cameras' poses and intrinsics."""
    cameras = tuple(
        (
            camera.name,
            camera.has_distortion,
            camera.p_world_cam.tobytes(),
            camera.mujoco_quat.tobytes(),
            tuple((k, tuple(v)) for k, v in sorted(camera.mujoco_intrinsics().items())),
        )
        for camera in rig
    )
    return cfg.model_dump_json(), str(robot.scene_xml), cameras


def build_world(
    cfg: ScenarioConfig, robot: Robot | None = None, rig: StereoRig | None = None
) -> mujoco.MjModel:
    """Compile the plant's MuJoCo model for a scenario.

    The robot's scene (robot at the origin, floor, light) gets the ball (a free body), the two
    stereo cameras of the rig, an overview camera, and contact parameters calibrated so that the
    ball's restitution against plate and floor is the configured one. ``rig`` replaces the
    configured stereo rig (e.g. one loaded from a calibration file); its cameras are rendered
    with exactly their intrinsics (principal point, fx, fy), which MuJoCo supports, but without
    lens distortion, which it does not.
    """
    robot = robot or robot_from_config(cfg.robot)
    spec = mujoco.MjSpec.from_file(str(robot.scene_xml))
    spec.option.timestep = cfg.world.timestep
    spec.option.gravity = [0.0, 0.0, -cfg.world.gravity]
    spec.visual.global_.offwidth = max(cfg.cameras.width, 1280)
    spec.visual.global_.offheight = max(cfg.cameras.height, 1024)

    if cfg.robot.end_effector == "compliant":
        add_compliant_mount(spec, cfg.robot, cfg.world.gravity)
    # (rigid: the robot's model exactly as its folder has it)

    ball_cfg = cfg.ball
    friction = [ball_cfg.sliding_friction, ball_cfg.torsional_friction, ball_cfg.rolling_friction]
    # The plate and the floor have contact priority over the ball, so their parameters are used.
    for geom_name, restitution in (
        ("plate", ball_cfg.restitution_plate),
        ("floor", ball_cfg.restitution_floor),
    ):
        contact = restitution_contact(restitution, cfg.world.timestep, ball_cfg.contact_time)
        geom = spec.geom(geom_name)
        geom.solref = list(contact.solref)
        geom.solimp = list(contact.solimp)
        geom.friction = friction
        geom.condim = 6

    ball = spec.worldbody.add_body(name=BALL_BODY, pos=[0.5, 2.0, 1.5])
    ball.add_freejoint(name=BALL_BODY)
    inertia = ball_inertia(ball_cfg)
    ball.explicitinertial = True
    ball.ipos = [0.0, 0.0, 0.0]  # MjSpec leaves it unset (NaN) otherwise
    ball.iquat = [1.0, 0.0, 0.0, 0.0]
    ball.mass = ball_cfg.mass
    ball.inertia = [inertia, inertia, inertia]
    ball.add_geom(
        name=BALL_GEOM,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[ball_cfg.radius, 0.0, 0.0],
        rgba=[0.85, 0.35, 0.08, 1.0],
        contype=1,
        conaffinity=3,
        condim=6,
        priority=0,
        density=0.0,
    )

    for camera in rig or stereo_rig(cfg.cameras):
        if camera.has_distortion:
            raise ValueError(f"{camera.name}: MuJoCo cannot render lens distortion")
        spec.worldbody.add_camera(
            name=camera.name,
            pos=camera.p_world_cam.tolist(),
            quat=camera.mujoco_quat.tolist(),
            **camera.mujoco_intrinsics(),
        )
    spec.worldbody.add_camera(
        name=OVERVIEW_CAMERA,
        pos=[2.6, 0.9, 1.3],
        xyaxes=[-0.3, 0.95, 0.0, -0.15, -0.05, 0.99],
        fovy=55,
    )
    return spec.compile()


@dataclass(frozen=True)
class BallState:
    """Ground-truth ball state (judge and evaluation only): position (3,) m, velocity (3,) m/s,
    angular velocity (3,) rad/s, world frame."""

    position: Array
    velocity: Array
    angular_velocity: Array


@dataclass(frozen=True)
class TruthViews:
    """Live, read-only views into MuJoCo's state of the ground truth the episode log reads every
    control period (judge, log and evaluation only, like the ``truth_*`` methods): made once per
    world, they follow the plant as it steps, so read them at once (copy what must be kept).

    Attributes:
        ball_position: (3,) the ball centre, world frame, m.
        ball_velocity: (3,) the ball's velocity, m/s.
        plate_position: (3,) the plate centre (the tool site), m.
        plate_rotation: (3, 3) the plate frame's axes (columns) in the world frame.
    """

    ball_position: Array
    ball_velocity: Array
    plate_position: Array
    plate_rotation: Array


def _as_slice(index: Array) -> slice | Array:
    """``index`` (k,) as the slice it spans if it is a run of consecutive integers (reading a
    slice of a MuJoCo array is a view, cheaper than the copy an index array makes), else
    itself."""
    first = int(index[0])
    if np.array_equal(index, np.arange(first, first + len(index))):
        return slice(first, first + len(index))
    return index


def _sensor_noise(robot_cfg, n_joints: int) -> tuple[slice | Array | None, Array]:
    """Which entries of a sensor reading (q, qd, force, torque: (2 n_joints + 6,)) get noise,
    and their noise std (k,) (rad, rad/s, N, N m), the quantities of zero std left out (None:
    no noise at all)."""
    stds = np.concatenate(
        [
            np.full(n_joints, robot_cfg.encoder_position_noise),
            np.full(n_joints, robot_cfg.encoder_velocity_noise),
            np.full(3, robot_cfg.ft_force_noise),
            np.full(3, robot_cfg.ft_torque_noise),
        ]
    )
    noisy = np.flatnonzero(stds > 0.0)
    if noisy.size == 0:
        return None, stds[noisy]
    return _as_slice(noisy), stds[noisy]


#: MuJoCo warnings that end an episode's trust in its physics (`World.simulation_warnings`).
SIMULATION_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


class World:
    """The simulated plant of one episode.

    Args:
        cfg: the scenario.
        rng: source of sensor noise (an explicit, seeded generator).
        robot: the robot (loaded from ``cfg.robot.name`` if not given).
        rig: the stereo cameras (built from ``cfg.cameras`` if not given).
    """

    def __init__(
        self,
        cfg: ScenarioConfig,
        rng: np.random.Generator,
        robot: Robot | None = None,
        rig: StereoRig | None = None,
    ):
        self.cfg = cfg
        self.robot = with_end_effector(robot or robot_from_config(cfg.robot), cfg.robot)
        self.cameras: StereoRig = rig or stereo_rig(cfg.cameras)
        self.model = compiled_world(cfg, self.robot, self.cameras)
        self.data = mujoco.MjData(self.model)
        self.rng = rng
        self._qpos = _as_slice(
            np.array([self.model.joint(j).qposadr[0] for j in self.robot.joint_names])
        )
        self._dof = _as_slice(
            np.array([self.model.joint(j).dofadr[0] for j in self.robot.joint_names])
        )
        self._actuators = np.array([self.model.actuator(j).id for j in self.robot.joint_names])
        ball_joint = self.model.joint(BALL_BODY)
        self._ball_qpos = ball_joint.qposadr[0]
        self._ball_dof = ball_joint.dofadr[0]
        self._ball_body = self.model.body(BALL_BODY).id
        self._ball_geom = self.model.geom(BALL_GEOM).id
        self._tool_site = self.model.site(TOOL_SITE).id
        self._geom_names = tuple(self.model.geom(i).name for i in range(self.model.ngeom))
        data = self.data  # its arrays stay where they are for its lifetime: views of them hold
        self.truth_views = TruthViews(
            ball_position=data.qpos[self._ball_qpos : self._ball_qpos + 3],
            ball_velocity=data.qvel[self._ball_dof : self._ball_dof + 3],
            plate_position=data.site_xpos[self._tool_site],
            plate_rotation=data.site_xmat[self._tool_site].reshape(3, 3),
        )
        for name in ("ball_position", "ball_velocity", "plate_position", "plate_rotation"):
            getattr(self.truth_views, name).flags.writeable = False  # MuJoCo's arrays stay so
        self._ball_force = data.xfrc_applied[self._ball_body, :3]
        self._ball_velocity = self.truth_views.ball_velocity
        actuators = _as_slice(self._actuators)
        # a view of ctrl if the actuators are a run (else None: ctrl indexed each step)
        self._ctrl = data.ctrl[actuators] if isinstance(actuators, slice) else None
        self._twist = np.empty(6)  # the plate twist's buffer (_read_plate_twist)
        compliant = cfg.robot.end_effector == "compliant"
        mount = self.model.joint(MOUNT_JOINT) if compliant else None
        self._mount_qpos = int(mount.qposadr[0]) if mount is not None else None
        self._mount_dof = int(mount.dofadr[0]) if mount is not None else None
        self._drag_k = plant_drag_constant(cfg)
        self._spin = cfg.ball.spin
        self._drag_force_per_speed2 = -self._drag_k * cfg.ball.mass  # F = -k m |v| v
        self._force_adr = self.model.sensor("ft_force").adr[0]
        self._torque_adr = self.model.sensor("ft_torque").adr[0]
        self._ft = _as_slice(
            np.r_[self._force_adr : self._force_adr + 3, self._torque_adr : self._torque_adr + 3]
        )
        self.torque_limits = self.model.actuator_ctrlrange[self._actuators].copy()
        # the F/T sensor's offset in this episode (what the tare before the throw left)
        robot_cfg = cfg.robot
        self.ft_bias = (
            rng.normal(0.0, robot_cfg.ft_force_bias, 3) if robot_cfg.ft_force_bias else np.zeros(3),
            rng.normal(0.0, robot_cfg.ft_torque_bias, 3)
            if robot_cfg.ft_torque_bias
            else np.zeros(3),
        )
        self._n_joints = len(self.robot.joint_names)
        self._ft_bias = np.concatenate(self.ft_bias)
        self._noisy, self._noise_std = _sensor_noise(robot_cfg, self._n_joints)
        self.reset()

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(
        self,
        q: Array | None = None,
        qd: Array | None = None,
        ball_position: Array | None = None,
        ball_velocity: Array | None = None,
        ball_angular_velocity: Array | None = None,
    ) -> None:
        """Reset to joint state ``q, qd`` (default: home at rest) and a ball state: position
        (3,) m, velocity (3,) m/s, angular velocity (3,) rad/s (default 0), world frame.

        Without a ball state the ball rests on the floor far from the robot, out of the way.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos] = self.robot.home if q is None else q
        self.data.qvel[self._dof] = 0.0 if qd is None else qd
        if ball_position is None:
            ball_position = [0.5, 2.5, self.cfg.ball.radius]
        a = self._ball_qpos
        self.data.qpos[a : a + 3] = ball_position
        self.data.qpos[a + 3 : a + 7] = [1.0, 0.0, 0.0, 0.0]
        b = self._ball_dof
        self.data.qvel[b : b + 3] = 0.0 if ball_velocity is None else ball_velocity
        # the free joint's angular velocity is in the body frame, here the world's (identity quat)
        self.data.qvel[b + 3 : b + 6] = (
            0.0 if ball_angular_velocity is None else ball_angular_velocity
        )
        if self._mount_qpos is not None:  # the plate at rest on its spring in this pose
            mujoco.mj_kinematics(self.model, self.data)
            normal_up = self.data.site(TOOL_SITE).xmat.reshape(3, 3)[2, 2]
            joint = self.model.joint(MOUNT_JOINT)
            free_length = float(self.model.qpos_spring[joint.qposadr[0]])
            self.data.qpos[self._mount_qpos] = free_length * (1.0 - normal_up)
        mujoco.mj_forward(self.model, self.data)

    def step(self, tau: Array) -> None:
        """Advance one timestep with joint torques ``tau`` (n_joints,), N m (clipped by MuJoCo
        to the actuator range), quadratic air drag on the ball and, with ``[ball] spin``, its
        Magnus force and spin decay torque."""
        if self._ctrl is not None:
            self._ctrl[:] = tau
        else:
            self.data.ctrl[self._actuators] = tau
        if self._drag_k:
            vx, vy, vz = self._ball_velocity.tolist()
            c = self._drag_force_per_speed2 * math.sqrt(vx * vx + vy * vy + vz * vz)
            self._ball_force[:] = (c * vx, c * vy, c * vz)
        if self._spin:
            self._apply_spin()
        mujoco.mj_step(self.model, self.data)

    def _apply_spin(self) -> None:
        """Add the Magnus force to the ball's applied force (after the drag) and set the spin
        decay torque, world frame."""
        b, ball = self._ball_dof, self.cfg.ball
        R_world_ball = self.data.xmat[self._ball_body].reshape(3, 3)
        omega = R_world_ball @ self.data.qvel[b + 3 : b + 6]  # the free joint's is body frame
        v = self.data.qvel[b : b + 3]
        force = ball.mass * magnus_acceleration(v, omega, ball, self.cfg.world)
        if self._drag_k:
            self.data.xfrc_applied[self._ball_body, :3] += force
        else:
            self.data.xfrc_applied[self._ball_body, :3] = force
        self.data.xfrc_applied[self._ball_body, 3:] = spin_decay_torque(omega, ball)

    # ---- the controller's view -------------------------------------------------------------
    def sense(self) -> RobotSensors:
        """Encoders and F/T sensor with the configured noise (and the F/T sensor's bias of this
        episode): all the controller may read.

        One reading (q, qd, force, torque in one array) and one draw of the noise of the noisy
        quantities, in that order: the same numbers as a draw per quantity."""
        n, data = self._n_joints, self.data
        reading = np.empty(2 * n + 6)
        reading[:n] = data.qpos[self._qpos]
        reading[n : 2 * n] = data.qvel[self._dof]
        np.add(data.sensordata[self._ft], self._ft_bias, out=reading[2 * n :])
        if self._noisy is not None:
            # numpy's normal(0, std) is std times its standard normal
            reading[self._noisy] += self.rng.standard_normal(len(self._noise_std)) * self._noise_std
        return RobotSensors(
            t=float(data.time),
            q=reading[:n],
            qd=reading[n : 2 * n],
            force=reading[2 * n : 2 * n + 3],
            torque=reading[2 * n + 3 :],
        )

    # ---- ground truth: outcome judge, evaluation and tests only -------------------------------
    def truth_ball(self) -> BallState:
        a, b = self._ball_qpos, self._ball_dof
        R_world_ball = self.data.xmat[self._ball_body].reshape(3, 3)
        return BallState(
            position=self.data.qpos[a : a + 3].copy(),
            velocity=self.data.qvel[b : b + 3].copy(),
            # a free joint's angular velocity is in the body frame
            angular_velocity=R_world_ball @ self.data.qvel[b + 3 : b + 6],
        )

    def truth_ball_position(self) -> tuple[float, float, float]:
        """`truth_ball`'s position alone, (x, y, z) m (the image sources read it every frame)."""
        a = self._ball_qpos
        x, y, z = self.data.qpos[a : a + 3].tolist()
        return x, y, z

    def truth_joints(self) -> tuple[Array, Array]:
        """True joint positions and velocities (n_joints,), (n_joints,)."""
        return self.data.qpos[self._qpos].copy(), self.data.qvel[self._dof].copy()

    def truth_plate_pose(self) -> tuple[Array, Array]:
        """True plate-centre position (3,) and rotation (3, 3)."""
        site = self.data.site(TOOL_SITE)
        return site.xpos.copy(), site.xmat.reshape(3, 3).copy()

    def truth_plate_point_velocity(self, p_world: Array) -> Array:
        """True velocity (3,) m/s of the point ``p_world`` (3,) moving with the plate."""
        return self.truth_plate_point_velocities((p_world,))[0]

    def truth_plate_point_velocities(self, points: Sequence[Array]) -> list[Array]:
        """True velocities (3,) m/s of several points (3,) moving with the plate, from one
        reading of the plate's twist."""
        twist = self.truth_plate_twist()
        w, v, p_site = twist[:3], twist[3:], self.truth_views.plate_position
        return [v + cross(w, p - p_site) for p in points]

    def truth_plate_twist(self) -> Array:
        """True twist (6,) of the plate at its centre (the tool site), world axes: angular
        velocity rad/s, then the centre's linear velocity m/s."""
        return self._read_plate_twist().copy()

    def truth_plate_twist_floats(self) -> list[float]:
        """`truth_plate_twist` as 6 floats (w rad/s, then v m/s), without an array made (the
        log reads it every control period)."""
        return self._read_plate_twist().tolist()

    def _read_plate_twist(self) -> Array:
        """The plate's twist read into the world's buffer (overwritten by the next read)."""
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._tool_site, self._twist, 0
        )
        return self._twist

    def truth_joint_positions(self) -> list[float]:
        """`truth_joints`'s positions alone, as n_joints floats, rad."""
        return self.data.qpos[self._qpos].tolist()

    def truth_ball_contacts(self) -> set[str]:
        """Names of the geoms the ball touches now."""
        if not self.data.ncon:
            return set()
        ball, pairs = self._ball_geom, self.data.contact.geom  # (ncon, 2) geom ids
        return {
            self._geom_names[b if a == ball else a]
            for a, b in pairs[: self.data.ncon].tolist()
            if ball in (a, b)
        }

    def simulation_warnings(self) -> dict[str, int]:
        """The MuJoCo warnings of this episode that make its physics untrustworthy, by name
        (count): an unstable state MuJoCo reset (bad qacc, qpos, qvel) or a contact or
        constraint buffer that overflowed; {} for a sound run."""
        return {
            warning.name: int(self.data.warning[int(warning)].number)
            for warning in SIMULATION_WARNINGS
            if self.data.warning[int(warning)].number
        }

    def truth_mount_deflection(self) -> tuple[float, float]:
        """The compliant mount's slide-joint position (m, from the plate's rest point
        normal-up; negative: pushed in) and rate (m/s); (0, 0) on a rigid plate."""
        if self._mount_qpos is None:
            return 0.0, 0.0
        return float(self.data.qpos[self._mount_qpos]), float(self.data.qvel[self._mount_dof])

    def truth_ft_site_pose(self) -> tuple[Array, Array]:
        site = self.data.site(FT_SITE)
        return site.xpos.copy(), site.xmat.reshape(3, 3).copy()
