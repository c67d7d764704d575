"""Simulated ball flights for the estimator tests: the drag ODE integrated tightly by scipy,
the plant's flight with spin (`ballcatch.sim.flight.PlantFlight`), and the measurement stream
of its positions."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from ballcatch.config import replace
from ballcatch.perception.measurement import BallMeasurement

G = np.array([0.0, 0.0, -9.81])  # m/s^2
K = 0.0215  # the basketball's k, 1/m


def drag_flight(times, p0=(0.5, 2.6, 1.5), v0=(0.1, -4.5, 2.8), k=K):
    """Positions and velocities, (n, 3) each, of a = g - k|v|v at ``times`` (s)."""

    def rhs(_, y):
        return np.concatenate([y[3:], G - k * np.linalg.norm(y[3:]) * y[3:]])

    sol = solve_ivp(rhs, (0, times[-1]), [*p0, *v0], t_eval=times, rtol=1e-11, atol=1e-12)
    return sol.y[:3].T, sol.y[3:].T


def spin_flight(times, omega0, p0=(0.5, 2.6, 1.5), v0=(0.1, -4.5, 2.8)):
    """Positions and velocities, (n, 3) each, at ``times`` (s) of the default basketball's
    flight in the plant with ``[ball] spin`` (gravity, drag, Magnus lift, spin decay) and
    release spin ``omega0`` (3,) rad/s, world frame; also the flight (its ``time_at_height``)."""

    from ballcatch.config import ScenarioConfig
    from ballcatch.sim.flight import PlantFlight

    cfg = ScenarioConfig()
    cfg = replace(cfg, ball=replace(cfg.ball, spin=True))
    flight = PlantFlight(cfg, 0.0, p0, v0, omega0, horizon=float(times[-1]) + 0.1)
    return flight.position(times), flight.velocity(times), flight


def stream(times, positions):
    """One measurement per (time, position), arriving 10 ms after its capture."""
    return [
        BallMeasurement(seq=i, t_capture=t, t_arrival=t + 0.01, position=p, quality=1.0)
        for i, (t, p) in enumerate(zip(times, positions, strict=True))
    ]
