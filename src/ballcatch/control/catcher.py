"""The controller side of a catch: measurements and sensor readings in, joint torques out.

`Catcher` puts estimation, planning, motion control and balancing together (paper III-B,
III-C). It is one side of the wall: it gets ball measurements from perception
(`BallMeasurement`, when they arrive) and the robot's own `RobotSensors`, and nothing of the
plant. It feeds the `ThrowEstimator`, plans at t_b with the `CatchPlanner` (no plan is free:
``[planning] timing``), retries after a decline, refines the plan in flight and after each
rebound, balances the ball from the catching contact on (`plate_balancer`) and re-catches a
ball that bounced off; every torque it returns passes its `SafetySupervisor`, whose
protective stop takes over on a violation or a lost link. It walks the plan's contacts and
never asks which strategy made them. What it decides and when: docs/catching.md, "What the
catcher decides".
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import ControlOutput, JointController
from ballcatch.control.plate_balancer import BalanceSample, PlateBalancer
from ballcatch.control.safety import SafetySupervisor
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.estimation.pipeline import ThrowEstimator
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.planning.plan import CatchPlan, ContactKind, RobotState
from ballcatch.planning.planner import CatchPlanner
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array
from ballcatch.sensors import RobotSensors


@dataclass
class CatcherRecord:
    """What the catcher decided, for the episode's result (its own view, no ground truth).

    Attributes:
        plans: every plan adopted, in order (the first at t_b, then the refinements).
        plan_latencies_ms: wall-clock time of every planning call, ms (machine-dependent).
        late_plans: planning calls whose wall time exceeded the time they were given.
        decisions: every planning call: (t, kind, strategy, status) with kind ``plan``,
            ``refine`` or ``retry``, strategy ``none`` for no plan, and status ``adopted``,
            ``kept`` (no better plan: the one in force stays), ``declined`` (none in force) or
            ``late`` (``measured`` timing: it came after the state it was made for).
        declined: the planner found no catch (at t_b and on every retry).
        impact_notified: when the estimator was told of the first contact, s.
        balancing_from: when the balancing controller first had an F/T estimate, s.
        prediction_at_tb: the prediction the first plan was made from (a `BallPrediction`).
        plan_predictions: the prediction each plan of ``plans`` was made from, in its order.
        balance_log: every balancing period's `BalanceSample`.
        bounces: when the ball left the plate in each bounce the F/T sensor showed, s.
        recatches: re-catch plans adopted after a bounce.
        link_lost_at: when the controller was told the measurement link was lost
            (`Catcher.on_link_lost`), s; None if it never was.
    """

    plans: list[CatchPlan] = field(default_factory=list)
    plan_latencies_ms: list[float] = field(default_factory=list)
    late_plans: int = 0
    decisions: list[tuple[float, str, str, str]] = field(default_factory=list)
    first_decision: CatchPlan | None = None
    declined: bool = False
    impact_notified: float | None = None
    balancing_from: float | None = None
    prediction_at_tb: object | None = None
    plan_predictions: list = field(default_factory=list)
    balance_log: list[BalanceSample] = field(default_factory=list)
    bounces: list[float] = field(default_factory=list)
    recatches: int = 0
    link_lost_at: float | None = None

    @property
    def plan(self) -> CatchPlan | None:
        """The plan in force (the last adopted), or None."""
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
        # the planner's effective settings: a strategy set may fix some (its budget among them)
        self.settings = planner.context.settings
        self.estimator = ThrowEstimator(cfg)
        self.balancer = PlateBalancer(cfg, robot)
        self.record = CatcherRecord()
        self.record.balance_log = self.balancer.samples
        self.record.bounces = self.balancer.bounces
        self.safety = SafetySupervisor(cfg.safety, robot, controller)
        self._recatch: CatchPlan | None = None  # the plan a re-catch refines, after a bounce
        self._recatch_from = 0.0
        self._references: list[tuple[float, object]] = [(-np.inf, JointTrajectory.hold(q_start))]
        self._last_plan_t = -np.inf
        self._latency_estimate = self.settings.budget
        self._busy_until = -np.inf  # ``measured``: the planner computes until then
        self._notified: set[float] = set()
        self._link_lost = False
        # the plan in force last seen, its catching contact's time and its rebounds
        self._known_plan: tuple = (None, None, ())

    # ---- inputs --------------------------------------------------------------------------
    def on_measurement(self, measurement: BallMeasurement) -> None:
        """A ball measurement has arrived (call in arrival order)."""
        self.safety.on_measurement(measurement.t_arrival)
        self.estimator.update(measurement)
        self.balancer.on_measurement(measurement)

    def on_link_lost(self, t: float) -> None:
        """The measurement link reported ``connection_lost`` at t (s): recorded
        (``record.link_lost_at``, once) and no further planning. While the catch still needs the
        cameras (the ball in flight, bouncing, or not yet felt on the plate) the supervisor
        trips (``link_lost``) and its protective stop takes over from the next control period;
        once the ball lies on the plate after the catching contact, the balancing needs only
        the F/T sensor, so the loss is recorded without stopping the arm under the ball."""
        if self._link_lost:
            return
        self._link_lost = True
        self.record.link_lost_at = t
        self.safety.on_link_lost(t, needed=not self._ball_on_plate(t))

    def _ball_on_plate(self, t: float) -> bool:
        """After the plan's catching contact, the ball felt on the plate and not in the air
        (no bounce, no re-catch pending)."""
        plan = self.record.plan
        return (
            plan is not None
            and plan.t_c is not None
            and t >= plan.t_c
            and self.balancer.first_estimate is not None
            and not self.balancer.airborne
            and self._recatch is None
        )

    def control(self, sensors: RobotSensors) -> ControlOutput:
        """One control period: decide, then the torques for the (balanced) reference, through
        the safety supervisor (after a trip: its protective stop's torques)."""
        t = sensors.t
        balancer = self.balancer
        balancer.observe_mount(sensors)
        if self.safety.tripped:
            return self.safety.stop_output(sensors)
        self._decide(t)
        q_d, qd_d, qdd_d = self.reference(t)
        t_c = self._catch_time()  # (only planning, in _decide, adopts another plan)
        # balancing from the catching contact of the plan in force, and once the ball has
        # pressed on the plate, for good (through a bounce and the re-catch of its rebound)
        if (t_c is not None and t >= t_c) or balancer.first_estimate is not None:
            bounces = len(balancer.bounces)
            q_d, qd_d = balancer.offsets(t, sensors, q_d, qd_d, qdd_d)
            if self.record.balancing_from is None:
                self.record.balancing_from = balancer.first_estimate
            if len(balancer.bounces) > bounces:
                self._on_bounce(balancer.bounces[-1])
            elif self._recatch is not None and not balancer.airborne:
                self._recatch = None  # landed again before a re-catch was found
        output = self.controller.torque(sensors, q_d, qd_d, qdd_d)
        # `_expecting_measurements`, from the catching contact found above
        expecting = t_c is not None and t < t_c and balancer.first_estimate is None
        return self.safety.supervise(sensors, q_d, qd_d, output, expecting)

    def _catch_time(self) -> float | None:
        """The catching contact's time of the plan in force (``plan.t_c``), s, or None: kept
        per plan (a plan does not change)."""
        plan = self.record.plan
        known = self._known_plan
        if known[0] is not plan:
            known = self._known_plan = (plan, None if plan is None else plan.t_c, _rebounds(plan))
        return known[1]

    def _expecting_measurements(self, t: float) -> bool:
        """Whether the catch in flight needs ball measurements now: a plan in force, before
        its catching contact, the ball not yet on the plate (the F/T sensor has not felt it)."""
        plan = self.record.plan
        return (
            plan is not None
            and plan.t_c is not None
            and t < plan.t_c
            and self.balancer.first_estimate is None
        )

    def reference(self, t: float) -> tuple[Array, Array, Array]:
        """The planned (q, qd, qdd) at t (s), without the balancing offsets; once the safety
        supervisor's protective stop has taken over, the stop's."""
        stop = self.safety.reference(t)
        if stop is not None:
            return stop
        for t_from, trajectory in reversed(self._references):
            if t >= t_from:
                return trajectory.evaluate(t)
        raise AssertionError("no reference")  # the hold covers all times

    # ---- decisions -------------------------------------------------------------------------
    def _decide(self, t: float) -> None:
        c = self.cfg.catching
        record = self.record
        if self._link_lost or t < self._busy_until:
            return
        plan = record.plan
        if plan is None:
            if record.first_decision is None:
                prediction = self.estimator.prediction_at_tb()
                if prediction is None:
                    return
                record.prediction_at_tb = prediction
                self._plan(
                    t, "plan", prediction, lambda state: self.planner.plan(prediction, state)
                )
                return
            self._retry(t)
            return
        self._catch_time()
        for contact in self._known_plan[2]:  # tell the estimator of every rebound at once
            settled = (contact.t_out if contact.t_out is not None else contact.t) + c.impact_settle
            if t < settled:
                break
            if contact.t not in self._notified:
                self.estimator.notify_impact(
                    contact.t, settle=c.impact_settle, prior=self._rebound_prior(contact)
                )
                self._notified.add(contact.t)
                record.impact_notified = record.impact_notified or t
        if t - self._last_plan_t < self._replan_period(t, plan):
            return
        self._replan(t, plan)

    def _replan_period(self, t: float, plan: CatchPlan) -> float:
        """``replan_period``, or ``final_replan_period`` over the last ``final_window`` before
        the catching contact: the approach follows the newest prediction of the ball."""
        c = self.cfg.catching
        catch = plan.catch
        if catch is not None and c.final_window > 0.0 and 0.0 < catch.t - t <= c.final_window:
            return c.final_replan_period
        return c.replan_period

    def _on_bounce(self, t_left: float) -> None:
        """The ball left the plate at ``t_left`` (s) after the catching contact: restart the
        estimator after it and prepare the re-catch (the catching contact becomes a rebound,
        the catch to refine is the earliest after it)."""
        c = self.cfg.catching
        plan = self.record.plan
        if not c.recatch or plan is None or plan.catch is None or plan.catch.t > t_left:
            return
        self.estimator.notify_impact(t_left, settle=c.impact_settle, prior=None)
        catch = plan.catch
        self._notified.add(catch.t)  # (the estimator has just been told)
        bounced = dataclasses.replace(catch, kind=ContactKind.REBOUND, t_out=t_left)
        placeholder = dataclasses.replace(catch, t=t_left)  # refine: the earliest catch first
        self._recatch = dataclasses.replace(
            plan, contacts=(*plan.contacts[:-1], bounced, placeholder)
        )
        self._recatch_from = t_left

    def _replan(self, t: float, plan: CatchPlan) -> None:
        """Every ``replan_period`` with a plan in force: the catch re-planned from the fresh
        prediction after a rebound, or the whole plan recomputed before the first contact."""
        c = self.cfg.catching
        if self._recatch is not None:
            prediction = self.estimator.latest()
            if t < self._recatch_from + c.rebound_settle or prediction is None:
                return
            recatch = self._recatch
            new = self._plan(
                t,
                "recatch",
                prediction,
                lambda state: self.planner.refine_catch(prediction, state, recatch),
            )
            if new is not None and new.catches and self.record.plan is new:
                self.record.recatches += 1
                self._recatch = None
            return
        upcoming = plan.next_contact(t + self._delay())
        if upcoming is None or upcoming.t - (t + self._delay()) < c.replan_cutoff:
            return
        prediction = self.estimator.latest()
        if prediction is None:
            return
        passed = [k for k in plan.contacts if k.t <= t and k.kind is ContactKind.REBOUND]
        if passed:
            if t < (passed[-1].t_out or passed[-1].t) + c.rebound_settle:
                return
            self._plan(
                t,
                "refine",
                prediction,
                lambda state: self.planner.refine_catch(prediction, state, plan),
            )
            return
        self._plan(
            t, "plan", prediction, lambda state: self.planner.plan(prediction, state, previous=plan)
        )

    def _rebound_prior(self, contact) -> tuple | None:
        """The impact model's ball state as it leaves the plate, with the configured spread,
        as the estimator's prior (``rebound_prior``), or None."""
        c = self.cfg.catching
        if not c.rebound_prior or contact.p_out is None or contact.v_out is None:
            return None
        position_std, velocity_std = c.rebound_prior_std
        covariance = np.diag([position_std**2] * 3 + [velocity_std**2] * 3)
        return contact.t_out, contact.p_out, contact.v_out, covariance

    def _retry(self, t: float) -> None:
        """After a decision not to catch: plan again from the newest prediction every
        ``replan_period`` while it still has a future (``retry_after_decline``)."""
        settings = self.settings
        if (
            not settings.retry_after_decline
            or t - self._last_plan_t < self.cfg.catching.replan_period
        ):
            return
        prediction = self.estimator.latest()
        if prediction is None or not self._in_reach(prediction, t):
            return
        self._plan(t, "retry", prediction, lambda state: self.planner.plan(prediction, state))

    def _in_reach(self, prediction, t: float) -> bool:
        """Whether the predicted ball still passes through the catch region after the least
        lead time of a plan (else a retry has nothing to find)."""
        settings = self.settings
        t0 = t + settings.min_lead_time
        t1 = t0 + settings.horizon
        horizon = getattr(prediction, "horizon", None)
        if horizon is not None:
            t1 = min(t1, prediction.t0 + horizon)
        if t1 <= t0:
            return False
        positions = prediction.position(np.arange(t0, t1, 0.02))
        return bool(self.planner.context.inside_region(positions).any())

    def _delay(self) -> float:
        """How far ahead of the decision a plan is made for, s: the budget, or (``measured``)
        the current latency estimate."""
        return self._latency_estimate

    def _plan(self, t: float, kind: str, prediction, make) -> CatchPlan | None:
        """Call a planning function (``make``, made from ``prediction``, a `BallPrediction`) on
        the reference state one delay ahead; adopt a plan that catches (its trajectory from
        there on) if it is in time."""
        settings = self.settings
        delay = self._delay()
        t_start = t + delay
        q, qd, qdd = self.reference(t_start)
        began = time.perf_counter()
        new = make(RobotState(t_start, q, qd, qdd))
        took = time.perf_counter() - began
        record = self.record
        record.plan_latencies_ms.append(took * 1e3)
        self._last_plan_t = t
        late = took > delay
        record.late_plans += late
        strategy = "none" if new is None else new.strategy
        if settings.timing == "measured":
            self._busy_until = t + took  # no other planning call while this one computes
            if late:
                # the plan arrives after the state it was made for: useless; plan further ahead
                record.decisions.append((t, kind, strategy, "late"))
                self._latency_estimate = max(self._latency_estimate, 1.2 * took)
                self._last_plan_t = -np.inf  # try again as soon as the planner is free
                return None
        if kind == "plan" and record.first_decision is None and new is not None:
            record.first_decision = new
        if new is not None and new.catches:
            self.record.plans.append(new)
            self.record.plan_predictions.append(prediction)
            self._references.append((t_start, new.joints))
            record.declined = False
            status = "adopted"
        elif record.plan is None:
            record.declined = True
            status = "declined"
        else:
            status = "kept"
        record.decisions.append((t, kind, strategy, status))
        return new


def _rebounds(plan: CatchPlan | None) -> tuple:
    """``plan.rebounds()`` (() for no plan)."""
    return () if plan is None else plan.rebounds()
