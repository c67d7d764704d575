"""The model conformance test: every folder in ``robot/models/`` must pass it (the Menagerie
habit: adding a robot is adding a folder and passing this file).

Each model compiles and steps for 1 s under random torques with no MuJoCo warning; fk and
Jacobian of every solver that applies agree with MuJoCo's own to 1e-9; IK round-trips on
random poses; limits and keyframes are there and consistent; the README gives every number of
the model with a source; and the look-up table builds.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from ballcatch.robot import JOINT_NAMES, MODELS_DIR, TOOL_SITE, load_robot
from ballcatch.robot.model import known_robots
from ballcatch.robot.solver import AnalyticKinematics

ROBOTS = known_robots()


def test_every_model_folder_is_tested():
    folders = sorted(p.name for p in MODELS_DIR.iterdir() if p.is_dir() and p.name[0] != "_")
    assert folders == ROBOTS and {"rx90b", "tx90"} <= set(ROBOTS)


def solvers(name: str) -> list:
    """The robot with each solver that applies to it: the one `auto` picks, and numerical."""
    picked = load_robot(name)
    robots = [picked]
    if isinstance(picked.kinematics, AnalyticKinematics):
        robots.append(load_robot(name, "numerical"))
    return robots


@pytest.fixture(scope="module", params=ROBOTS)
def name(request):
    return request.param


@pytest.mark.parametrize("xml", ["robot", "scene"])
@pytest.mark.parametrize("key", ["home", "ready"])
def test_the_model_steps_1_s_under_random_torques_without_warnings(name, xml, key):
    path = MODELS_DIR / name / (f"{name}.xml" if xml == "robot" else "scene.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    steps = round(1.0 / model.opt.timestep)
    for i in range(steps):
        if i % 10 == 0:
            data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos)) and data.time == pytest.approx(1.0)


def _mujoco_pose_and_jacobian(model, data, q):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    site = data.site(TOOL_SITE)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, site.id)
    return site.xpos.copy(), site.xmat.reshape(3, 3).copy(), np.vstack([jp, jr])


def test_fk_and_jacobian_of_every_solver_agree_with_mujoco(name):
    rng = np.random.default_rng(1)
    for robot in solvers(name):
        model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
        data = mujoco.MjData(model)
        Q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (200, 6))
        P, R = robot.fk(Q)
        J = robot.jacobian(Q)
        for k, q in enumerate(Q):
            p_mj, R_mj, J_mj = _mujoco_pose_and_jacobian(model, data, q)
            np.testing.assert_allclose(P[k], p_mj, atol=1e-9, err_msg=robot.kinematics.name)
            np.testing.assert_allclose(R[k], R_mj, atol=1e-9, err_msg=robot.kinematics.name)
            np.testing.assert_allclose(J[k], J_mj, atol=1e-9, err_msg=robot.kinematics.name)


def test_ik_of_every_solver_round_trips_on_random_poses(name):
    rng = np.random.default_rng(2)
    for robot in solvers(name):
        low, high = robot.joint_limits.T
        Q = rng.uniform(low + 0.05, high - 0.05, (150, 6))
        P, R = robot.fk(Q)
        batch, valid = robot.ik_batch(P, R, reference=Q)
        assert valid.any(axis=1).all()
        for k in range(len(Q)):
            found = batch[k][valid[k]]
            P2, R2 = robot.fk(found)
            np.testing.assert_allclose(P2, np.broadcast_to(P[k], P2.shape), atol=1e-9)
            np.testing.assert_allclose(R2, np.broadcast_to(R[k], R2.shape), atol=1e-9)
            # the configuration that made the pose is among them (2 pi twins nearest it)
            assert np.abs(found - Q[k]).max(axis=1).min() < 1e-6, robot.kinematics.name
        # one branch, asked by label near the reference, gives the reference back
        one, ok = robot.ik_on_branch(P, R, robot.branch_of(Q), Q)
        assert ok.mean() > 0.95
        np.testing.assert_allclose(one[ok], Q[ok], atol=1e-6)
        # a short straight path from a configuration stays on it and reaches every pose
        path_P = P[0] + np.linspace(0.0, 0.02, 10)[:, None] * np.array([1.0, 0.0, 0.0])
        path, reachable = robot.follow_path(Q[0], path_P, np.broadcast_to(R[0], (10, 3, 3)))
        assert reachable.all()
        np.testing.assert_allclose(path[0], Q[0], atol=1e-6)
        np.testing.assert_allclose(robot.fk(path)[0], path_P, atol=1e-9)


def test_limits_and_keyframes_are_present_and_consistent(name):
    robot = load_robot(name)
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    assert model.njnt == 6 and model.nu == 6
    for joint in JOINT_NAMES:
        assert model.jnt_limited[model.joint(joint).id]
        assert model.actuator_ctrllimited[model.actuator(joint).id]
    low, high = robot.joint_limits.T
    assert np.all(low < 0) and np.all(high > 0)
    assert robot.velocity_limits.shape == (6,) and np.all(robot.velocity_limits > 0)
    assert np.all(robot.torque_limits > 0)
    assert model.key("home") is not None and model.key("ready") is not None
    for q in (robot.home, robot.ready):
        assert robot.within_joint_limits(q)
    # the ready pose waits with the plate up, above the floor, inside the reach
    p, R = robot.fk(robot.ready)
    assert p[2] > 0.3 and R[2, 2] > 0.5
    assert robot.plate_radius == pytest.approx(0.17) and robot.plate_mass > 0


def _numbers(text: str) -> set[float]:
    return {float(x) for x in re.findall(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)}


def test_the_readme_gives_every_number_of_the_model_and_its_sources(name):
    robot = load_robot(name)
    readme = (MODELS_DIR / name / "README.md").read_text()
    for word in ("nominal", "estimate", "Where every number comes from"):
        assert word.lower() in readme.lower(), word
    numbers = _numbers(readme)

    def listed(value: float, tolerance: float) -> bool:
        return any(abs(x - value) <= tolerance for x in numbers)

    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    missing = []
    for body in range(1, model.nbody):
        if model.body_mass[body] > 0 and not listed(model.body_mass[body], 1e-6):
            missing.append(f"mass of {model.body(body).name} {model.body_mass[body]:g} kg")
    for j in range(6):
        for value, what in (
            (np.degrees(robot.velocity_limits[j]), "deg/s"),
            (robot.torque_limits[j], "N m"),
            (np.degrees(robot.joint_limits[j, 1]), "deg"),
        ):
            if not listed(float(value), 0.51):
                missing.append(f"joint {j + 1}: {value:g} {what}")
    assert not missing, f"{name}/README.md does not list: {missing}"


def test_the_look_up_table_builds(name, tmp_path):
    from ballcatch.planning.lut import GridSpec, load_or_build

    robot = load_robot(name)
    grid = GridSpec(x=(0.4, 0.6, 0.1), y=(0.0, 0.2, 0.1), z=(0.8, 1.0, 0.1), tilt_deg=(0, 45, 45))
    table = load_or_build(robot, grid, directory=tmp_path, progress=False)
    assert table.score.shape == (3, 3, 3, 2)
    assert (table.score > 0).mean() > 0.5 and np.all(table.score <= 2.0 + 1e-9)
    assert table.wd_max > 0


def test_the_numerical_solver_finds_every_analytic_branch_within_the_ranges():
    robot = load_robot("rx90b")
    numerical = load_robot("rx90b", "numerical")
    rng = np.random.default_rng(3)
    Q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (300, 6))
    P, R = robot.fk(Q)
    analytic, valid_a = robot.ik_batch(P, R, reference=Q)
    found, valid_n = numerical.ik_batch(P, R, reference=Q)
    missing = 0
    for k in range(len(Q)):
        for q in analytic[k][valid_a[k]]:
            if not (np.abs(found[k][valid_n[k]] - q).max(axis=1) < 1e-6).any():
                missing += 1
    assert valid_a.sum() > 1000
    assert missing == 0, f"{missing} of {valid_a.sum()} analytic solutions not found"
