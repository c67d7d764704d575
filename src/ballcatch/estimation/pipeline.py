"""From a stream of ball measurements to predictions, with the paper's timing.

`ThrowEstimator` is the one interface the planner and the evaluation use, whatever the
estimator: it runs the throw trigger on every measurement; at the trigger (t_a) it starts the
configured estimator (by name: ``rls``, ``drag_ekf`` or ``drag_ekf_k``, the drag EKF that
also estimates the drag constant) on the measurements from t_a on; the
*final* prediction of the paper is the one from the measurements captured up to
t_b = t_a + T_s. Beyond the paper, the drag-aware estimator keeps updating after t_b
(`latest`), while the paper's RLS stays frozen at t_b. After an impact the estimator is started
again from fresh measurements: either told so (`notify_impact`, the planner knows when it
planned the first contact) or on its own, when the EKF refuses several measurements in a row.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ballcatch.ball import drag_constant
from ballcatch.config import ScenarioConfig
from ballcatch.estimation import ekf_kernels
from ballcatch.estimation.ekf import DragEKF, DragEstimatingEKF, DragKParameters, EKFParameters
from ballcatch.estimation.prediction import Array, BallPrediction
from ballcatch.estimation.rls import PaperRLS
from ballcatch.estimation.trigger import GravityTrigger, HeightTrigger, Trigger
from ballcatch.perception.measurement import BallMeasurement

#: The estimators the experiments compare (prediction experiment, benchmarks).
ESTIMATORS = ("rls", "drag_ekf")
#: Every estimator selectable by name (``[estimation] estimator``).
ALL_ESTIMATORS = (*ESTIMATORS, "drag_ekf_k")


def make_estimator(name: str, cfg: ScenarioConfig, t_a: float) -> PaperRLS | DragEKF:
    """The estimator called ``name``, configured for the scenario, with time origin t_a."""
    gravity = np.array([0.0, 0.0, -cfg.world.gravity])
    if name == "rls":
        return PaperRLS(gravity, t_a)
    filters = {
        "drag_ekf": (DragEKF, EKFParameters),
        "drag_ekf_k": (DragEstimatingEKF, DragKParameters),
    }
    if name in filters:
        make, parameters = filters[name]
        e = cfg.estimation
        params = parameters(
            drag_k=drag_constant(cfg.ball, cfg.world),
            measurement_std=e.measurement_std,
            accel_noise=e.accel_noise,
            gate_chi2=e.gate_chi2,
        )
        return make(gravity, params)
    raise ValueError(f"estimator: expected one of {', '.join(ALL_ESTIMATORS)}, got {name!r}")


def make_trigger(cfg: ScenarioConfig) -> Trigger:
    if cfg.estimation.trigger == "height":
        return HeightTrigger(cfg.estimation.trigger_height)
    return GravityTrigger(cfg.world.gravity)


class ThrowEstimator:
    """Trigger, estimator and the paper's t_a / t_b for one throw.

    Args:
        cfg: the scenario (estimation section, ball, gravity).
        estimator: overrides ``cfg.estimation.estimator``.
        sample_period: overrides ``cfg.estimation.sample_period`` (T_s, s).
    """

    def __init__(
        self, cfg: ScenarioConfig, estimator: str | None = None, sample_period: float | None = None
    ) -> None:
        self.cfg = cfg
        self.estimator_name = estimator or cfg.estimation.estimator
        if self.estimator_name not in ALL_ESTIMATORS:
            raise ValueError(
                f"estimator: expected one of {', '.join(ALL_ESTIMATORS)}, got {estimator!r}"
            )
        if self.estimator_name != "rls":
            ekf_kernels.warm_up()  # before the throw, not at its trigger
        self.T_s = cfg.estimation.sample_period if sample_period is None else sample_period
        self.trigger = make_trigger(cfg)
        self.estimator: PaperRLS | DragEKF | None = None
        self.final: BallPrediction | None = None  # the prediction at t_b
        self.stats: Counter[str] = Counter()
        self._waiting: list[BallMeasurement] = []
        self._recent_rejected: list[BallMeasurement] = []
        self._ignore_before: float = -np.inf
        self.segments = 0  # flights estimated (1 + re-initialisations)

    @property
    def t_a(self) -> float | None:
        return self.trigger.t_a

    @property
    def t_b(self) -> float | None:
        return None if self.t_a is None else self.t_a + self.T_s

    def update(self, measurement: BallMeasurement) -> None:
        """Feed one measurement (in arrival order)."""
        self.stats["measurements"] += 1
        if measurement.t_capture < self._ignore_before:
            self.stats["ignored_during_impact"] += 1
            return
        if self.estimator is None:
            self._waiting.append(measurement)
            if not self.trigger.update(measurement):
                return
            self._start([m for m in self._waiting if m.t_capture >= self.trigger.t_a])
            self._waiting.clear()
            return
        self._feed(measurement)

    def _start(self, measurements: list[BallMeasurement], origin: float | None = None) -> None:
        t_origin = self.t_a if origin is None else origin
        self.estimator = make_estimator(self.estimator_name, self.cfg, t_origin)
        self.segments += 1
        for m in measurements:
            self._feed(m)

    def _feed(self, measurement: BallMeasurement) -> None:
        if self.final is None and measurement.t_capture > self.t_b:
            self.final = self.estimator.prediction()  # the measurements up to t_b: the paper's
            self.stats["final_at_tb"] += 1
        if self.final is not None and self.estimator_name == "rls" and self.segments == 1:
            return  # the paper's RLS: frozen at t_b
        accepted = self.estimator.update(measurement)
        self.stats["accepted" if accepted else "refused"] += 1
        if accepted:
            self._recent_rejected.clear()
            return
        self._recent_rejected.append(measurement)
        limit = self.cfg.estimation.reinit_after_rejections
        if isinstance(self.estimator, DragEKF) and self.estimator.rejected_in_a_row >= limit:
            self.stats["reinitialised"] += 1
            fresh = list(self._recent_rejected)
            self._recent_rejected.clear()
            self._start(fresh, origin=fresh[0].t_capture)

    def notify_impact(
        self,
        t_r: float,
        settle: float | None = None,
        prior: tuple[float, Array, Array, Array] | None = None,
    ) -> None:
        """The ball hit something at t_r (s): restart the estimator from measurements captured
        after t_r + settle (default: the ball's contact time).

        ``prior = (t, position (3,), velocity (3,), covariance (6, 6))``: where the impact model
        says the ball left the plate, as the drag EKF's starting state (the measurements then
        correct it); the RLS ignores it and fits fresh measurements."""
        settle = self.cfg.ball.contact_time if settle is None else settle
        self._ignore_before = t_r + settle
        self.estimator = make_estimator(self.estimator_name, self.cfg, self._ignore_before)
        if prior is not None and isinstance(self.estimator, DragEKF):
            t, p, v, P = prior
            self.estimator.start_from(t, np.concatenate([p, v]), P)
            self.stats["impact_priors"] += 1
        self.segments += 1
        self.stats["impacts"] += 1

    def latest(self) -> BallPrediction | None:
        """The newest prediction: the RLS's stays the one at t_b; the EKF's follows every
        measurement."""
        if self.estimator_name == "rls" and self.final is not None and self.segments == 1:
            return self.final
        return None if self.estimator is None else self.estimator.prediction()

    def prediction_at_tb(self) -> BallPrediction | None:
        """The paper's final prediction (None until a measurement after t_b has come in)."""
        return self.final
