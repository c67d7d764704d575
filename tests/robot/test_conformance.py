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
        exact = isinstance(robot.kinematics, AnalyticKinematics)
        assert ok.all() if exact else ok.mean() > 0.95  # DLS from the pose's own q: nearly all
        np.testing.assert_allclose(one[ok], Q[ok], atol=1e-6)
        # a short straight path from a configuration stays on it and reaches every pose
        path_P = P[0] + np.linspace(0.0, 0.02, 10)[:, None] * np.array([1.0, 0.0, 0.0])
        path, reachable = robot.follow_path(Q[0], path_P, np.broadcast_to(R[0], (10, 3, 3)))
        assert reachable.all()
        np.testing.assert_allclose(path[0], Q[0], atol=1e-6)
        np.testing.assert_allclose(robot.fk(path)[0], path_P, atol=1e-9)
        assert np.abs(np.diff(path, axis=0)).max() < 0.5  # on one branch: no jump to another
        assert len(set(robot.branch_of(path).tolist())) == 1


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
    assert robot.plate_radius > 0 and robot.plate_mass > 0


def _tables(text: str) -> list[tuple[str, list[str], list[list[str]]]]:
    """The README's markdown tables: (the heading above, header cells, rows of cells)."""
    tables, heading, lines = [], "", text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("#"):
            heading = lines[i]
        if lines[i].startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("| ---"):
            cells = lambda line: [c.strip() for c in line.strip().strip("|").split("|")]  # noqa: E731
            header, rows, i = cells(lines[i]), [], i + 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(cells(lines[i]))
                i += 1
            tables.append((heading, header, rows))
            continue
        i += 1
    return tables


def _floats(cell: str) -> list[float]:
    cell = cell.replace("\u2212", "-")  # the minus sign
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", cell)]


def _range(cell: str) -> tuple[float, float]:
    """``±160`` or ``−105 / +120`` (deg) as (low, high)."""
    values = _floats(cell)
    return (-values[0], values[0]) if cell.lstrip().startswith("±") else (values[0], values[1])


def _table(tables, *words: str):
    found = [t for t in tables if all(w in " ".join(t[1]) for w in words)]
    assert found, f"no table with columns {words}"
    heading, header, rows = found[0]
    return heading, header, {r[0].split()[0]: r for r in rows}


def test_the_readme_gives_every_number_of_the_model_and_its_sources(name):
    """Row by row: each joint's range, speed, torque, armature, damping and friction and each
    body's mass, centre of mass and inertia are in the README's tables as in the model file,
    under headings that say nominal or estimate; the link lengths are in its text."""
    robot = load_robot(name)
    readme = (MODELS_DIR / name / "README.md").read_text()
    assert "Where every number comes from" in readme
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    tables = _tables(readme)
    heading, header, rows = _table(tables, "range (deg)", "speed limit (deg/s)")
    assert "nominal" in heading.lower()
    deg, speed = header.index("range (deg)"), header.index("speed limit (deg/s)")
    for j in range(6):
        row = rows[str(j + 1)]
        np.testing.assert_allclose(_range(row[deg]), np.degrees(robot.joint_limits[j]),
                                   atol=0.01, err_msg=f"joint {j + 1} range")  # fmt: skip
        np.testing.assert_allclose(_floats(row[speed])[0], np.degrees(robot.velocity_limits[j]),
                                   atol=0.01, err_msg=f"joint {j + 1} speed")  # fmt: skip
    heading, header, rows = _table(tables, "torque limit", "armature", "damping", "friction")
    assert "estimate" in heading.lower()
    for j, joint in enumerate(JOINT_NAMES):
        row, dof = rows[str(j + 1)], model.joint(joint).dofadr[0]
        expected = (robot.torque_limits[j], model.dof_armature[dof], model.dof_damping[dof],
                    model.dof_frictionloss[dof])  # fmt: skip
        got = [_floats(row[k])[0] for k in range(1, 5)]
        np.testing.assert_allclose(got, expected, rtol=1e-9, err_msg=f"joint {j + 1} drive")
    heading, header, rows = _table(tables, "body", "mass (kg)", "com", "inertia")
    assert "estimate" in heading.lower()
    for body in range(1, model.nbody):
        if model.body_mass[body] == 0.0:
            continue
        row = rows.get(model.body(body).name)
        assert row is not None, f"body {model.body(body).name} has no row"
        mass, com, inertia = (row[header.index(h)] for h in header if h.split()[0] in
                              ("mass", "com", "diag"))  # fmt: skip
        assert _floats(mass)[0] == pytest.approx(model.body_mass[body], rel=1e-9)
        np.testing.assert_allclose(_floats(com), model.body_ipos[body], atol=1e-9)
        values = _floats(inertia) * (3 if "(all)" in inertia else 1)
        np.testing.assert_allclose(sorted(values), sorted(model.body_inertia[body]), rtol=1e-3)
    if isinstance(robot.kinematics, AnalyticKinematics):
        g, numbers = robot.geometry, set(_floats(readme))
        for length in (g.d1, g.a2, g.d4, g.a1, g.lateral):
            assert any(abs(x - length) < 1e-9 for x in numbers), f"link length {length} m"


def test_the_look_up_table_builds(name, tmp_path):
    from ballcatch.planning.lut import GridSpec, load_or_build

    robot = load_robot(name)
    grid = GridSpec(x=(0.4, 0.6, 0.1), y=(0.0, 0.2, 0.1), z=(0.8, 1.0, 0.1), tilt_deg=(0, 45, 45))
    table = load_or_build(robot, grid, directory=tmp_path, progress=False)
    assert table.score.shape == (3, 3, 3, 2)
    assert (table.score > 0).mean() > 0.5 and np.all(table.score <= 2.0 + 1e-9)
    assert table.wd_max > 0


def test_the_numerical_solver_finds_every_analytic_branch_within_the_ranges(name):
    robot = load_robot(name)
    if not isinstance(robot.kinematics, AnalyticKinematics):
        pytest.skip(f"{name}: no analytic solver to compare with")
    numerical = load_robot(name, "numerical")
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
