"""A given plan run in the plant with perfect knowledge of the ball: the oracle's check.

`replay_plan` runs one episode whose controller side adopts the plan from its start, instead
of planning at t_b; the ball is measured exactly and without latency (``projected`` centres
with no pixel noise, every frame, no delay); the joint controller, its mismatched model, the
balancing and the outcome judge are the ordinary ones. With ``refine`` the catch is re-planned
after each rebound from those measurements, as the closed loop does; without it the plan runs
open loop, as made.
"""

from __future__ import annotations

from ballcatch.config import ScenarioConfig, replace
from ballcatch.control.catcher import Catcher
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.plan import CatchPlan
from ballcatch.sim.episode import Episode, run_episode
from ballcatch.sim.throws import Throw


class PlanFollower(Catcher):
    """A `Catcher` that follows a given plan from its start (no planning at t_b, no re-planning
    before the first contact); after rebounds it refines the catch if ``refine``."""

    def __init__(self, cfg, robot, planner, controller, q_start, plan: CatchPlan, refine: bool):
        super().__init__(cfg, robot, planner, controller, q_start)
        self.refine = refine
        self.record.plans.append(plan)
        self.record.plan_predictions.append(None)  # made offline from the true flight
        self.record.first_decision = plan
        self._references.append((plan.t_plan, plan.joints))

    def _replan(self, t: float, plan: CatchPlan) -> None:
        if self.refine and any(c.t <= t for c in plan.rebounds()):
            super()._replan(t, plan)


def perfect_measurements(cfg: ScenarioConfig) -> ScenarioConfig:
    """The scenario with exact ball measurements: no pixel noise, latency or dropped frames."""
    return replace(
        cfg,
        cameras=replace(cfg.cameras, pixel_noise=0.0, latency=0.0),
        perception=replace(
            cfg.perception, source="projected", latency_jitter=0.0, drop_probability=0.0
        ),
    )


def replay_plan(
    cfg: ScenarioConfig,
    throw: Throw,
    plan: CatchPlan,
    seed: int = 0,
    table: ManipulabilityTable | None = None,
    refine: bool = False,
) -> Episode:
    """Run ``plan`` for ``throw`` in the plant (module docstring) and judge it."""
    if not plan.catches:
        raise ValueError("plan: a decision not to catch has nothing to replay")

    def make(cfg_, robot, planner, controller, q_start):
        return PlanFollower(cfg_, robot, planner, controller, q_start, plan, refine)

    return run_episode(
        perfect_measurements(cfg), throw, seed=seed, perception="projected", table=table,
        make_catcher=make,
    )  # fmt: skip
