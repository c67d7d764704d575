"""Throw triggers: when does the free flight start (t_a)?

The paper (III-B, IV-A) triggers when the tracked height exceeds a threshold (0.5 m) and
discusses the alternative of checking that the vertical acceleration matches gravity over a
while. Both are here; both ignore a single outlier:

* `HeightTrigger` needs ``confirmations`` consecutive measurements above the threshold; t_a is
  the first of them. One wild measurement above the threshold does not start a throw.
* `GravityTrigger` fits z(t) = z0 + vz t + az t^2 / 2 over a sliding window of measurements,
  drops the worst sample if it is an outlier and refits, and triggers when az is within a
  tolerance of -g and the fit is tight; t_a is the first sample of the window.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np

from ballcatch.perception.measurement import BallMeasurement


class Trigger(Protocol):
    """Decides when the ball is in free flight."""

    t_a: float | None

    def update(self, measurement: BallMeasurement) -> bool:
        """Feed a measurement; True once the throw has started (t_a is then set)."""
        ...


class HeightTrigger:
    """The paper's trigger: the tracked ball height exceeds ``threshold`` (m)."""

    def __init__(self, threshold: float = 0.5, confirmations: int = 2) -> None:
        if confirmations < 1:
            raise ValueError(f"confirmations: must be >= 1, got {confirmations}")
        self.threshold = threshold
        self.confirmations = confirmations
        self.t_a: float | None = None
        self._above: list[float] = []

    def update(self, measurement: BallMeasurement) -> bool:
        if self.t_a is not None:
            return True
        if measurement.position[2] > self.threshold:
            self._above.append(measurement.t_capture)
            if len(self._above) >= self.confirmations:
                self.t_a = self._above[0]
                return True
        else:
            self._above.clear()
        return False


class GravityTrigger:
    """Free flight recognised by its vertical acceleration.

    Args:
        gravity: magnitude of g, m/s^2.
        window: number of measurements in the fit (8 at 150 Hz: 47 ms).
        tolerance: largest |a_z + g| accepted, m/s^2. The noise of a second derivative over a
            short window is large: with 2 mm of noise over 8 samples a_z scatters by about
            2 m/s^2, hence the default 4.
        max_rms: largest RMS residual of the fit, m (rejects windows with hand motion).
        outlier: residual (m) beyond which the worst sample is dropped before refitting.
    """

    def __init__(
        self,
        gravity: float = 9.81,
        window: int = 8,
        tolerance: float = 4.0,
        max_rms: float = 0.006,
        outlier: float = 0.02,
    ) -> None:
        if window < 5:
            raise ValueError(f"window: needs at least 5 samples, got {window}")
        self.gravity, self.window, self.tolerance = gravity, window, tolerance
        self.max_rms, self.outlier = max_rms, outlier
        self.t_a: float | None = None
        self._samples: deque[tuple[float, float]] = deque(maxlen=window)
        self.last_acceleration: float | None = None

    def update(self, measurement: BallMeasurement) -> bool:
        if self.t_a is not None:
            return True
        self._samples.append((measurement.t_capture, float(measurement.position[2])))
        if len(self._samples) < self.window:
            return False
        t, z = np.array(self._samples).T
        keep = np.ones(len(t), dtype=bool)
        fit, residual = self._fit(t, z, keep)
        worst = int(np.argmax(np.abs(residual)))
        if abs(residual[worst]) > self.outlier:
            keep[worst] = False  # one outlier is tolerated: refit without it
            fit, residual = self._fit(t, z, keep)
        acceleration = 2.0 * fit[0]
        self.last_acceleration = float(acceleration)
        rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
        if abs(acceleration + self.gravity) <= self.tolerance and rms <= self.max_rms:
            self.t_a = float(t[0])
            return True
        return False

    @staticmethod
    def _fit(t: np.ndarray, z: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = t - t[0]
        coefficients = np.polyfit(s[keep], z[keep], 2)
        return coefficients, z - np.polyval(coefficients, s)
