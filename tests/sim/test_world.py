"""World assembly: the ball, the cameras, the sensors, and the wall between plant and controller."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

import ballcatch
from ballcatch.config import BallConfig, RobotConfig, ScenarioConfig, replace
from ballcatch.control.joint_controller import JointController
from ballcatch.perception.camera import stereo_coverage, stereo_rig
from ballcatch.robot import DynamicsModel
from ballcatch.sim.render import render_camera
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import BALL_BODY, World, ball_inertia, build_world


def test_ball_is_a_free_basketball(cfg):
    world = World(cfg, np.random.default_rng(0))
    body = world.model.body(BALL_BODY)
    assert world.model.jnt_type[body.jntadr[0]] == mujoco.mjtJoint.mjJNT_FREE
    assert body.mass[0] == pytest.approx(0.62)
    np.testing.assert_allclose(body.inertia, 2 / 3 * 0.62 * 0.119**2)
    np.testing.assert_allclose(body.ipos, 0.0)
    assert world.model.geom("ball").size[0] == pytest.approx(0.119)
    assert ball_inertia(BallConfig(hollow=False)) == pytest.approx(2 / 5 * 0.62 * 0.119**2)


def test_robot_sits_at_the_origin(cfg):
    world = World(cfg, np.random.default_rng(0))
    np.testing.assert_allclose(world.data.body("base").xpos, 0.0)
    p, R = world.truth_plate_pose()
    p_fk, R_fk = world.robot.fk(world.robot.home)
    np.testing.assert_allclose(p, p_fk, atol=1e-12)
    np.testing.assert_allclose(R, R_fk, atol=1e-12)


def test_mujoco_cameras_match_the_rig(cfg):
    world = World(cfg, np.random.default_rng(0))
    for camera in stereo_rig(cfg.cameras):
        cam = world.data.camera(camera.name)
        np.testing.assert_allclose(cam.xpos, camera.p_world_cam, atol=1e-12)
        R_world_mjcam = cam.xmat.reshape(3, 3)
        np.testing.assert_allclose(
            R_world_mjcam @ np.diag([1, -1, -1]), camera.R_world_cam, atol=1e-9
        )
        assert world.model.camera(camera.name).fovy[0] == pytest.approx(camera.fovy_deg)
    c1, c2 = stereo_rig(cfg.cameras)
    assert np.linalg.norm(c2.p_world_cam - c1.p_world_cam) == pytest.approx(2.0)  # baseline
    # both optical axes pass through the fixation point, 3 m in front of the baseline
    for camera in (c1, c2):
        np.testing.assert_allclose(camera.project([cfg.cameras.fixation_point])[0], [639.5, 511.5])
    assert cfg.cameras.baseline_y - cfg.cameras.fixation_point[1] == pytest.approx(3.0)


def test_rendered_ball_appears_where_the_camera_model_projects_it(cfg):
    world = World(cfg, np.random.default_rng(0))
    p_ball = np.array([0.35, 1.2, 1.4])
    world.reset(ball_position=p_ball)
    for camera in world.cameras:
        image = render_camera(world, camera.name, cfg.cameras.width, cfg.cameras.height)
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        mask = cv2.inRange(hsv, (0, 150, 60), (15, 255, 255))  # orange, not the yellow arm
        moments = cv2.moments(mask, binaryImage=True)
        assert moments["m00"] > 1000, "ball not found in the rendered image"
        centroid = np.array([moments["m10"], moments["m01"]]) / moments["m00"]
        # the centroid of a sphere's image lies slightly outwards of the projected centre
        # (DESIGN.md pitfalls): a pixel or two here, not more
        np.testing.assert_allclose(centroid, camera.project(p_ball)[0], atol=2.0)


def test_both_cameras_see_the_catch_region_and_the_throw_corridor(cfg):
    rig = stereo_rig(cfg.cameras)
    zs = np.linspace(0.0, 3.0, 301)
    rows = stereo_coverage(rig, cfg.ball.radius, [0.2, 0.5, 0.8], np.arange(-0.5, 2.51, 0.25), zs)
    for x, y, z_min, z_max in rows:
        assert z_min is not None, (x, y)
        assert z_min <= 0.3 and z_max >= 1.9, (x, y, z_min, z_max)  # catch region and corridor


def test_sensors_carry_configured_noise_and_are_seeded():
    noisy = ScenarioConfig(robot=RobotConfig(encoder_position_noise=1e-3, ft_force_noise=0.5))
    a = World(noisy, np.random.default_rng(3)).sense()
    b = World(noisy, np.random.default_rng(3)).sense()
    exact = World(ScenarioConfig(), np.random.default_rng(3))
    clean = exact.sense()
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(clean.q, exact.truth_joints()[0])
    assert 0 < np.abs(a.q - clean.q).max() < 5e-3
    np.testing.assert_array_equal(a.qd, clean.qd)  # no velocity noise configured


def test_ft_sensor_reads_the_plate_weight_at_rest(cfg):
    world = World(cfg, np.random.default_rng(0))
    controller = JointController(
        world.robot, DynamicsModel.from_config(world.robot, cfg), cfg.controller
    )
    ControlLoop(world, controller).run(0.5)  # hold the home pose until the arm is at rest
    sensors = world.sense()
    assert np.abs(sensors.qd).max() < 1e-3
    weight = world.model.body("plate").mass[0] * cfg.world.gravity
    # level plate at rest: the sensor carries the plate's weight along its (vertical) z axis
    np.testing.assert_allclose(sensors.force, [0.0, 0.0, weight], atol=0.01 * weight)
    # the plate's centre of mass is on the sensor axis: no torque about the sensor origin
    np.testing.assert_allclose(sensors.torque, 0.0, atol=0.01 * weight * 0.17)


def test_drag_can_be_switched_off(cfg):
    off = replace(cfg, world=replace(cfg.world, drag=False))
    world = World(off, np.random.default_rng(0))
    world.reset(ball_position=[2.5, 3.0, 1.5], ball_velocity=[0.0, -6.0, 3.0])
    world.step(np.zeros(6))
    np.testing.assert_array_equal(world.data.xfrc_applied, 0.0)


CONTROLLER_SIDE = (
    "control", "robot", "planning", "estimation", "perception", "sensors.py", "kernels.py",
    "impact.py",
)  # fmt: skip


def _controller_side_modules() -> list[tuple[str, Path]]:
    root = Path(ballcatch.__file__).parent
    modules = []
    for part in CONTROLLER_SIDE:
        paths = [root / part] if part.endswith(".py") else sorted((root / part).rglob("*.py"))
        for path in paths:
            relative = path.relative_to(root.parent).with_suffix("")
            name = ".".join(relative.parts).removesuffix(".__init__")
            modules.append((name, path))
    return modules


def test_the_wall_controller_side_code_never_imports_the_simulator():
    """Controller-side packages see the plant only through `RobotSensors` and camera frames:
    no import of ``ballcatch.sim`` in any form (absolute, relative, ``from ballcatch import``)."""
    offenders = []
    for module, path in _controller_side_modules():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: resolve against the module's package
                    parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*parent, base] if base else parent)
                targets = [base] + [f"{base}.{alias.name}" for alias in node.names]
            offenders += [f"{path.name}: {t}" for t in targets if t.startswith("ballcatch.sim")]
    assert offenders == []


def test_the_wall_holds_at_run_time():
    """Importing every controller-side module in a fresh interpreter loads no simulator code."""
    import subprocess
    import sys

    names = [name for name, _ in _controller_side_modules()]
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}: importlib.import_module(name)\n"
        "loaded = sorted(m for m in sys.modules if m.startswith('ballcatch.sim'))\n"
        "print(loaded); sys.exit(1 if loaded else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_world_is_compiled_once_and_each_episode_gets_its_own_copy(cfg):
    first = World(cfg, np.random.default_rng(0))
    first.model.actuator_ctrlrange[0] *= 0.5  # what a torque fault does to its episode's model
    second = World(cfg, np.random.default_rng(0))
    assert second.model is not first.model
    np.testing.assert_array_equal(
        second.model.actuator_ctrlrange[0], 2.0 * first.model.actuator_ctrlrange[0]
    )
    fresh = build_world(cfg, second.robot, second.cameras)
    for field in ("geom_size", "geom_solref", "body_mass", "cam_pos", "actuator_ctrlrange"):
        np.testing.assert_array_equal(getattr(second.model, field), getattr(fresh, field))


def test_another_scenario_compiles_its_own_world(cfg):
    bigger = replace(cfg, ball=replace(cfg.ball, radius=0.12))
    world, other = World(cfg, np.random.default_rng(0)), World(bigger, np.random.default_rng(0))
    assert world.model.geom("ball").size[0] == pytest.approx(0.119)
    assert other.model.geom("ball").size[0] == pytest.approx(0.12)
    rig = world.cameras
    shifted = rig.camera1.p_world_cam + np.array([0.01, 0.0, 0.0])
    nudged = dataclasses.replace(rig.camera1, p_world_cam=shifted)
    moved = World(cfg, np.random.default_rng(0), rig=dataclasses.replace(rig, camera1=nudged))
    np.testing.assert_allclose(
        moved.model.cam_pos[0] - world.model.cam_pos[0], [0.01, 0.0, 0.0], atol=1e-12
    )


def test_step_sets_the_torques_on_the_joints_actuators(cfg):
    """World.step writes tau through its view of ctrl: the joints' actuators get it."""
    world = World(cfg, np.random.default_rng(0))
    tau = np.random.default_rng(3).normal(0.0, 10.0, world.robot.n_joints)
    world.step(tau)
    assert world.data.ctrl[world._actuators].tobytes() == tau.tobytes()
