"""The compliant end effector: the model option compiles with its joints, the plate rests on its
spring at the documented deflection, the controller's robot and dynamics know the moving mass,
and the rigid plate's results are what they were before the option existed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ballcatch.config import ConfigError, ScenarioConfig, config_from_dict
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
    return dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, **fields))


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
    """The default toss with ideal perception, seed 3, as main ran it before the compliant
    end effector existed (commit 051a68e): the same contact, the same final state."""
    episode = run_episode(ScenarioConfig(), DEFAULT_THROWS["toss"], seed=3, perception="ideal",
                          table=lut_table)  # fmt: skip
    assert episode.result["outcome"] == "caught"
    assert episode.result["t_c"] == pytest.approx(0.824, abs=1e-9)
    assert episode.log.shape == (3001, 42)
    final = episode.log[-1, :12]
    before = [3.0, 0.51264187809714923, 0.23288311383772248, 1.0337607814512306,
              -2.3368721264618308e-03, 2.7116655486942627e-04, 1.1216622798910019e-03,
              0.51284841262703063, 0.23341652058388662, 0.91476696469905328,
              3.3404514418740788e-04, -7.6141244842631664e-04]  # fmt: skip
    np.testing.assert_allclose(final, before, rtol=0, atol=1e-9)
