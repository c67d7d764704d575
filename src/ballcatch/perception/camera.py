"""Pinhole cameras in OpenCV's convention and the paper's converging stereo rig.

Camera frame (OpenCV): x right, y down, z along the optical axis. MuJoCo's camera frame is x
right, y up, looking along -z; `R_world_cam` here is OpenCV's, `mujoco_quat` converts.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from ballcatch.config import CameraConfig

Array = NDArray[np.float64]

#: OpenCV camera axes expressed in MuJoCo's camera axes (x same, y and z flipped).
_CV_TO_MJ = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated camera.

    Attributes:
        name: camera name (also the MuJoCo camera's name).
        K: (3, 3) camera matrix, px.
        dist: (5,) OpenCV distortion coefficients (k1, k2, p1, p2, k3).
        width, height: image size, px.
        R_world_cam: (3, 3) camera orientation in the world (OpenCV camera axes).
        p_world_cam: (3,) optical centre in the world, m.
    """

    name: str
    K: Array
    dist: Array
    width: int
    height: int
    R_world_cam: Array
    p_world_cam: Array

    @property
    def focal_length_px(self) -> float:
        return float(self.K[1, 1])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view, degrees."""
        return float(np.degrees(2.0 * np.arctan2(self.height / 2.0, self.K[1, 1])))

    @property
    def fovx_deg(self) -> float:
        """Horizontal field of view, degrees."""
        return float(np.degrees(2.0 * np.arctan2(self.width / 2.0, self.K[0, 0])))

    def to_camera(self, p_world: Array) -> Array:
        """World points (..., 3) in camera coordinates (..., 3), m."""
        return (np.asarray(p_world, dtype=float) - self.p_world_cam) @ self.R_world_cam

    def project(self, p_world: Array) -> Array:
        """Pixel coordinates (N, 2) of world points (N, 3) (OpenCV: pixel centres at integers)."""
        points = np.asarray(p_world, dtype=float).reshape(-1, 3)
        R_cam_world = self.R_world_cam.T
        rvec, _ = cv2.Rodrigues(R_cam_world)
        tvec = -R_cam_world @ self.p_world_cam
        pixels, _ = cv2.projectPoints(points, rvec, tvec, self.K, self.dist)
        return pixels.reshape(-1, 2)

    def sees_ball(self, p_world: Array, radius: float) -> Array:
        """Whether a ball of ``radius`` (m) at each point (N, 3) is wholly in the image, (N,)."""
        points = np.asarray(p_world, dtype=float).reshape(-1, 3)
        depth = self.to_camera(points)[:, 2]
        pixels = self.project(points)
        margin = self.focal_length_px * radius / np.maximum(depth, 1e-9)
        return (
            (depth > radius)
            & (pixels[:, 0] - margin >= -0.5)
            & (pixels[:, 0] + margin <= self.width - 0.5)
            & (pixels[:, 1] - margin >= -0.5)
            & (pixels[:, 1] + margin <= self.height - 0.5)
        )

    @property
    def mujoco_quat(self) -> Array:
        """(4,) w-x-y-z quaternion of the MuJoCo camera frame in the world."""
        quat = np.zeros(4)
        R_world_mjcam = self.R_world_cam @ _CV_TO_MJ
        mujoco.mju_mat2Quat(quat, R_world_mjcam.ravel())
        return quat


def look_at(p_world_cam: Array, target: Array, up: Array = (0.0, 0.0, 1.0)) -> Array:
    """OpenCV camera orientation R_world_cam (3, 3) looking from ``p_world_cam`` at ``target``."""
    z = np.asarray(target, dtype=float) - np.asarray(p_world_cam, dtype=float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def stereo_rig(cfg: CameraConfig) -> tuple[PinholeCamera, PinholeCamera]:
    """The two converging cameras of the paper (II-B), placed as the config says.

    The baseline is parallel to x at ``y = baseline_y``, centred on ``baseline_centre_x``, at
    height ``height_z``; both cameras look at ``fixation_point``. Camera 1 is the one at smaller
    x. The principal point is the image centre; there is no distortion.
    """
    f = cfg.focal_length_px
    K = np.array([[f, 0.0, (cfg.width - 1) / 2.0], [0.0, f, (cfg.height - 1) / 2.0], [0, 0, 1]])
    cameras = []
    for i, dx in enumerate((-0.5 * cfg.baseline, 0.5 * cfg.baseline), start=1):
        p = np.array([cfg.baseline_centre_x + dx, cfg.baseline_y, cfg.height_z])
        cameras.append(
            PinholeCamera(
                name=f"stereo{i}",
                K=K,
                dist=np.zeros(5),
                width=cfg.width,
                height=cfg.height,
                R_world_cam=look_at(p, cfg.fixation_point),
                p_world_cam=p,
            )
        )
    return cameras[0], cameras[1]


def stereo_coverage(
    cameras: tuple[PinholeCamera, PinholeCamera],
    radius: float,
    xs: Array,
    ys: Array,
    zs: Array,
) -> list[tuple[float, float, float | None, float | None]]:
    """Where both cameras see the whole ball: for each (x, y) of the grid, the lowest and highest
    z in ``zs`` (None, None if nowhere) at which a ball of ``radius`` is wholly in both images.

    Returns a list of ``(x, y, z_min, z_max)`` (m).
    """
    zs = np.asarray(zs, dtype=float)
    rows = []
    for y in ys:
        for x in xs:
            points = np.column_stack([np.full_like(zs, x), np.full_like(zs, y), zs])
            seen = cameras[0].sees_ball(points, radius) & cameras[1].sees_ball(points, radius)
            if seen.any():
                rows.append((float(x), float(y), float(zs[seen].min()), float(zs[seen].max())))
            else:
                rows.append((float(x), float(y), None, None))
    return rows
