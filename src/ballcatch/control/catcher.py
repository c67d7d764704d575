"""The controller side of a catch: measurements and sensor readings in, joint torques out.

`Catcher` puts estimation, planning, motion control and balancing together (paper III-B,
III-C). It is one side of the wall: it gets ball measurements from perception
(`BallMeasurement`, when they arrive) and the robot's own `RobotSensors`, and nothing of the
plant. Its decisions, in simulated time:

* every measurement goes to the `ThrowEstimator` (trigger at t_a, prediction at t_b);
* at t_b the `CatchPlanner` plans from the reference state ``planning_delay`` ahead, so that
  the result does not depend on how fast the machine plans; ``none`` holds the robot where it
  is (and the catcher never moves it again for this throw);
* beyond the paper, every ``replan_period`` the plan is recomputed from the newest prediction
  (the drag EKF keeps improving after t_b) until ``replan_cutoff`` before the next contact; a
  refined plan starts from the old plan's state, so the reference stays continuous;
* in an indirect catch, after the first contact t_r the estimator restarts on fresh
  measurements (`ThrowEstimator.notify_impact`) and, ``rebound_settle`` later, the second
  contact is planned again from that prediction rather than from A1/A2 (the paper's
  limiting factor for indirect catches);
* from the (second) contact t_c on, the balancing controller estimates the ball's position on
  the plate from the F/T sensor and tilts the plate about its centre (`balancing`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.control.balancing import (
    BalancingController,
    BalancingGains,
    ball_on_plate,
    tilt_to_joints,
)
from ballcatch.control.joint_controller import ControlOutput, JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.estimation.pipeline import ThrowEstimator
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.planning.catch import CatchPlan, CatchPlanner, RobotState
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array
from ballcatch.sensors import RobotSensors


@dataclass
class CatcherRecord:
    """What the catcher decided, for the episode's result (its own view, no ground truth).

    Attributes:
        plans: every plan adopted, in order (the first at t_b, then the refinements).
        plan_latencies_ms: wall-clock time of every planning call, ms (machine-dependent).
        declined: the planner found no catch at t_b.
        impact_notified: when the estimator was told of the first contact, s.
        balancing_from: when the balancing controller first had an F/T estimate, s.
        prediction_at_tb: the prediction the first plan was made from (a `BallPrediction`).
        balance_log: (t, x, y, tilt_x, tilt_y) rows while balancing.
    """

    plans: list[CatchPlan] = field(default_factory=list)
    plan_latencies_ms: list[float] = field(default_factory=list)
    declined: bool = False
    impact_notified: float | None = None
    balancing_from: float | None = None
    prediction_at_tb: object | None = None
    balance_log: list[tuple[float, float, float, float, float]] = field(default_factory=list)

    @property
    def plan(self) -> CatchPlan | None:
        return self.plans[-1] if self.plans else None


class Catcher:
    """Estimation, planning, motion control and balancing for one throw.

    Args:
        cfg: the scenario (estimation, catching, ball sections).
        robot: kinematics and limits.
        planner: the catch planner.
        controller: the joint controller (its model, gains and limits).
        q_start: where the robot waits (held until a plan).
    """

    def __init__(
        self,
        cfg: ScenarioConfig,
        robot: Robot,
        planner: CatchPlanner,
        controller: JointController,
        q_start: Array,
    ) -> None:
        self.cfg, self.robot = cfg, robot
        self.planner, self.controller = planner, controller
        self.estimator = ThrowEstimator(cfg)
        c = cfg.catching
        rolling = 1.0 / (1.0 + (2.0 / 3.0 if cfg.ball.hollow else 0.4))
        self.balancer = BalancingController(
            BalancingGains(c.balance_kp, c.balance_kd, c.max_tilt, rolling),
            c.ft_filter_hz,
            c.contact_force,
            c.ft_velocity_filter_hz,
        )
        self.gravity = np.array([0.0, 0.0, -cfg.world.gravity])
        self.record = CatcherRecord()
        self._references: list[tuple[float, object]] = [(-np.inf, JointTrajectory.hold(q_start))]
        self._last_plan_t = -np.inf
        self._dt = 1.0 / cfg.controller.rate_hz
        self._tilt = np.zeros(3)
        self._tilt_rate = np.zeros(3)
        self.tilt_bandwidth = 2.0 * np.pi * c.tilt_filter_hz  # rad/s
        self._dq_prev = np.zeros(6)
        self._twist = np.zeros(6)
        self._accel = np.zeros(6)
        self._twist_valid = False

    # ---- inputs --------------------------------------------------------------------------
    def on_measurement(self, measurement: BallMeasurement) -> None:
        """A ball measurement has arrived (call in arrival order)."""
        self.estimator.update(measurement)

    def control(self, sensors: RobotSensors) -> ControlOutput:
        """One control period: decide, then the torques for the (balanced) reference."""
        t = sensors.t
        self._decide(t)
        q_d, qd_d, qdd_d = self.reference(t)
        plan = self.record.plan
        if plan is not None and plan.t_c is not None and t >= plan.t_c:
            q_d, qd_d = self._balance(t, sensors, q_d, qd_d, qdd_d)
        return self.controller.torque(sensors, q_d, qd_d, qdd_d)

    def reference(self, t: float) -> tuple[Array, Array, Array]:
        """The planned (q, qd, qdd) at t (s), without the balancing offsets."""
        for t_from, trajectory in reversed(self._references):
            if t >= t_from:
                return trajectory.evaluate(t)
        raise AssertionError("no reference")  # the hold covers all times

    # ---- decisions -------------------------------------------------------------------------
    def _decide(self, t: float) -> None:
        c = self.cfg.catching
        record = self.record
        if record.declined:
            return
        t_start = t + c.planning_delay
        plan = record.plan
        if plan is None:
            prediction = self.estimator.prediction_at_tb()
            if prediction is None:
                return
            record.prediction_at_tb = prediction
            new = self._plan(lambda state: self.planner.plan(prediction, state), t_start)
            if new is None or new.strategy == "none":
                record.declined = True
                if new is not None:
                    record.plans.append(new)
            return
        if t - self._last_plan_t < c.replan_period:
            return
        if plan.strategy == "indirect" and t >= plan.t_r + c.impact_settle:
            if record.impact_notified is None:
                self.estimator.notify_impact(plan.t_r, settle=c.impact_settle)
                record.impact_notified = t
            if t < plan.t_r + c.rebound_settle or plan.t_c - t_start < c.replan_cutoff:
                return
            prediction = self.estimator.latest()
            if prediction is not None:
                self._plan(
                    lambda state: self.planner.refine_second_contact(prediction, state, plan),
                    t_start,
                )
            return
        next_contact = plan.t_r if plan.strategy == "indirect" else plan.t_c
        if next_contact - t_start < c.replan_cutoff:
            return
        prediction = self.estimator.latest()
        if prediction is not None:
            self._plan(lambda state: self.planner.plan(prediction, state), t_start)

    def _plan(self, make, t_start: float) -> CatchPlan | None:
        """Call a planning function on the reference state at t_start; adopt a feasible
        result (its trajectory from t_start on)."""
        q, qd, qdd = self.reference(t_start)
        began = time.perf_counter()
        new = make(RobotState(t_start, q, qd, qdd))
        self.record.plan_latencies_ms.append((time.perf_counter() - began) * 1e3)
        self._last_plan_t = t_start - self.cfg.catching.planning_delay
        if new is not None and new.strategy != "none":
            self.record.plans.append(new)
            self._references.append((t_start, new.joints))
        return new

    # ---- balancing ---------------------------------------------------------------------------
    def _balance(
        self, t: float, sensors: RobotSensors, q_d: Array, qd_d: Array, qdd_d: Array
    ) -> tuple[Array, Array]:
        """The reference with the balancing tilt added (module docstring of `balancing`).

        The F/T estimate uses the plate's linear and angular acceleration of the commanded
        reference (plan plus tilt, differenced over the last control period). The tilt follows
        the balancing law's wish through a critically damped second-order filter
        (``tilt_filter_hz``), so that the plate's angular acceleration stays bounded: its
        inertia would otherwise read as a ball off centre."""
        dt = self._dt
        _, R_plate = self.robot.fk(sensors.q)
        g_plate = R_plate.T @ self.gravity
        a_plate = R_plate.T @ self._accel[:3]
        alpha_plate = R_plate.T @ self._accel[3:]
        omega_plate = R_plate.T @ self._twist[3:]
        estimate = ball_on_plate(
            self.robot, sensors.force, sensors.torque, g_plate, a_plate, omega_plate, alpha_plate
        )
        if self.balancer.observe(t, estimate) and self.record.balancing_from is None:
            self.record.balancing_from = t
        # the tilt is relative to the planned orientation: the law compensates the plan's own
        # specific force along the plate (from the plan's rotation, not the tilted one)
        _, R_ref = self.robot.fk(q_d)
        wanted = self.balancer.tilt(R_ref.T @ (self.gravity - self._accel[:3]))
        w = self.tilt_bandwidth
        tilt_acc = w * w * (wanted - self._tilt) - 2.0 * w * self._tilt_rate
        self._tilt_rate = self._tilt_rate + dt * tilt_acc
        self._tilt = self._tilt + dt * self._tilt_rate
        try:
            dq = tilt_to_joints(self.robot, q_d, R_ref, self._tilt)
        except np.linalg.LinAlgError:
            dq = self._dq_prev
        limits = self.robot.joint_limits
        q_out = np.clip(q_d + dq, limits[:, 0], limits[:, 1])
        dq = q_out - q_d
        qd_out = qd_d + (dq - self._dq_prev) / dt
        self._dq_prev = dq
        twist = self.robot.jacobian(q_out) @ qd_out
        self._accel = (twist - self._twist) / dt if self._twist_valid else np.zeros(6)
        self._twist, self._twist_valid = twist, True
        if self.balancer.position is not None:
            p = self.balancer.position
            self.record.balance_log.append((t, p[0], p[1], self._tilt[0], self._tilt[1]))
        return q_out, qd_out
