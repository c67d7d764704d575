"""Offscreen pictures of the plant (headless with ``MUJOCO_GL=egl``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from ballcatch.atomic import atomic_path
from ballcatch.sim.world import OVERVIEW_CAMERA, World


def render_camera(world: World, camera: str, width: int, height: int) -> NDArray[np.uint8]:
    """RGB image (height, width, 3) of the current state from a named MuJoCo camera."""
    with mujoco.Renderer(world.model, height=height, width=width) as renderer:
        renderer.update_scene(world.data, camera=camera)
        return renderer.render().copy()


def _imwrite(path: Path, image) -> None:
    """``cv2.imwrite`` atomically (`ballcatch.atomic`)."""

    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: could not write the image")


def write_scene_pictures(world: World, out_dir: Path) -> dict[str, Path]:
    """Write the two stereo views at full camera resolution, an overview, and a side-by-side
    strip of both stereo views; return the paths by name."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = world.cfg.cameras
    paths: dict[str, Path] = {}
    views = []
    for camera in world.cameras:
        image = render_camera(world, camera.name, cfg.width, cfg.height)
        views.append(image)
        paths[camera.name] = out_dir / f"{camera.name}.png"
        _imwrite(paths[camera.name], cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    overview = render_camera(world, OVERVIEW_CAMERA, 960, 720)
    paths[OVERVIEW_CAMERA] = out_dir / f"{OVERVIEW_CAMERA}.png"
    _imwrite(paths[OVERVIEW_CAMERA], cv2.cvtColor(overview, cv2.COLOR_RGB2BGR))
    # camera 2 sits at larger x: seen from behind the rig it is the left one
    strip = np.concatenate([views[1], np.full((cfg.height, 16, 3), 255, np.uint8), views[0]], 1)
    strip = cv2.resize(
        strip, (strip.shape[1] // 2, strip.shape[0] // 2), interpolation=cv2.INTER_AREA
    )
    paths["stereo"] = out_dir / "stereo.png"
    _imwrite(paths["stereo"], cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
    return paths
