"""The Fig. 4 experiment: how far ahead can the ball be predicted? (paper IV-A)

For seeded throws in the paper's geometry (drag on in the plant, the default `projected`
perception noise, the robot parked out of the way), each estimator starts at the throw trigger
t_a and its final prediction at t_b = t_a + T_s (T_s = 50 and 100 ms) is compared with the ball
0.5 s later, in y and z, against the ground truth and against the tracked position (the paper's
comparison).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure, write_json
from ballcatch.config import ScenarioConfig
from ballcatch.estimation.pipeline import ESTIMATORS, ThrowEstimator
from ballcatch.estimation.prediction import BallPrediction
from ballcatch.sim.observe import PARKED, FlightObservation, observe_flight
from ballcatch.sim.throws import Throw, paper_throws

SAMPLE_PERIODS = (0.05, 0.1)
HORIZON = 0.5
AXES = {"y": 1, "z": 2}


@dataclass(frozen=True)
class Deviation:
    """One prediction checked against one reference at one time."""

    estimator: str
    T_s: float
    reference: str  # "truth" or "tracked"
    throw: int
    deviation: np.ndarray  # (3,) predicted minus reference, m


def estimate(
    cfg: ScenarioConfig, name: str, T_s: float, measurements: list
) -> tuple[ThrowEstimator, BallPrediction | None]:
    """Run estimator ``name`` with sample period T_s over measurements in arrival order; return
    it and its final prediction at t_b (None if the throw never triggered)."""
    estimator = ThrowEstimator(cfg, name, T_s)
    for m in measurements:
        estimator.update(m)
    return estimator, estimator.prediction_at_tb()


def _evaluate_throw(cfg: ScenarioConfig, index: int, flight: FlightObservation) -> list[Deviation]:
    ordered = sorted(flight.measurements, key=lambda m: m.t_arrival)
    by_seq = {m.seq: m for m in flight.measurements}
    landed = np.nonzero(flight.true_positions[:, 2] < cfg.ball.radius + 0.02)[0]
    t_landed = flight.frame_times[landed[0]] if len(landed) else np.inf
    results = []
    for name in ESTIMATORS:
        for T_s in SAMPLE_PERIODS:
            estimator, final = estimate(cfg, name, T_s, ordered)
            if final is None:
                continue
            k = int(np.argmin(np.abs(flight.frame_times - (estimator.t_b + HORIZON))))
            t_k = flight.frame_times[k]
            if t_k >= t_landed:
                continue  # the ball is no longer in free flight there
            predicted = final.position(t_k)
            results.append(
                Deviation(name, T_s, "truth", index, predicted - flight.true_positions[k])
            )
            if k in by_seq:
                results.append(
                    Deviation(name, T_s, "tracked", index, predicted - by_seq[k].position)
                )
    return results


def run_prediction_experiment(
    cfg: ScenarioConfig, n_throws: int, seed: int
) -> tuple[list[Deviation], list[Throw], FlightObservation]:
    """Deviations of all throws; the throws; the first throw's flight (for the figure)."""
    rng = np.random.default_rng(seed)
    throws = paper_throws(n_throws, rng, cfg.world.gravity)
    deviations, first = [], None
    for i, throw in enumerate(throws):
        flight = observe_flight(
            cfg,
            throw.position,
            throw.velocity,
            1.2,
            source="projected",
            seed=seed * 100_003 + i,
            robot_q=PARKED,
        )
        first = first or flight
        deviations += _evaluate_throw(cfg, i, flight)
    return deviations, throws, first


def summarise(deviations: list[Deviation]) -> list[dict]:
    """The ``cases`` of prediction.json: median and 95th percentile of |deviation| per axis."""
    cases = []
    for name in ESTIMATORS:
        for T_s in SAMPLE_PERIODS:
            for reference in ("truth", "tracked"):
                chosen = [
                    d.deviation
                    for d in deviations
                    if d.estimator == name and d.T_s == T_s and d.reference == reference
                ]
                for axis, i in AXES.items():
                    values = np.abs([d[i] for d in chosen])
                    cases.append(
                        {
                            "estimator": name,
                            "T_s": T_s,
                            "reference": reference,
                            "axis": axis,
                            "horizon": HORIZON,
                            "median_m": float(np.median(values)) if len(values) else None,
                            "p95_m": float(np.percentile(values, 95)) if len(values) else None,
                            "n": len(values),
                        }
                    )
    return cases


def plot_fig4(cfg: ScenarioConfig, flight: FlightObservation, path: Path) -> None:
    """Actual (tracked) and predicted y(t) and z(t) for both sample periods, as in Fig. 4."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ordered = sorted(flight.measurements, key=lambda m: m.t_arrival)
    t_meas = np.array([m.t_capture for m in flight.measurements])
    p_meas = np.array([m.position for m in flight.measurements])
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, height_ratios=[2, 1])
    styles = {
        ("rls", 0.05): ("C1", "--"),
        ("rls", 0.1): ("C3", "--"),
        ("drag_ekf", 0.05): ("C1", "-"),
        ("drag_ekf", 0.1): ("C3", "-"),
    }
    for (name, T_s), (colour, line) in styles.items():
        estimator, final = estimate(cfg, name, T_s, ordered)
        if final is None:
            continue
        shown = (t_meas >= estimator.t_b) & (t_meas <= estimator.t_b + 0.7)
        p = final.position(t_meas[shown])
        label = f"{name}, T_s = {T_s * 1000:.0f} ms"
        for column, i in enumerate((1, 2)):
            axes[0, column].plot(t_meas[shown], p[:, i], line, color=colour, label=label)
            axes[1, column].plot(
                t_meas[shown], (p[:, i] - p_meas[shown, i]) * 100, line, color=colour
            )
            for row in (0, 1):
                axes[row, column].axvline(estimator.t_b, color=colour, linewidth=0.5, alpha=0.5)
    for column, (i, name) in enumerate(((1, "y"), (2, "z"))):
        axes[0, column].plot(t_meas, p_meas[:, i], ".", color="k", markersize=3, label="tracked")
        axes[0, column].set_ylabel(f"{name} [m]")
        axes[0, column].set_title(f"({'ab'[column]}) prediction for the {name}-direction")
        axes[1, column].set_ylabel(f"predicted - tracked {name} [cm]")
        axes[1, column].set_xlabel("time since release [s]")
        for row in (0, 1):
            axes[row, column].grid(alpha=0.3)
    axes[0, 1].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)


def write_prediction_experiment(
    cfg: ScenarioConfig, out_dir: Path, n_throws: int, seed: int
) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    deviations, _, first = run_prediction_experiment(cfg, n_throws, seed)
    report = {
        "experiment": "prediction (paper Fig. 4)",
        "throws": n_throws,
        "seed": seed,
        "source": "projected",
        "pixel_noise_px": cfg.cameras.pixel_noise,
        "cases": summarise(deviations),
    }
    write_json(out_dir / "prediction.json", report)
    plot_fig4(cfg, first, out_dir / "fig4_prediction.png")
    return report
