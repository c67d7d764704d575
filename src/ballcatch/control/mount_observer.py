"""The compliant mount's deflection, observed from the F/T sensor (controller side).

The sensor sits on the flange, before the spring (`ballcatch.robot.mount`), so the normal force
it reads is the force the mount passes on: spring and damper, F_n = k (l_0 - d) - c d', with d the
plate's position along its normal from its rest point (negative: pushed in) and l_0 the spring's
free length above it. Read the other way this is a first-order equation for d,

    c d' = k (l_0 - d) - F_n,

stable with time constant c / k: integrated over the readings it gives the deflection without
any sensor on the mount itself (a real system has none), its rate, and, differenced and
low-passed, its acceleration, which the ball estimate needs (the sensor's reading holds the
plate's inertia, and the plate accelerates with the flange plus d''). Without a damper (c = 0)
the deflection is algebraic: d = l_0 - F_n / k. The mount's stops are not modelled: at the bottom
stop the estimate is wrong until the plate leaves it.
"""

from __future__ import annotations

import math

import numpy as np

from ballcatch.robot.kinematics import Array
from ballcatch.robot.mount import MountParameters


class MountObserver:
    """Deflection d (m), rate (m/s) and acceleration (m/s^2) of the mount from F/T readings.

    Args:
        mount: the mount's nominal parameters (the controller's knowledge of its own hardware).
        gravity: |g|, m/s^2 (the spring's free length: the moving mass at rest normal-up).
        cutoff_hz: low-pass corner of the acceleration estimate, Hz.
    """

    def __init__(self, mount: MountParameters, gravity: float, cutoff_hz: float = 40.0) -> None:
        if cutoff_hz <= 0.0:
            raise ValueError(f"cutoff_hz: must be > 0, got {cutoff_hz}")
        self.mount = mount
        self.free_length = mount.static_deflection(gravity)
        self.cutoff_hz = cutoff_hz
        self.deflection = 0.0
        self.rate = 0.0
        self.acceleration = 0.0
        self._started = False

    def reset(self, deflection: float = 0.0) -> None:
        self.deflection, self.rate, self.acceleration = deflection, 0.0, 0.0
        self._started = False

    def update(self, dt: float, normal_force: float) -> None:
        """One F/T reading ``normal_force`` (N, along the plate normal, as the sensor gives it)
        ``dt`` s after the previous one."""
        k, c = self.mount.stiffness, self.mount.damping
        target = self.free_length - normal_force / k  # where the spring alone would put it
        previous_rate = self.rate
        if c <= 1e-9:
            new = target
            self.rate = (new - self.deflection) / dt if self._started else 0.0
        else:
            # exact step of c d' = k (target - d) with the reading held over the period
            decay = math.exp(-k * dt / c)
            new = target + (self.deflection - target) * decay
            self.rate = (k / c) * (target - new)
        self.deflection = new
        if self._started:
            raw = (self.rate - previous_rate) / dt
            blend = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
            self.acceleration += blend * (raw - self.acceleration)
        self._started = True


class WrenchFilter:
    """Low-pass (two cascaded first-order stages, each at ``cutoff_hz``) of the ball's wrench on
    a compliant plate, before the contact point is taken from it.

    On the sprung plate the ball and the plate ring against each other at 40-60 Hz (the ball's
    own contact stiffness against a light moving mass): the ball's normal force swings by more
    than its weight, and the flange-side sensor cannot see the plate's share of it (the plate's
    acceleration d'' in that band is beyond what `MountObserver` resolves). The moment the
    ball's force makes is transmitted rigidly, so it swings with it: the contact point is the
    ratio of the two, which the filter takes over their slowly changing means instead.
    """

    def __init__(self, cutoff_hz: float) -> None:
        if cutoff_hz <= 0.0:
            raise ValueError(f"cutoff_hz: must be > 0, got {cutoff_hz}")
        self.cutoff_hz = cutoff_hz
        self._stages: list[Array] | None = None

    def reset(self) -> None:
        self._stages = None

    def update(self, dt: float, force: Array, moment: Array) -> tuple[Array, Array]:
        """Filter one wrench (force (3,) N, moment (3,) N m); the filtered pair."""
        x = np.concatenate([force, moment])
        if self._stages is None:
            self._stages = [x.copy(), x.copy()]
        else:
            blend = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
            self._stages[0] += blend * (x - self._stages[0])
            self._stages[1] += blend * (self._stages[0] - self._stages[1])
        y = self._stages[1]
        return y[:3].copy(), y[3:].copy()
