"""The robot as the controller side knows it: kinematics, limits and the model files.

`load_robot` reads a Menagerie-style model folder (``models/<name>/<name>.xml``) and derives the
kinematics from the model file itself (the analytic solver's link lengths and offsets from the
joint anchors, or the numerical solver's chain), so that the numbers live in one place.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ballcatch.robot import kinematics
from ballcatch.robot.clearance import ArmVolume
from ballcatch.robot.kinematics import ArmGeometry, Array
from ballcatch.robot.solver import SOLVERS, AnalyticKinematics, Kinematics

MODELS_DIR = Path(__file__).parent / "models"

#: Names the model file must use.
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
TOOL_SITE = "plate_centre"
FT_SITE = "ft_sensor"
_EXPECTED_AXES = np.array([[0, 0, 1], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]], float)


@dataclass(frozen=True, eq=False)
class Robot:
    """A six-axis arm with a plate as tool: its limits, its plate and its `Kinematics`.

    Attributes:
        name: model folder name, e.g. ``"rx90b"``.
        robot_xml: the MJCF file with the robot alone.
        scene_xml: the MJCF scene (robot, floor, light) that includes it.
        kinematics: the `Kinematics` solver the robot delegates fk, Jacobian and IK to
            (`ballcatch.robot.solver`); ``geometry`` gives the analytic one's link lengths.
        joint_limits: (6, 2) lower/upper joint angle, rad.
        velocity_limits: (6,) joint speed limits, rad/s.
        torque_limits: (6,) actuator torque limits, N m.
        home: (6,) the ``home`` keyframe, rad.
        ready: (6,) the ``ready`` keyframe, rad: where the arm waits for a throw (falls back
            to ``home`` for a model without one).
        plate_mass: mass the F/T sensor carries (the plate body and what it holds), kg.
        plate_com: (3,) its centre of mass in the sensor frame, m.
        plate_surface: (3,) the plate centre (top surface, ``plate_centre`` site) in the
            sensor frame, m; the sensor and plate axes are parallel.
        plate_inertia: (3, 3) the sensor-carried body's inertia about its centre of mass, in
            the sensor frame, kg m^2.
        plate_radius: radius of the round plate (the ``plate`` collision cylinder), m.
        end_effector: ``"rigid"`` (the model file's) or ``"compliant"``
            (`ballcatch.robot.mount.with_end_effector`: the plate fields are the mount's).
        plate_offset: how much further from the flange the plate sits than in the model file,
            m (the compliant mount's guide; the kinematics' tool frame includes it).
    """

    name: str
    robot_xml: Path
    scene_xml: Path
    kinematics: Kinematics
    joint_limits: Array
    velocity_limits: Array
    torque_limits: Array
    home: Array
    ready: Array
    joint_names: tuple[str, ...] = field(default=JOINT_NAMES)
    plate_mass: float = 0.0
    plate_com: Array = field(default_factory=lambda: np.zeros(3))
    plate_surface: Array = field(default_factory=lambda: np.zeros(3))
    plate_inertia: Array = field(default_factory=lambda: np.zeros((3, 3)))
    plate_radius: float = 0.17
    end_effector: str = "rigid"
    plate_offset: float = 0.0

    @property
    def n_joints(self) -> int:
        """How many joints the arm has (the length of q, qd, tau and the limits' rows)."""
        return len(self.joint_names)

    @property
    def geometry(self) -> ArmGeometry:
        """The analytic solver's link lengths (AttributeError for a numerical one)."""
        geometry = getattr(self.kinematics, "geometry", None)
        if geometry is None:
            raise AttributeError(f"robot {self.name!r}: {self.kinematics.name} kinematics "
                                 "have no link lengths")  # fmt: skip
        return geometry

    def fk(self, q: Array) -> tuple[Array, Array]:
        """Plate-centre pose ``(p_world_plate (..., 3) m, R_world_plate (..., 3, 3))``."""
        return self.kinematics.fk(q)

    def jacobian(self, q: Array) -> Array:
        """Plate-centre Jacobian (..., 6, 6), world frame, linear rows first, then angular."""
        return self.kinematics.jacobian(q)

    def ik(self, p_world_plate: Array, R_world_plate: Array) -> list[Array]:
        """All joint solutions (each (6,), rad) within the joint limits, with the 2 pi twins
        of joints whose range exceeds a turn; [] if unreachable."""
        p = np.asarray(p_world_plate, dtype=float).reshape(3)
        R = np.asarray(R_world_plate, dtype=float).reshape(3, 3)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
            return []
        return self.kinematics.ik_solutions(p, R, self.joint_limits)

    def ik_batch(
        self, p_world_plate: Array, R_world_plate: Array, reference: Array | None = None
    ) -> tuple[Array, Array]:
        """Every IK branch of many plate poses (N, 3), (N, 3, 3) at once: joint angles
        (N, B, 6) inside the ranges (2 pi twins nearest ``reference``: (6,), one per pose
        (N, 6) or (N, 1, 6)) and valid (N, B), B = ``kinematics.n_branches``
        (`Kinematics.ik_branches`, `kinematics.solutions_within`)."""
        Q, reachable = self.kinematics.ik_branches(p_world_plate, R_world_plate)
        if reference is not None and np.ndim(reference) == 2:
            reference = np.asarray(reference, dtype=float)[:, None]
        return kinematics.solutions_within(Q, reachable, self.joint_limits, reference)

    def ik_on_branch(
        self, p_world_plate: Array, R_world_plate: Array, branch: Array, reference: Array
    ) -> tuple[Array, Array]:
        """One IK branch per plate pose (labels (N,) of `branch_of`): joint angles (N, 6)
        inside the ranges (2 pi twins nearest ``reference``, (6,) or (N, 6)) and valid (N,)."""
        Q, reachable = self.kinematics.ik_on_branch(p_world_plate, R_world_plate, branch, reference)
        Q, valid = kinematics.solutions_within(
            Q[:, None], reachable[:, None], self.joint_limits,
            np.asarray(reference, dtype=float)[..., None, :]
            if np.ndim(reference) == 2 else reference,
        )  # fmt: skip
        return Q[:, 0], valid[:, 0]

    def branch_of(self, q: Array) -> Array:
        """The IK branch labels of joint vectors (N, 6), (N,)."""
        return self.kinematics.branch_of(q)

    def follow_path(self, q_start: Array, P: Array, R: Array) -> tuple[Array, Array]:
        """Joint angles (N, 6) along a plate path on the branch of ``q_start`` and reachable
        (N,) (`Kinematics.follow_path`)."""
        return self.kinematics.follow_path(q_start, P, R)

    def wrist_points(self, q: Array) -> Array:
        """The wrist centres (..., 3) of joint vectors (..., 6), m."""
        return self.kinematics.wrist_points(q)

    @functools.cached_property
    def volume(self) -> ArmVolume:
        """The arm's collision geoms (the plate's left out), from the model file."""
        return ArmVolume.from_model_file(self.robot_xml)

    def within_joint_limits(self, q: Array, margin: float = 0.0) -> Array:
        """Whether each joint vector (..., 6) lies inside the joint ranges, each less
        ``margin`` (rad) at both ends, shape (...)."""
        q = np.asarray(q, dtype=float)
        low, high = self.joint_limits[:, 0] + margin, self.joint_limits[:, 1] - margin
        return np.all((q >= low) & (q <= high), axis=-1)


def load_robot(name: str = "rx90b", kinematics_solver: str = "auto") -> Robot:
    """Load the robot ``name`` from ``ballcatch/robot/models/<name>/``.

    ``kinematics_solver``: ``analytic`` (a spherical-wrist arm of `kinematics.ArmGeometry`'s
    structure), ``numerical`` (any six-hinge serial chain, `ballcatch.robot.numerical`) or
    ``auto`` (analytic where the structure allows). Loaded once per process: the same `Robot`
    while the model file is unchanged (do not write into its arrays).

    Raises:
        FileNotFoundError: no such model folder (the message lists the known ones).
        ValueError: the model lacks the expected names, a joint has a nonzero ``ref``, or
            ``analytic`` was asked of a model without that structure (the message says what
            differs).
    """
    if kinematics_solver not in SOLVERS:
        raise ValueError(f"kinematics solver {kinematics_solver!r}: expected one of {SOLVERS}")
    robot_xml = MODELS_DIR / name / f"{name}.xml"
    if not robot_xml.is_file():
        raise FileNotFoundError(
            f"robot {name!r}: no model {robot_xml} (known robots: {known_robots()})"
        )
    key = (name, kinematics_solver, robot_xml.stat().st_mtime_ns)
    robot = _LOADED.get(key)
    if robot is None:
        robot = _LOADED[key] = _read_robot(name, kinematics_solver, robot_xml)
    return robot


#: `load_robot`'s robots of this process, by (name, solver, the model file's mtime in ns): each
#: episode asks for its robot again, and reading the model costs more than the episode's reset.
#: Nothing may write into a robot's arrays (tests/robot/test_model.py holds an episode to it);
#: they stay writeable, as numba's kernels take them without another compiled signature.
_LOADED: dict[tuple[str, str, int], Robot] = {}


def _read_robot(name: str, kinematics_solver: str, robot_xml: Path) -> Robot:
    """`load_robot`'s work: the robot ``name`` read from its model file ``robot_xml``, with the
    solver asked for (validated by the caller)."""
    folder = robot_xml.parent
    model = mujoco.MjModel.from_xml_path(str(robot_xml))
    joint_ids = [model.joint(j).id for j in JOINT_NAMES]
    actuator_ids = [model.actuator(j).id for j in JOINT_NAMES]
    joint_limits = model.jnt_range[joint_ids].copy()
    refs = model.qpos0[[model.jnt_qposadr[j] for j in joint_ids]]
    if np.any(refs != 0.0):
        # MuJoCo turns a hinge by qpos - ref; both solvers take the model's q = 0 as the zero
        raise ValueError(f"robot {name!r}: joint ref must be 0 (got {refs.tolist()} rad)")
    solver: Kinematics
    if kinematics_solver == "numerical":
        solver = _numerical(model, joint_limits)
    else:
        try:
            solver = AnalyticKinematics(_geometry_from_model(model, name))
        except ValueError:
            if kinematics_solver == "analytic":
                raise
            solver = _numerical(model, joint_limits)
    addresses = [model.jnt_qposadr[j] for j in joint_ids]
    home = model.key("home").qpos[addresses].copy()
    try:
        ready = model.key("ready").qpos[addresses].copy()
    except KeyError:
        ready = home.copy()
    plate_mass, plate_com, plate_surface, plate_inertia = _plate_from_model(model)
    plate_radius = float(model.geom("plate").size[0])
    return Robot(
        name=name,
        robot_xml=robot_xml,
        scene_xml=folder / "scene.xml",
        kinematics=solver,
        joint_limits=joint_limits,
        velocity_limits=model.numeric("velocity_limits").data.copy(),
        torque_limits=model.actuator_ctrlrange[actuator_ids, 1].copy(),
        home=home,
        ready=ready,
        plate_mass=plate_mass,
        plate_com=plate_com,
        plate_surface=plate_surface,
        plate_inertia=plate_inertia,
        plate_radius=plate_radius,
    )


def robot_from_config(section) -> Robot:
    """`load_robot` for a ``[robot]`` section (`ballcatch.config.RobotConfig`): its ``name``
    and ``kinematics`` (the end effector is `ballcatch.robot.mount.with_end_effector`'s)."""
    return load_robot(section.name, section.kinematics)


def known_robots() -> list[str]:
    """The model folders under `MODELS_DIR` (each holds ``<name>/<name>.xml``)."""
    return sorted(p.name for p in MODELS_DIR.iterdir() if (p / f"{p.name}.xml").is_file())


def _numerical(model: mujoco.MjModel, joint_limits: Array) -> Kinematics:
    from ballcatch.robot.numerical import NumericalKinematics

    return NumericalKinematics.from_model(model, JOINT_NAMES, TOOL_SITE, joint_limits)


def _plate_from_model(model: mujoco.MjModel) -> tuple[float, Array, Array, Array]:
    """Mass, centre of mass and inertia (about the centre of mass) of the body carrying the F/T
    site, and the plate centre, in the sensor frame; checks that sensor and plate axes are
    parallel and that the body carries nothing else."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    sensor = data.site(FT_SITE)
    R_ws = sensor.xmat.reshape(3, 3)
    if not np.allclose(R_ws, data.site(TOOL_SITE).xmat.reshape(3, 3), atol=1e-12):
        raise ValueError(f"sites {FT_SITE!r} and {TOOL_SITE!r} must have parallel axes")
    body = model.site(FT_SITE).bodyid[0]
    mass = float(model.body_subtreemass[body])
    if abs(mass - float(model.body_mass[body])) > 1e-12:
        raise ValueError(f"the body of site {FT_SITE!r} must carry no child bodies")
    com = R_ws.T @ (data.subtree_com[body] - sensor.xpos)
    surface = R_ws.T @ (data.site(TOOL_SITE).xpos - sensor.xpos)
    R_wi = data.ximat[body].reshape(3, 3)  # the inertia's principal axes
    R_si = R_ws.T @ R_wi
    inertia = R_si @ np.diag(model.body_inertia[body]) @ R_si.T
    return mass, com, surface, inertia


def _geometry_from_model(model: mujoco.MjModel, name: str) -> ArmGeometry:
    """Read the link lengths from the joint anchors at q = 0 and check the structure of
    `kinematics.ArmGeometry` (ValueError naming what differs)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    anchors = np.array([data.joint(j).xanchor for j in JOINT_NAMES])
    axes = np.array([data.joint(j).xaxis for j in JOINT_NAMES])
    tool = data.site(TOOL_SITE).xpos.copy()
    if not np.allclose(axes, _EXPECTED_AXES, atol=1e-12):
        raise ValueError(
            f"robot {name!r}: joint axes at q=0 are {axes.tolist()}, expected z,y,y,z,y,z"
        )
    a1, lateral = float(anchors[1, 0]), float(anchors[4, 1])
    if not np.allclose(anchors[0, :2], 0.0, atol=1e-12):
        raise ValueError(f"robot {name!r}: joint 1 must turn about the base's z axis")
    if not np.allclose(anchors[1:3, 0], a1, atol=1e-12):
        raise ValueError(f"robot {name!r}: joints 2 and 3 must lie {a1} m in front of joint 1")
    forearm = np.vstack([anchors[3:, :2], tool[:2]])
    if not np.allclose(forearm, [a1, lateral], atol=1e-12):
        raise ValueError(f"robot {name!r}: joints 4-6 and the tool are not on one vertical line")
    if not np.allclose(data.site(TOOL_SITE).xmat, np.eye(3).ravel(), atol=1e-12):
        raise ValueError(f"robot {name!r}: site {TOOL_SITE!r} is not aligned with the flange")
    if abs(anchors[0, 2]) > 1e-12 or abs(anchors[4, 2] - anchors[5, 2]) > 1e-12:
        raise ValueError(f"robot {name!r}: joint 1 must sit at the base, joints 5 and 6 must cross")
    return ArmGeometry(
        d1=float(anchors[1, 2]),
        a2=float(anchors[2, 2] - anchors[1, 2]),
        d4=float(anchors[4, 2] - anchors[2, 2]),
        d6=float(tool[2] - anchors[4, 2]),
        a1=a1,
        lateral=lateral,
    )
