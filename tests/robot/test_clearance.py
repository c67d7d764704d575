"""The arm's volume (`ballcatch.robot.clearance`) against MuJoCo's own geom distances, and the
planner's check that a ball on the plate keeps clear of the arm."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ballcatch.robot import load_robot


@pytest.mark.parametrize("name", ["rx90b", "tx90"])
def test_the_clearance_is_mujocos_distance_from_a_ball_to_the_arm(name):
    robot = load_robot(name)
    volume = robot.volume
    spec = mujoco.MjSpec.from_file(str(robot.robot_xml))
    probe = spec.worldbody.add_body(name="probe", mocap=True)
    probe.add_geom(name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.119, 0, 0],
                   contype=0, conaffinity=0)  # fmt: skip
    model = spec.compile()
    data = mujoco.MjData(model)
    probe_geom = model.geom("probe").id
    arm = [model.geom(volume.model.geom(g).name).id if volume.model.geom(g).name else g
           for g in volume.geoms]  # fmt: skip
    rng = np.random.default_rng(4)
    fromto = np.zeros(6)
    for _ in range(60):
        q = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1])
        p, R = robot.fk(q)
        centre = p + R @ rng.uniform([-0.2, -0.2, 0.05], [0.2, 0.2, 0.3])
        data.qpos[:6] = q
        data.mocap_pos[0] = centre
        mujoco.mj_forward(model, data)
        expected = min(mujoco.mj_geomDistance(model, data, probe_geom, g, 1.0, fromto)
                       for g in arm)  # fmt: skip
        got = volume.clearance(q, centre)[0] - 0.119
        if expected < 1.0:  # mj_geomDistance caps at distmax
            assert got == pytest.approx(expected, abs=2e-4)


def test_what_moves_with_the_plate_is_not_part_of_the_arm():
    volume = load_robot("rx90b").volume
    bodies = {volume.model.body(volume.model.geom_bodyid[g]).name for g in volume.geoms}
    assert "plate" not in bodies and "link6" not in bodies  # the flange under the plate
    assert {"link3", "link4", "link5"} <= bodies


def test_a_plan_never_puts_the_ball_against_the_arm(load_lut):
    """The TX90 folds its wrist back on this throw (envelope seed 15, 2.5-3 m/s, the first):
    before the check the moving first contact pressed the ball against the forearm (MuJoCo
    contact with link3 at the rebound) and it bounced off; now every plan keeps the ball at
    the plate centre at least ``arm_clearance`` from the arm at its contacts. Over the 24
    throws of envelope seed 15 (3 per bin): 18-19 planned and 36-38 contacts checked, as the
    throws are or moved by 1e-9 m."""
    from ballcatch.config import scenario_for
    from ballcatch.evaluation.envelope import envelope_throws
    from ballcatch.evaluation.oracle import start_time, true_flight
    from ballcatch.planning.plan import RobotState
    from ballcatch.planning.planner import CatchPlanner
    from ballcatch.robot import DynamicsModel

    cfg = scenario_for("tx90")
    robot = load_robot("tx90")
    table = load_lut(robot, cfg)
    planner = CatchPlanner.from_config(cfg, robot, table, DynamicsModel(robot))
    checked = 0
    for _, _, throw in envelope_throws(3, 15):
        flight = true_flight(cfg, throw)
        plan = planner.plan(flight, RobotState(start_time(cfg, flight), robot.ready, np.zeros(6)))
        if plan is None or not hasattr(plan, "contacts"):
            continue
        for contact in plan.contacts:
            q = plan.joints.evaluate(contact.t + 1e-9)[0]
            p, R = robot.fk(q)
            gap = robot.volume.clearance(q, p + 0.119 * R[:, 2])[0] - 0.119
            assert gap >= cfg.planning.arm_clearance - 1e-6
            checked += 1
    assert checked >= 20
