"""Synthetic images against MuJoCo-rendered ones and the exact ellipse; synthetic frame timings.

For ball positions spread over the catch region and the throw corridor, both cameras: the HSV
threshold of the tracker (``cfg.perception``), the ball's connected component, its centroid by
image moments and its area, in

* the synthetic image (noise off, no blur) on its procedural background,
* the synthetic image on the MuJoCo-rendered empty scene (`rendered_background`),
* the MuJoCo-rendered image (EGL offscreen, full 1280 x 1024),

against the centre and area of the exact ellipse (`sphere_ellipse`), and against each other. Then
the cost of `SyntheticImager.render` per frame in a few configurations. Prints a table and writes
``out/bench/synthetic_validation.json``. Every figure is measured in the run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/synthetic_validation.py [--frames 300]
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import mujoco
import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.perception.sphere import sphere_ellipse
from ballcatch.sim.synthetic import (
    VALIDATION_POSITIONS,
    SyntheticImageConfig,
    SyntheticImager,
    rendered_background,
)
from ballcatch.sim.world import World

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "synthetic_validation.json"

POSITIONS = VALIDATION_POSITIONS  # ballcatch.sim.synthetic


def ball_blob(image: np.ndarray, cfg: ScenarioConfig) -> tuple[np.ndarray, int] | None:
    """Centroid (2,) px and area (px) of the largest connected component in the HSV range."""
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    mask = cv2.inRange(hsv, cfg.perception.hsv_low, cfg.perception.hsv_high)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    if n < 2:
        return None
    label = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    moments = cv2.moments((labels == label).astype(np.uint8), binaryImage=True)
    centroid = np.array([moments["m10"], moments["m01"]]) / moments["m00"]
    return centroid, int(stats[label, cv2.CC_STAT_AREA])


#: Variants of the comparison: the scenes as they are; both with flat colour (ambient light only,
#: which takes the shading out of the HSV threshold); and that with a finer MuJoCo sphere mesh.
VARIANTS = ("as is", "flat colour", "flat colour, fine sphere mesh")


def agreement(cfg: ScenarioConfig, variant: str = "as is") -> dict:
    world = World(cfg, np.random.default_rng(0))
    width, height = cfg.cameras.width, cfg.cameras.height
    synthetic_cfg = SyntheticImageConfig(noise_std=0.0)
    if variant != "as is":
        model = world.model
        model.vis.headlight.ambient[:] = 1.0
        model.vis.headlight.diffuse[:] = 0.0
        model.vis.headlight.specular[:] = 0.0
        model.light_diffuse[:] = 0.0
        model.light_specular[:] = 0.0
        model.light_ambient[:] = 0.0
        synthetic_cfg = dataclasses.replace(
            synthetic_cfg, ambient=1.0, headlight_diffuse=0.0, light_diffuse=0.0, specular=0.0
        )
    if variant == "flat colour, fine sphere mesh":
        world.model.vis.quality.numslices = 256  # default 28
        world.model.vis.quality.numstacks = 128  # default 16
    # one renderer for all frames: what render_camera does, without a new GL context per call
    renderer = mujoco.Renderer(world.model, height=height, width=width)
    imagers = {}
    for camera in world.cameras:
        rng = np.random.default_rng(0)
        bg = rendered_background(world, camera.name, width, height)
        imagers[camera.name] = (
            SyntheticImager(camera, cfg.ball.radius, synthetic_cfg, rng),
            SyntheticImager(camera, cfg.ball.radius, synthetic_cfg, rng, background=bg),
        )
    rows = []
    for p in POSITIONS:
        world.reset(ball_position=p)
        for camera in world.cameras:
            renderer.update_scene(world.data, camera=camera.name)
            rendered = ball_blob(renderer.render(), cfg)
            procedural, on_rendered = (ball_blob(im.render(p), cfg) for im in imagers[camera.name])
            ellipse = sphere_ellipse(camera.K, camera.to_camera(np.array(p)), cfg.ball.radius)
            area = float(np.pi * np.prod(ellipse.semi_axes))
            row = {"position": p, "camera": camera.name, "ellipse_centre": ellipse.centre.tolist()}
            row["ellipse_area"] = area
            for name, blob in (
                ("rendered", rendered),
                ("synthetic", procedural),
                ("synthetic_on_rendered_bg", on_rendered),
            ):
                row[name] = None if blob is None else {"centre": blob[0].tolist(), "area": blob[1]}
            rows.append(row)
    renderer.close()
    return {"rows": rows, "summary": summarise(rows)}


def summarise(rows: list[dict]) -> dict:
    def stats(a: str, b: str) -> dict:
        d = []
        for row in rows:
            ca = row["ellipse_centre"] if a == "ellipse" else row[a]["centre"]
            d.append(np.subtract(row[b]["centre"], ca))
        d = np.array(d)
        norm = np.linalg.norm(d, axis=1)
        return {
            "mean_px": float(norm.mean()),
            "max_px": float(norm.max()),
            "mean_dx_px": float(d[:, 0].mean()),
            "mean_dy_px": float(d[:, 1].mean()),
        }

    def area_ratio(a: str, b: str) -> dict:
        r = np.array(
            [
                row[b]["area"] / (row["ellipse_area"] if a == "ellipse" else row[a]["area"])
                for row in rows
            ]
        )
        return {"mean": float(r.mean()), "min": float(r.min()), "max": float(r.max())}

    pairs = (
        ("ellipse", "synthetic"),
        ("ellipse", "synthetic_on_rendered_bg"),
        ("ellipse", "rendered"),
        ("rendered", "synthetic"),
        ("rendered", "synthetic_on_rendered_bg"),
    )
    return {
        f"{b} - {a}": {"centroid": stats(a, b), "area_ratio": area_ratio(a, b)} for a, b in pairs
    }


def timings(cfg: ScenarioConfig, frames: int) -> dict:
    camera = World(cfg, np.random.default_rng(0)).cameras[0]
    base = SyntheticImageConfig()
    cases = {
        "ball_layer only (ray casting), no blur": (base, False),
        "ball_layer only (ray casting), blur 2 ms": (base, True),
        "no noise, no blur": (dataclasses.replace(base, noise_std=0.0), False),
        "noise 2, no blur": (base, False),
        "no noise, blur 2 ms": (dataclasses.replace(base, noise_std=0.0), True),
        "noise 2, blur 2 ms": (base, True),
        "noise 2, blur 10 ms": (dataclasses.replace(base, exposure=0.010), True),
        "noise 2, 30 clutter + 6 distractors": (
            dataclasses.replace(base, n_clutter=30, n_distractors=6),
            False,
        ),
    }
    velocity = np.array([1.0, -7.0, 3.0])  # m/s, a throw towards the robot
    out = {}
    for name, (config, blur) in cases.items():
        imager = SyntheticImager(camera, cfg.ball.radius, config, np.random.default_rng(1))
        call = imager.ball_layer if name.startswith("ball_layer") else imager.render
        for p in POSITIONS:  # warm-up
            call(p, velocity if blur else None)
        times = []
        gc.disable()
        try:
            for i in range(frames):
                p = POSITIONS[i % len(POSITIONS)]
                t0 = time.perf_counter()
                call(p, velocity if blur else None)
                times.append(time.perf_counter() - t0)
        finally:
            gc.enable()
        ms = np.array(times) * 1e3
        out[name] = {
            "median_ms": float(np.median(ms)),
            "p90_ms": float(np.percentile(ms, 90)),
            "min_ms": float(ms.min()),
        }
    return out


def rendered_timing(cfg: ScenarioConfig, frames: int = 5) -> dict:
    world = World(cfg, np.random.default_rng(0))
    t0 = time.perf_counter()
    renderer = mujoco.Renderer(world.model, height=cfg.cameras.height, width=cfg.cameras.width)
    create = time.perf_counter() - t0
    times = []
    for i in range(frames):
        world.reset(ball_position=POSITIONS[i % len(POSITIONS)])
        t0 = time.perf_counter()
        renderer.update_scene(world.data, camera=world.cameras[0].name)
        renderer.render()
        times.append(time.perf_counter() - t0)
    renderer.close()
    return {"renderer_create_ms": create * 1e3, "frame_median_ms": float(np.median(times)) * 1e3}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="timed frames per case")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    cfg = ScenarioConfig()
    result: dict = {"agreement": {}}
    print("centroid (HSV threshold, largest component, moments), both cameras, noise off, px:")
    for variant in VARIANTS:
        result["agreement"][variant] = agreement(cfg, variant)
        print(f"-- {variant}")
        print(f"{'b - a':38s} {'mean':>6s} {'max':>6s} {'mean dx':>8s} {'mean dy':>8s}  area b/a")
        for key, s in result["agreement"][variant]["summary"].items():
            c, a = s["centroid"], s["area_ratio"]
            print(
                f"{key:38s} {c['mean_px']:6.3f} {c['max_px']:6.3f} {c['mean_dx_px']:8.3f} "
                f"{c['mean_dy_px']:8.3f}  {a['mean']:.4f} [{a['min']:.4f}, {a['max']:.4f}]"
            )
    result["timings"] = timings(cfg, args.frames)
    result["rendered_timing"] = rendered_timing(cfg)
    print(f"\nSyntheticImager.render, camera 1, {args.frames} frames per case (ms):")
    for name, t in result["timings"].items():
        print(f"  {name:40s} median {t['median_ms']:6.2f}  p90 {t['p90_ms']:6.2f}")
    r = result["rendered_timing"]
    print(
        f"  MuJoCo render (reused Renderer): {r['frame_median_ms']:.0f} ms a frame, "
        f"{r['renderer_create_ms']:.0f} ms to create the Renderer"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
