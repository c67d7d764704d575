"""Perception benchmark: tracker speed (window vs full frame), image generation, 3D accuracy.

Prints, all measured in this run:
1. colour-tracker time per frame on synthetic 1280x1024 images: full-frame search against the
   180x180 window search, and their ratio (the paper needs 150 Hz, i.e. under 6.7 ms a frame);
2. image generation time per frame: synthetic (with and without sensor noise) and MuJoCo
   rendering of one camera;
3. triangulation accuracy over the catch region for 0.5 px pixel noise: per-axis standard
   deviation (Monte Carlo) as a function of position;
4. end to end: the 3D error of the three sources on one simulated throw.
Writes ``out/bench/perception.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from common import write_report

from ballcatch.config import ScenarioConfig
from ballcatch.perception.accuracy import triangulation_error
from ballcatch.perception.tracker import ColorTracker
from ballcatch.sim.observe import observe_flight
from ballcatch.sim.synthetic import SyntheticImageConfig, SyntheticImager
from ballcatch.sim.world import World

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "perception.json"
THROW = (np.array([0.55, 2.6, 1.4]), np.array([-0.1, -4.2, 2.8]))


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times), min(times)


def tracker_timing(cfg: ScenarioConfig, repeats: int) -> dict[str, float]:
    world = World(cfg, np.random.default_rng(0))
    camera = world.cameras.camera1
    imager = SyntheticImager(
        camera, cfg.ball.radius, SyntheticImageConfig(), np.random.default_rng(1)
    )
    # a throw's worth of frames along the trajectory, so that the window follows the ball
    p0, v0 = THROW
    times = np.arange(40) / 150.0
    positions = p0 + np.outer(times, v0) + np.outer(0.5 * times**2, [0.0, 0.0, -9.81])
    images = [imager.render(p, v0) for p in positions]
    tracker = ColorTracker(cfg.perception, camera.width, camera.height)

    def full() -> None:
        for image in images:
            tracker.reset()
            tracker.process(image)

    def window() -> None:
        tracker.reset()
        tracker.process(images[0])  # the one full-frame detection, then windows
        for image in images[1:]:
            tracker.process(image)

    full()
    window()
    before = dict(tracker.stats)
    window()
    windows = tracker.stats["window_searches"] - before.get("window_searches", 0)
    full_ms, full_best = _median_ms(full, repeats)
    window_ms, window_best = _median_ms(window, repeats)
    n = len(images)
    # the window run contains one full-frame search: subtract it to get the window's own cost
    per_window = (window_ms - full_ms / n) / (n - 1)
    per_window_best = (window_best - full_best / n) / (n - 1)
    return {
        "frames": n,
        "window_searches_per_run": windows,
        "full_frame_ms": full_ms / n,
        "full_frame_best_ms": full_best / n,
        "window_ms": per_window,
        "window_best_ms": per_window_best,
        "full_over_window": (full_ms / n) / per_window,
    }


def generation_timing(cfg: ScenarioConfig, repeats: int) -> dict[str, float]:
    world = World(cfg, np.random.default_rng(0))
    camera = world.cameras.camera1
    p, v = THROW[0] + [0.0, -1.0, 0.2], THROW[1]
    figures = {}
    for name, config in (
        ("synthetic_noise_free_ms", SyntheticImageConfig(noise_std=0.0)),
        ("synthetic_ms", SyntheticImageConfig()),
        ("synthetic_clutter_distractors_ms", SyntheticImageConfig(n_clutter=30, n_distractors=6)),
    ):
        imager = SyntheticImager(camera, cfg.ball.radius, config, np.random.default_rng(2))
        imager.render(p, v)
        figures[name] = _median_ms(lambda imager=imager: imager.render(p, v), repeats)[0]
    import mujoco

    world.reset(ball_position=p)
    with mujoco.Renderer(world.model, height=camera.height, width=camera.width) as renderer:
        renderer.update_scene(world.data, camera=camera.name)
        renderer.render()

        def render() -> None:
            renderer.update_scene(world.data, camera=camera.name)
            renderer.render()

        figures["rendered_ms"] = _median_ms(render, max(3, repeats // 10))[0]
    figures["rendered_over_synthetic"] = figures["rendered_ms"] / figures["synthetic_ms"]
    return figures


def accuracy_map(cfg: ScenarioConfig, samples: int) -> dict[str, list]:
    rig = World(cfg, np.random.default_rng(0)).cameras
    xs, ys, zs = (0.3, 0.5, 0.7), (-0.4, 0.0, 0.4, 0.8, 1.2, 1.6, 2.0), (0.4, 1.0, 1.6)
    points = np.array([[x, y, z] for x in xs for y in ys for z in zs])
    std, bias = triangulation_error(
        rig, points, cfg.cameras.pixel_noise, samples, np.random.default_rng(3)
    )
    return {
        "points": points.tolist(),
        "std_mm": (std * 1e3).tolist(),
        "bias_mm": (bias * 1e3).tolist(),
    }


def end_to_end(cfg: ScenarioConfig, sources: tuple[str, ...]) -> dict[str, dict[str, list]]:
    results = {}
    for source in sources:
        flight = observe_flight(cfg, *THROW, duration=0.7, source=source, seed=4)
        errors = flight.errors() * 1e3
        results[source] = {
            "frames": len(flight.frame_times),
            "measurements": len(flight.measurements),
            "mean_mm": errors.mean(axis=0).round(3).tolist(),
            "std_mm": errors.std(axis=0).round(3).tolist(),
            "max_abs_mm": np.abs(errors).max(axis=0).round(3).tolist(),
        }
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats; no rendered flight")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    cfg = ScenarioConfig()
    repeats = 5 if args.quick else 20
    report = {
        "tracker": tracker_timing(cfg, repeats),
        "generation": generation_timing(cfg, repeats),
        "accuracy": accuracy_map(cfg, 100 if args.quick else 400),
        "end_to_end": end_to_end(
            cfg,
            ("projected", "synthetic") if args.quick else ("projected", "synthetic", "rendered"),
        ),
    }
    t, g = report["tracker"], report["generation"]
    print("Colour tracker on synthetic 1280x1024 images (median per frame)")
    print(
        f"  full-frame search   {t['full_frame_ms']:8.3f} ms   (best {t['full_frame_best_ms']:.3f})"
    )
    print(f"  180x180 window      {t['window_ms']:8.3f} ms   (best {t['window_best_ms']:.3f})")
    print(f"  full / window       {t['full_over_window']:8.1f} x")
    print("Image generation per frame (one camera, median)")
    for key, value in g.items():
        unit = "x" if key.endswith("synthetic") else "ms"
        print(f"  {key:34} {value:9.2f} {unit}")
    noise = cfg.cameras.pixel_noise
    print(f"Triangulation, {noise} px noise: per-axis std (mm) over the catch region")
    print("     x      y      z  |  std x   std y   std z")
    acc = report["accuracy"]
    for p, s in zip(acc["points"], acc["std_mm"], strict=True):
        print(
            f"  {p[0]:4.1f}  {p[1]:5.1f}  {p[2]:4.1f}  |  {s[0]:5.2f}   {s[1]:5.2f}   {s[2]:5.2f}"
        )
    print("End to end on one throw (measured - true, mm)")
    for source, r in report["end_to_end"].items():
        print(
            f"  {source:9} {r['measurements']:3d}/{r['frames']} frames  mean {r['mean_mm']}  "
            f"std {r['std_mm']}  max {r['max_abs_mm']}"
        )
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
