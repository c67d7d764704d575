"""Spin benchmark: how much the estimators degrade when the ball spins (issue 17 item 3).

The estimators assume a spin-free ball. Here the flights carry spin: the plant's flight ODE
(`ballcatch.sim.flight.PlantFlight`: gravity, the default basketball's drag, with ``[ball]
spin`` its Magnus lift and spin decay) of the estimator tests' throw (from (0.5, 2.6, 1.5) m at
(0.1, -4.5, 2.8) m/s) with 0, 1, 2, 3 and 5 rev/s of backspin (omega along -x: the ball flies
along -y) and 2 rev/s of sidespin (omega along +z), measured at 150 Hz with the scenario's
noise (2 / 6 / 2 mm), ``--runs`` noisy copies each. For ``drag_ekf``, ``drag_ekf_k`` and
``rls`` (`ballcatch.estimation.pipeline.make_estimator`, the scenario's parameters):

* ``tb``: the median |deviation| per axis of the position predicted 0.5 s ahead from t_b
  (t_a = the first measurement, T_s = 100 ms: 16 measurements);
* ``late``: the continuously updated prediction of the catch point 0.2 s before the catch
  (all measurements up to t_c - 0.2 s; t_c: the true flight comes down through z = 1.0 m);

and each one's ratio to the spin-free flight's (the median of the 3-D |deviation|), and the mean
deviation per axis (the bias the spin adds; the noise averages out). Then the contact: the
plant's tangential restitution and how far the bounce law (`ballcatch.spin_bounce`, with that
e_t) is from the plant's bounce (`ballcatch.sim.spin_trial.spin_sweep`: 0-5 rev/s about the
plate's x and y, 0/20/40 deg, 4 m/s; `ballcatch impact-test --spin` prints every trial). Writes
``out/bench/spin.json``. Run: ``PYTHONPATH=src python benchmarks/spin.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.config import ScenarioConfig, replace
from ballcatch.estimation.pipeline import make_estimator
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.sim.flight import PlantFlight

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "spin.json"
P0, V0 = np.array([0.5, 2.6, 1.5]), np.array([0.1, -4.5, 2.8])
RATE = 150.0
CATCH_HEIGHT = 1.0  # m
ESTIMATORS = ("drag_ekf", "drag_ekf_k", "rls")
REV = 2.0 * np.pi  # rad per revolution
CASES = {
    "none": np.zeros(3),
    "backspin 1 rev/s": np.array([-1.0 * REV, 0.0, 0.0]),
    "backspin 2 rev/s": np.array([-2.0 * REV, 0.0, 0.0]),
    "backspin 3 rev/s": np.array([-3.0 * REV, 0.0, 0.0]),
    "backspin 5 rev/s": np.array([-5.0 * REV, 0.0, 0.0]),
    "sidespin 2 rev/s": np.array([0.0, 0.0, 2.0 * REV]),
}


def spin_scenario() -> ScenarioConfig:
    cfg = ScenarioConfig()
    return replace(cfg, ball=replace(cfg.ball, spin=True))


def run_case(cfg: ScenarioConfig, omega0: np.ndarray, runs: int, rng) -> dict:
    times = np.arange(0.0, 1.2, 1.0 / RATE)
    flight = PlantFlight(cfg, 0.0, P0, V0, omega0, horizon=1.3)
    positions = flight.position(times)
    t_c = flight.time_at_height(CATCH_HEIGHT, t_from=0.3)
    n_b = 16  # t_b = t_a + 0.1 s
    t_ahead = times[n_b - 1] + 0.5
    n_late = int(np.searchsorted(times, t_c - 0.2, side="right"))  # measured by t_c - 0.2 s
    std = np.asarray(cfg.estimation.measurement_std)
    errors = {(name, when): [] for name in ESTIMATORS for when in ("tb", "late")}
    for _ in range(runs):
        noisy = positions + rng.normal(0.0, std, positions.shape)
        stream = [
            BallMeasurement(seq=j, t_capture=t, t_arrival=t, position=p, quality=1.0)
            for j, (t, p) in enumerate(zip(times, noisy, strict=True))
        ]
        for name in ESTIMATORS:
            estimator = make_estimator(name, cfg, float(times[0]))
            for j in range(n_late):
                estimator.update(stream[j])
                if j == n_b - 1:
                    error = estimator.prediction().position(t_ahead) - flight.position(t_ahead)
                    errors[name, "tb"].append(error)
            error = estimator.prediction().position(t_c) - flight.position(t_c)
            errors[name, "late"].append(error)
    result = {
        "omega0_rad_s": omega0.tolist(),
        "spin_rps": float(np.linalg.norm(omega0) / REV),
        "t_c": float(t_c),
        "drift_from_spin_free_mm": None,  # filled in by main
    }
    for (name, when), values in errors.items():
        values = np.array(values)
        result[f"{name}, {when}"] = {
            "median_abs_mm_xyz": (1000 * np.median(np.abs(values), axis=0)).round(1).tolist(),
            "median_norm_mm": round(float(1000 * np.median(np.linalg.norm(values, axis=1))), 1),
            "mean_mm_xyz": (1000 * np.mean(values, axis=0)).round(1).tolist(),
        }
    return result


def contact_calibration(cfg: ScenarioConfig) -> dict:
    """The plant's e_t and the bounce law's largest errors against the plant's bounces."""
    from ballcatch.sim.spin_trial import spin_sweep

    results, e_t = spin_sweep(cfg, 4.0, [0.0, 1.0, 2.0, 3.0, 5.0], [0.0, 20.0, 40.0])
    dv = [np.abs(np.subtract(r.velocity_after, r.law_velocity_after)).max() for r in results]
    dw = [np.abs(np.subtract(r.spin_after, r.law_spin_after))[:2].max() for r in results]
    slipping = [r.tangential_restitution for r in results if r.slip_before >= 0.1]
    return {
        "plant_e_t": round(e_t, 4),
        "plant_e_t_range": [round(min(slipping), 4), round(max(slipping), 4)],
        "trials": len(results),
        "max_velocity_error": round(float(max(dv)), 4),
        "max_spin_error_horizontal": round(float(max(dw)), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    cfg = spin_scenario()
    rows = {}
    for case, omega0 in CASES.items():
        rows[case] = run_case(cfg, omega0, args.runs, np.random.default_rng(args.seed))
    # how far the spin moves the ball from the spin-free flight, at t_b + 0.5 s and at t_c
    plain = PlantFlight(cfg, 0.0, P0, V0, np.zeros(3), horizon=1.3)
    for case, omega0 in CASES.items():
        spun = PlantFlight(cfg, 0.0, P0, V0, omega0, horizon=1.3)
        t_c = rows[case]["t_c"]
        at = {"t_b + 0.5 s": 16 / RATE - 1 / RATE + 0.5, "t_c": t_c}
        rows[case]["drift_from_spin_free_mm"] = {
            label: (1000 * (spun.position(t) - plain.position(t))).round(1).tolist()
            for label, t in at.items()
        }
    base = rows["none"]
    print(
        f"{args.runs} noisy flights a case, 150 Hz, noise {cfg.estimation.measurement_std} m; "
        "median |deviation| x/y/z mm (3-D median, ratio to no spin)"
    )
    for when, title in (
        ("tb", "0.5 s ahead from t_b (T_s = 100 ms)"),
        ("late", "catch point predicted 0.2 s before the catch"),
    ):
        print(f"\n{title}")
        header = f"{'case':18s}" + "".join(f"{name:>30s}" for name in ESTIMATORS)
        print(header)
        for case, row in rows.items():
            cells = []
            for name in ESTIMATORS:
                cell = row[f"{name}, {when}"]
                ratio = cell["median_norm_mm"] / base[f"{name}, {when}"]["median_norm_mm"]
                cell["ratio_to_no_spin"] = round(ratio, 2)
                x, y, z = cell["median_abs_mm_xyz"]
                cells.append(
                    f"{x:5.1f}/{y:5.1f}/{z:5.1f} ({cell['median_norm_mm']:5.1f}) x{ratio:4.2f}"
                )
            print(f"{case:18s}" + "".join(f"{c:>30s}" for c in cells))
    print("\nmean deviation (bias) x/y/z mm: tb | late")
    print(f"{'case':18s}" + "".join(f"{name:>36s}" for name in ESTIMATORS))
    for case, row in rows.items():
        cells = [
            " | ".join(
                "/".join(f"{x:.0f}" for x in row[f"{name}, {when}"]["mean_mm_xyz"])
                for when in ("tb", "late")
            )
            for name in ESTIMATORS
        ]
        print(f"{case:18s}" + "".join(f"{c:>36s}" for c in cells))
    print("\nspin's drift from the spin-free flight, x/y/z mm")
    for case, row in rows.items():
        drift = row["drift_from_spin_free_mm"]
        print(f"{case:18s} " + "   ".join(f"{k}: {v}" for k, v in drift.items()))
    contact = contact_calibration(ScenarioConfig())
    print(f"\ncontact: the plant's tangential restitution e_t = {contact['plant_e_t']:.3f} "
          f"over {contact['trials']} trials; the law with it: exit velocity within "
          f"{contact['max_velocity_error']:.3f} m/s, spin about the plate's axes within "
          f"{contact['max_spin_error_horizontal']:.2f} rad/s")  # fmt: skip
    write_report(
        {"runs": args.runs, "seed": args.seed, "cases": rows, "contact": contact}, args.out
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
