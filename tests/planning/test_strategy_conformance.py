"""The contract every registered catch strategy must keep (`ballcatch.planning.strategy`).

A new strategy is a new module in ``ballcatch.planning.strategies``, registered by name; this
test then runs it on a set of balls from rest and from a moving robot and checks every plan it
returns: contacts in time order ending with a catch, the joint trajectory starting where the
robot is and passing the full feasibility check, the plate where each contact says it is at
its time (pose, normal, velocity), the catch matched to the ball (eq. 6), rebounds that approach
and leave the plate, the plate at rest at the end; and that its rejections are values.
"""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.config import scenario_for
from ballcatch.estimation.prediction import DragPrediction, ParabolicPrediction
from ballcatch.planning import strategies as _registered  # noqa: F401  (every built-in strategy)
from ballcatch.planning.plan import CatchPlan, ContactKind, Phase, Rejection, RobotState
from ballcatch.planning.strategy import (
    STRATEGIES,
    Candidate,
    Candidates,
    CatchStrategy,
    PlanningContext,
    Problem,
)
from ballcatch.robot import DynamicsModel

G = np.array([0.0, 0.0, -9.81])


def balls():
    """(name, prediction): a slow lob, a steep toss, a thrown ball, one out of reach."""
    return [
        ("lob 2 m/s", ParabolicPrediction(0.0, [0.55, 0.5, 1.0], [0.0, -0.8, 1.8], G)),
        ("toss 4 m/s", ParabolicPrediction(0.0, [0.5, 1.614, 1.102], [0.0, -2.571, 2.331], G)),
        ("throw 5 m/s", DragPrediction(0.1, [0.5, 2.1, 1.67], [0.0, -3.5, 1.74], G, 0.0215)),
        ("out of reach", ParabolicPrediction(0.0, [3.0, 3.0, 1.5], [0.0, -1.0, 1.0], G)),
    ]


@pytest.fixture(scope="module")
def context(robot, lut_table):
    return PlanningContext.from_config(
        scenario_for(robot.name), robot, lut_table, DynamicsModel(robot)
    )


def _contract(context, problem: Problem, plan: CatchPlan, name: str) -> None:
    robot, ball = context.robot, context.ball
    state = problem.state
    assert plan.strategy == name and plan.catches and plan.t_plan == state.t
    kinds = [c.kind for c in plan.contacts]
    assert kinds[-1] is ContactKind.CATCH and set(kinds[:-1]) <= {ContactKind.REBOUND}
    times = [c.t for c in plan.contacts]
    assert times == sorted(times) and times[0] > state.t
    joints = plan.joints
    q0, qd0, _ = joints.evaluate(state.t + 1e-9)
    np.testing.assert_allclose(q0, state.q, atol=1e-6)
    np.testing.assert_allclose(qd0, state.qd, atol=1e-4)
    phases = [(state.t, Phase.APPROACH)]
    assert context.feasibility.check(joints, name, phases) is None
    for contact in plan.contacts:
        q, qd, _ = joints.evaluate(contact.t)
        p, R = robot.fk(q)
        np.testing.assert_allclose(p, contact.p_plate, atol=1e-6)
        np.testing.assert_allclose(R[:, 2], contact.normal, atol=1e-6)
        np.testing.assert_allclose((robot.jacobian(q) @ qd)[:3], contact.v_plate, atol=1e-4)
        approach = (contact.v_ball - contact.v_plate) @ contact.normal
        if contact.kind is ContactKind.CATCH:  # eq. (6): with the ball, its centre r_b above
            np.testing.assert_allclose(contact.v_plate, contact.v_ball, atol=1e-9)
            assert abs(approach) < 1e-9
        else:  # a rebound: the ball comes at the plate and leaves it
            assert approach < -0.1
            assert contact.t_out >= contact.t and contact.v_out is not None
            assert (contact.v_out - contact.v_plate) @ contact.normal > 0.1
            assert contact.p_out is not None
    if problem.prediction is not None and plan.first.kind is ContactKind.CATCH:
        p_ball = problem.prediction.position(plan.t_c)
        np.testing.assert_allclose(plan.catch.p_plate + ball.radius * plan.catch.normal, p_ball,
                                   atol=1e-6)  # fmt: skip
    _, qd_end, _ = joints.evaluate(joints.t_end)
    np.testing.assert_allclose(qd_end, 0.0, atol=1e-6)  # at rest with the ball
    assert plan.t_rest is not None and plan.t_c < plan.t_rest <= joints.t_end + 1e-9
    assert 0.0 <= plan.margin <= 1.0


@pytest.mark.parametrize("name", sorted(STRATEGIES))
def test_every_strategy_keeps_the_contract(robot, context, name):
    strategy = STRATEGIES[name]()
    assert isinstance(strategy, CatchStrategy) and strategy.name == name
    planned = 0
    for label, prediction in balls():
        for moving in (False, True):
            state = RobotState(0.1, robot.ready, np.zeros(6))
            if moving:  # half way along a plan of its own, or skip
                if not planned:
                    continue
                first = _first_plan(strategy, context, prediction, state)
                if first is None:
                    continue
                t = state.t + 0.5 * (first.first.t - state.t)
                state = RobotState(t, *first.joints.evaluate(t))
            problem = Problem(prediction, state, context)
            found = strategy.candidates(problem)
            assert isinstance(found, Candidates)
            assert all(isinstance(r, Rejection) and r.strategy == name for r in found.rejections)
            for candidate in found.items:
                assert isinstance(candidate, Candidate) and candidate.t > state.t
            for candidate in list(found.items)[:3]:
                result = strategy.build(problem, candidate)
                if isinstance(result, Rejection):
                    assert result.strategy == name and result.label.startswith(name)
                    continue
                _contract(context, problem, result, name)
                planned += 1
                break
            if label == "out of reach":
                assert not found.items and found.rejections
    assert planned, f"strategy {name!r} planned none of the test balls: the test saw nothing"


def _first_plan(strategy, context, prediction, state) -> CatchPlan | None:
    problem = Problem(prediction, state, context)
    for candidate in list(strategy.candidates(problem).items)[:3]:
        result = strategy.build(problem, candidate)
        if isinstance(result, CatchPlan):
            return result
    return None
