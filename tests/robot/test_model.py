"""The RX90B model files, tested in the style of MuJoCo Menagerie's model tests."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ballcatch.robot import JOINT_NAMES, MODELS_DIR, load_robot


@pytest.mark.parametrize("xml", ["rx90b.xml", "scene.xml"])
def test_model_steps_under_random_torques_without_warnings(xml):
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "rx90b" / xml))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    for _ in range(2000):  # 2 s: the arm flails, hits its joint limits and (in the scene) the floor
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos))


def test_model_structure():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "rx90b" / "rx90b.xml"))
    assert model.njnt == 6 and model.nu == 6
    for name in JOINT_NAMES:
        joint = model.joint(name)
        assert joint.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.jnt_limited[joint.id]
        assert model.dof_damping[joint.dofadr[0]] > 0
        assert model.dof_frictionloss[joint.dofadr[0]] > 0
        assert model.dof_armature[joint.dofadr[0]] > 0
        actuator = model.actuator(name)
        assert actuator.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT
        assert actuator.gear[0] == 1.0 and model.actuator_ctrllimited[actuator.id]
    # the plate: a 0.17 m disc, behind a force and a torque sensor at the same site
    plate = model.geom("plate")
    assert plate.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert plate.size[0] == pytest.approx(0.17)
    for sensor in ("ft_force", "ft_torque"):
        assert model.sensor(sensor).objid[0] == model.site("ft_sensor").id
    assert model.site("ft_sensor").bodyid[0] == model.body("plate").id
    # robot geoms do not collide with each other
    collision = [
        g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]
    ]
    for a in collision:
        for b in collision:
            assert not (model.geom_contype[a] & model.geom_conaffinity[b])


def test_plate_centre_site_is_on_the_surface_with_z_along_the_normal(robot):
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    plate = model.geom("plate")
    top = data.geom("plate").xpos + data.geom("plate").xmat.reshape(3, 3)[:, 2] * plate.size[1]
    np.testing.assert_allclose(data.site("plate_centre").xpos, top, atol=1e-12)
    np.testing.assert_allclose(
        data.site("plate_centre").xmat.reshape(3, 3)[:, 2],
        data.geom("plate").xmat.reshape(3, 3)[:, 2],
        atol=1e-12,
    )


def test_load_robot_limits(robot):
    np.testing.assert_allclose(
        np.degrees(robot.joint_limits),
        [[-160, 160], [-137.5, 137.5], [-142.5, 142.5], [-270, 270], [-105, 120], [-270, 270]],
        atol=1e-4,
    )
    np.testing.assert_allclose(
        np.degrees(robot.velocity_limits), [356, 356, 296, 409, 480, 1125], atol=1e-4
    )
    assert robot.torque_limits.shape == (6,) and np.all(robot.torque_limits > 0)
    assert robot.within_joint_limits(robot.home)
    assert robot.geometry.d1 == pytest.approx(0.42)
    assert robot.geometry.a2 == pytest.approx(0.45)
    assert robot.geometry.d4 == pytest.approx(0.45)
    # reach of the plate centre from the shoulder: arm + forearm + flange (0.985 m) + sensor/plate
    assert robot.geometry.reach == pytest.approx(0.45 + 0.45 + 0.085 + 0.04)


def test_unknown_robot_names_the_known_ones():
    with pytest.raises(FileNotFoundError, match="rx90b"):
        load_robot("puma560")


def test_a_robot_is_loaded_once_per_process_and_no_episode_changes_it():
    from ballcatch.config import ScenarioConfig
    from ballcatch.robot.model import _read_robot
    from ballcatch.sim.episode import run_episode
    from ballcatch.sim.throws import DEFAULT_THROWS

    robot = load_robot("rx90b")
    assert load_robot("rx90b") is robot
    assert load_robot("rx90b", "numerical") is not robot
    run_episode(ScenarioConfig(), DEFAULT_THROWS["toss"], seed=0, perception="projected")
    fresh = _read_robot("rx90b", "auto", robot.robot_xml)
    for name, value in vars(fresh).items():
        if isinstance(value, np.ndarray):
            assert getattr(robot, name).tobytes() == value.tobytes(), name
