"""The compliant end effector: the model option compiles with its joints, the plate rests on its
spring at the documented deflection, the controller's robot and dynamics know the moving mass,
and the rigid plate's results are what they were before the option existed."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import ConfigError, ScenarioConfig, config_from_dict, replace
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.robot import DynamicsModel, load_robot
from ballcatch.robot.mount import MOUNT_JOINT, MOUNT_TILT_JOINTS, MountParameters
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import DEFAULT_THROWS
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World


def compliant(cfg: ScenarioConfig | None = None, **robot) -> ScenarioConfig:
    cfg = cfg or ScenarioConfig()
    fields = {"end_effector": "compliant", **robot}
    return replace(cfg, robot=replace(cfg.robot, **fields))


def held(world: World, seconds: float, q=None) -> None:
    robot = world.robot
    controller = JointController(robot, DynamicsModel(robot), world.cfg.controller)
    controller.set_trajectory(JointTrajectory.hold(robot.home if q is None else q))
    ControlLoop(world, controller).run(seconds)


def test_the_compliant_model_adds_a_sprung_slide_joint_under_the_plate():
    rigid = World(ScenarioConfig(), np.random.default_rng(0))
    world = World(compliant(), np.random.default_rng(0))
    assert world.model.nq == rigid.model.nq + 1
    joint = world.model.joint(MOUNT_JOINT)
    cfg = world.cfg.robot
    assert world.model.body(joint.bodyid[0]).name == "plate"
    assert world.model.jnt_stiffness[joint.id] == cfg.mount_stiffness
    assert world.model.dof_damping[joint.dofadr[0]] == cfg.mount_damping
    assert joint.range[0] == -cfg.mount_travel
    assert world.model.body("plate").mass[0] == pytest.approx(cfg.mount_moving_mass)
    with pytest.raises(KeyError):
        rigid.model.joint(MOUNT_JOINT)
    # tilt axes only when asked for
    with pytest.raises(KeyError):
        world.model.joint(MOUNT_TILT_JOINTS[0])
    tilted = World(
        compliant(mount_tilt_stiffness=50.0, mount_tilt_damping=1.0), np.random.default_rng(0)
    )
    assert tilted.model.nq == rigid.model.nq + 3
    assert tilted.model.jnt_stiffness[tilted.model.joint(MOUNT_TILT_JOINTS[1]).id] == 50.0


@pytest.mark.parametrize("stiffness", [500.0, 2000.0])
def test_the_plate_rests_on_its_spring_at_the_documented_deflection(stiffness):
    cfg = compliant(mount_stiffness=stiffness, mount_damping=40.0)
    world = World(cfg, np.random.default_rng(0))
    mount = MountParameters.from_config(cfg.robot)
    spring = world.model.qpos_spring[world.model.joint(MOUNT_JOINT).qposadr[0]]
    # the spring's free length lies m g / k above the rest point: compressed by that at rest
    assert spring == pytest.approx(mount.static_deflection(cfg.world.gravity))
    held(world, 1.0)
    deflection, rate = world.truth_mount_deflection()
    assert abs(deflection) < 2e-4 and abs(rate) < 1e-3  # normal-up, empty: at the rest point
    # a ball laid on the plate pushes it in by its weight over k
    p, R = world.truth_plate_pose()
    q, _ = world.truth_joints()
    world.reset(q=q, ball_position=p + (cfg.ball.radius + 1e-4) * R[:, 2])
    held(world, 1.5)
    expected = -cfg.ball.mass * cfg.world.gravity / stiffness
    assert world.truth_mount_deflection()[0] == pytest.approx(expected, abs=3e-4)


def test_the_controller_side_knows_the_moving_mass_and_not_the_joint():
    cfg = compliant()
    world = World(cfg, np.random.default_rng(0))
    rigid = load_robot("rx90b")
    robot = world.robot
    assert robot.end_effector == "compliant"
    assert robot.plate_mass == pytest.approx(cfg.robot.mount_moving_mass)
    assert robot.plate_inertia == pytest.approx(rigid.plate_inertia * robot.plate_mass / 1.2)
    # the plate sits the guide further out: kinematics and the plant agree at the rest point
    extension = MountParameters.from_config(cfg.robot).extension
    assert robot.geometry.d6 == pytest.approx(rigid.geometry.d6 + extension)
    held(world, 0.5)
    q, _ = world.truth_joints()
    np.testing.assert_allclose(robot.fk(q)[0], world.truth_plate_pose()[0], atol=2e-4)
    dynamics = DynamicsModel(robot)
    assert dynamics.model.nv == 6  # no mount joint in the controller's model
    plate = dynamics.model.site("ft_sensor").bodyid[0]
    assert dynamics.model.body_mass[plate] == pytest.approx(cfg.robot.mount_moving_mass)
    # the gravity load the controller compensates differs by the lighter plate's weight
    lighter = DynamicsModel(rigid).gravity(rigid.home) - dynamics.gravity(rigid.home)
    assert np.abs(lighter).max() > 0.5


def test_bad_mount_settings_are_refused_with_the_field_named():
    for field, value in (("end_effector", "springy"), ("mount_stiffness", 0.0),
                         ("mount_travel", 0.5), ("mount_moving_mass", -1.0)):  # fmt: skip
        with pytest.raises(ConfigError, match=f"robot.{field}"):
            config_from_dict({"robot": {field: value}})


def test_the_rigid_plate_is_unchanged_by_the_option(lut_table):
    """On the rigid plate the compliant mount's settings change nothing: the model (no slide
    joint, the same bodies and masses) and a whole episode (the default toss, projected perception,
    seed 3), bit for bit, against the same run with every mount setting changed. (It compared
    with stored numbers once; those hang on the last bits of the machine's arithmetic.)"""
    rigid = ScenarioConfig()
    changed = replace(
        rigid,
        robot=replace(
            rigid.robot, mount_stiffness=2500.0, mount_damping=10.0, mount_travel=0.03,
            mount_moving_mass=0.3, mount_tilt_stiffness=50.0, mount_tilt_damping=1.0,
        ),
        catching=replace(rigid.catching, mount_wrench_filter_hz=3.0),
    )  # fmt: skip
    a, b = World(rigid, np.random.default_rng(0)), World(changed, np.random.default_rng(0))
    with pytest.raises(KeyError):
        a.model.joint(MOUNT_JOINT)
    assert a.model.nq == b.model.nq == 6 + 7  # the arm and the ball's free joint
    for name in ("body_mass", "body_inertia", "geom_size", "jnt_range", "dof_damping"):
        np.testing.assert_array_equal(getattr(a.model, name), getattr(b.model, name))
    short = dict(duration=1.5, max_duration=1.5)
    episodes = [
        run_episode(replace(c, catching=replace(c.catching, **short)),
                    DEFAULT_THROWS["toss"], seed=3, perception="projected", table=lut_table)
        for c in (rigid, changed)
    ]  # fmt: skip
    assert episodes[0].result.t_c is not None
    np.testing.assert_array_equal(episodes[0].log, episodes[1].log)
