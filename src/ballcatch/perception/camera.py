"""Pinhole cameras in OpenCV's convention and the paper's converging stereo rig.

Camera frame (OpenCV): x right, y down, z along the optical axis. MuJoCo's camera frame is x
right, y up, looking along -z; `R_world_cam` here is OpenCV's, `mujoco_quat` converts.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from ballcatch.config import CameraConfig
from ballcatch.perception.sphere import sphere_ellipse

Array = NDArray[np.float64]

#: OpenCV camera axes expressed in MuJoCo's camera axes (x same, y and z flipped).
_CV_TO_MJ = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated camera.

    Attributes:
        name: camera name (also the MuJoCo camera's name).
        K: (3, 3) camera matrix, px.
        dist: OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]]):
            4, 5, 8, 12 or 14 of them, as ``cv2.calibrateCamera`` returns them.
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

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float)
        dist = np.asarray(self.dist, dtype=float).ravel()
        R = np.asarray(self.R_world_cam, dtype=float)
        p = np.asarray(self.p_world_cam, dtype=float).ravel()
        if K.shape != (3, 3) or K[0, 0] <= 0 or K[1, 1] <= 0 or not np.all(np.isfinite(K)):
            raise ValueError(f"{self.name}: K must be a finite 3x3 camera matrix, got {K.tolist()}")
        if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ValueError(f"{self.name}: dist must have 4, 5, 8, 12 or 14 finite values")
        if (
            R.shape != (3, 3)
            or not np.allclose(R.T @ R, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0
        ):
            raise ValueError(f"{self.name}: R_world_cam must be a rotation matrix")
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{self.name}: p_world_cam must be 3 finite numbers")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f"{self.name}: image size must be positive, got {self.width}x{self.height}"
            )
        # own read-only copies: what is derived from them is kept (has_distortion, a rig's
        # matrices)
        for name, value in (("K", K), ("dist", dist), ("R_world_cam", R), ("p_world_cam", p)):
            object.__setattr__(self, name, _frozen(value.copy()))

    @property
    def focal_length_px(self) -> float:
        return float(self.K[1, 1])

    @functools.cached_property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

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

    @functools.cached_property
    def _cv_pose(self) -> tuple[Array, Array]:
        """The rotation vector (3, 1) and translation (3,) m of the world in this camera, as
        `project` gives them to cv2.projectPoints (read-only)."""
        R_cam_world = self.R_world_cam.T
        rvec, _ = cv2.Rodrigues(R_cam_world)
        return _frozen(rvec), _frozen(-R_cam_world @ self.p_world_cam)

    def project(self, p_world: Array) -> Array:
        """Pixel coordinates (N, 2) of world points (N, 3) (OpenCV: pixel centres at integers)."""
        points = np.asarray(p_world, dtype=float).reshape(-1, 3)
        rvec, tvec = self._cv_pose
        pixels, _ = cv2.projectPoints(points, rvec, tvec, self.K, self.dist)
        return pixels.reshape(-1, 2)

    @functools.cached_property
    def _projection_terms(self) -> tuple[float, ...] | None:
        """What cv2.projectPoints projects with for `project`: the rotation it makes of the
        rotation vector (9, row-major), the translation (3), fx, fy, cx, cy; None for a camera
        with distortion."""
        if self.has_distortion:
            return None
        rvec, tvec = self._cv_pose
        R = cv2.Rodrigues(rvec)[0]
        K = self.K
        return (*R.ravel().tolist(), *tvec.tolist(), *(float(K[i]) for i in _FOCAL_CENTRE))

    def pixel(self, x: float, y: float, z: float) -> tuple[float, float]:
        """`project`'s pixel (u, v) of one world point (x, y, z) m: the same numbers.

        Without distortion this is cv2.projectPoints's arithmetic, in its order, on Python
        floats: its distortion terms with zero coefficients leave the normalised point as it
        is (a zero's sign aside, hence the ``+ 0.0``), where they are finite.
        """
        terms = self._projection_terms
        if terms is not None:
            r0, r1, r2, r3, r4, r5, r6, r7, r8, t0, t1, t2, fx, fy, cx, cy = terms
            xc = r0 * x + r1 * y + r2 * z + t0
            yc = r3 * x + r4 * y + r5 * z + t1
            zc = r6 * x + r7 * y + r8 * z + t2
            inverse = 1.0 / zc if zc else 1.0
            xc *= inverse
            yc *= inverse
            # r^6 must be finite: cv2's zero coefficient times an infinite power is NaN
            if xc * xc + yc * yc < 1e100:
                return (xc + 0.0) * fx + cx, (yc + 0.0) * fy + cy
        u, v = self.project(np.array([x, y, z]))[0].tolist()
        return u, v

    def sees_ball(self, p_world: Array, radius: float) -> Array:
        """Whether a ball of ``radius`` (m) at each point (N, 3) is wholly in the image, (N,).

        Uses the exact image ellipse of the sphere (`ballcatch.perception.sphere`), which off
        the optical axis is larger than the circle f r / depth; lens distortion is ignored.
        """
        points = np.asarray(p_world, dtype=float).reshape(-1, 3)
        seen = np.zeros(len(points), dtype=bool)
        for i, p_cam in enumerate(self.to_camera(points)):
            if p_cam[2] <= radius or p_cam @ p_cam <= radius**2:
                continue
            try:
                ellipse = sphere_ellipse(self.K, p_cam, radius)
            except np.linalg.LinAlgError:
                continue
            if not np.all(np.isfinite(ellipse.semi_axes)):
                continue  # the cone reaches behind the camera: not a closed ellipse
            a, b = ellipse.semi_axes
            c, s = np.cos(ellipse.angle), np.sin(ellipse.angle)
            half_width = np.sqrt((a * c) ** 2 + (b * s) ** 2)
            half_height = np.sqrt((a * s) ** 2 + (b * c) ** 2)
            u, v = ellipse.centre
            seen[i] = (
                u - half_width >= -0.5
                and u + half_width <= self.width - 0.5
                and v - half_height >= -0.5
                and v + half_height <= self.height - 0.5
            )
        return seen

    @functools.cached_property
    def _outline_terms(self) -> tuple[float, ...] | None:
        """What `sees_ball_at` needs: R_world_cam (9, row-major), p_world_cam (3), fx, fy, cx,
        cy; None if K has skew or a last row other than (0, 0, 1)."""
        K = self.K
        if K[0, 1] != 0.0 or K[1, 0] != 0.0 or K[2].tolist() != [0.0, 0.0, 1.0]:
            return None
        return (
            *self.R_world_cam.ravel().tolist(),
            *self.p_world_cam.tolist(),
            *(float(K[i]) for i in _FOCAL_CENTRE),
        )

    def sees_ball_at(self, x: float, y: float, z: float, radius: float) -> bool:
        """`sees_ball` of one point (x, y, z) m: the same answer.

        Decided from the outline's bounding box in closed form where every side is clear of
        the image's border by far more than the rounding of either computation (a ball more
        than two radii in front of the camera), else by `sees_ball`.
        """
        terms = self._outline_terms
        if terms is not None:
            r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz, fx, fy, cx, cy = terms
            dx, dy, dz = x - px, y - py, z - pz
            depth = dx * r02 + dy * r12 + dz * r22
            if depth > 2.0 * radius > 0.0:  # also excludes NaN
                box = outline_box(
                    dx * r00 + dy * r10 + dz * r20,
                    dx * r01 + dy * r11 + dz * r21,
                    depth,
                    radius,
                    (fx, fy, cx, cy),
                )
                verdict = _clear_verdict(box, self.width, self.height)
                if verdict is not None:
                    return verdict
        return bool(self.sees_ball(np.array([x, y, z]), radius)[0])

    def ideal_pixel(self, pixel: Array) -> Array:
        """`undistort_pixels` of one pixel (2,): (2,), ``pixel`` itself (or a view of it)
        without distortion."""
        if not self.has_distortion:
            if type(pixel) is np.ndarray and pixel.shape == (2,) and pixel.dtype == np.float64:
                return pixel
            return np.asarray(pixel, dtype=float).reshape(-1, 2)[0]
        return self.undistort_pixels(pixel)[0]

    def undistort_pixels(self, pixels: Array) -> Array:
        """Distorted pixel coordinates (N, 2) to ideal pinhole pixel coordinates (N, 2)."""
        points = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        if not self.has_distortion:
            return points.reshape(-1, 2).copy()
        # iterate to convergence: OpenCV's default 5 iterations leave pixels of error at the
        # corners of a wide-angle lens
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        undistorted = cv2.undistortPoints(
            points, self.K, self.dist, R=None, P=self.K, criteria=criteria
        )
        return undistorted.reshape(-1, 2)

    def mujoco_intrinsics(self) -> dict[str, list[float]]:
        """MuJoCo camera attributes that reproduce K exactly (no distortion: MuJoCo has none).

        MuJoCo places its principal point relative to the image centre, along its own axes;
        OpenCV counts pixel centres from 0, so the image centre is ((w - 1)/2, (h - 1)/2).
        The sensor size only scales focal and principal lengths; 12 um pixels are assumed.
        """
        if self.K[0, 1] != 0.0:
            raise ValueError(f"{self.name}: MuJoCo cameras cannot have skew (K[0, 1] != 0)")
        pixel = 12e-6
        return {
            "resolution": [self.width, self.height],
            "sensor_size": [self.width * pixel, self.height * pixel],
            "focal_pixel": [float(self.K[0, 0]), float(self.K[1, 1])],
            "principal_pixel": [
                (self.width - 1) / 2.0 - float(self.K[0, 2]),
                (self.height - 1) / 2.0 - float(self.K[1, 2]),
            ],
        }

    @property
    def mujoco_quat(self) -> Array:
        """(4,) w-x-y-z quaternion of the MuJoCo camera frame in the world."""
        quat = np.zeros(4)
        R_world_mjcam = self.R_world_cam @ _CV_TO_MJ
        mujoco.mju_mat2Quat(quat, R_world_mjcam.ravel())
        return quat


def _frozen(a: Array) -> Array:
    a.flags.writeable = False
    return a


#: K's fx, fy, cx, cy, as cv2.projectPoints reads them.
_FOCAL_CENTRE = ((0, 0), (1, 1), (0, 2), (1, 2))


def outline_box(
    x: float, y: float, z: float, radius: float, intrinsics: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Bounding box (u_min, u_max, v_min, v_max) px of the image outline of a sphere of
    ``radius`` at (x, y, z) m in camera coordinates, ``z > radius``, for a camera matrix
    without skew with ``intrinsics`` (fx, fy, cx, cy).

    A side of the box is a plane through the optical centre tangent to the sphere, ``x' = t z'``
    with ``t = (u - cx) / fx``: the sphere's distance from it is r, ``(x - t z)^2 = r^2 (1 +
    t^2)``, a quadratic in t (likewise for v).
    """
    fx, fy, cx, cy = intrinsics
    denominator = z * z - radius * radius
    sides = []
    for a, f, c in ((x, fx, cx), (y, fy, cy)):
        root = radius * math.sqrt(a * a + denominator)
        sides.append(f * ((a * z - root) / denominator) + c)
        sides.append(f * ((a * z + root) / denominator) + c)
    return sides[0], sides[1], sides[2], sides[3]


def _clear_verdict(box: tuple[float, float, float, float], width: int, height: int) -> bool | None:
    """Whether the outline's box (u_min, u_max, v_min, v_max) px lies in the image (its
    border: -0.5 and size - 0.5): False if a side is out by more than 1e-6 of its coordinate
    (+ 1 px), True if every side is in by more, else None (not certain). `sees_ball`'s ellipse
    and this box agree to about 5e-10 of the coordinate, even for the long outlines of balls
    far beside the optical axis."""
    u_min, u_max, v_min, v_max = box
    verdict: bool | None = True
    for margin, value in (
        (u_min + 0.5, u_min),
        (width - 0.5 - u_max, u_max),
        (v_min + 0.5, v_min),
        (height - 0.5 - v_max, v_max),
    ):
        if not abs(margin) > 1e-6 * (abs(value) + 1.0):  # also NaN
            verdict = None
        elif margin < 0.0:
            return False  # this side is surely out of the image
    return verdict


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


@dataclass(frozen=True)
class StereoRig:
    """Two calibrated cameras; camera 2 relative to camera 1 as OpenCV's ``stereoCalibrate``
    gives it: ``p_cam2 = R p_cam1 + T``.

    Attributes:
        camera1, camera2: the cameras, posed in the world frame.
        registered: whether the rig is registered in the world; if not, the "world" frame is
            camera 1's frame and positions are reported in it.
    """

    camera1: PinholeCamera
    camera2: PinholeCamera
    registered: bool = True

    def __iter__(self) -> Iterator[PinholeCamera]:
        return iter((self.camera1, self.camera2))

    def __getitem__(self, index: int) -> PinholeCamera:
        return (self.camera1, self.camera2)[index]

    def __len__(self) -> int:
        return 2

    # The derived matrices are computed once per rig (the tracker asks for them every frame)
    # and read-only: the cameras of a rig do not change.
    @functools.cached_property
    def R(self) -> Array:
        """(3, 3) rotation of camera 1's frame into camera 2's."""
        return _frozen(self.camera2.R_world_cam.T @ self.camera1.R_world_cam)

    @functools.cached_property
    def T(self) -> Array:
        """(3,) camera 1's optical centre in camera 2's frame, m (OpenCV's T)."""
        c1, c2 = self.camera1, self.camera2
        return _frozen(c2.R_world_cam.T @ (c1.p_world_cam - c2.p_world_cam))

    @property
    def baseline(self) -> float:
        """Distance between the optical centres, m."""
        return float(np.linalg.norm(self.T))

    @functools.cached_property
    def fundamental(self) -> Array:
        """(3, 3) fundamental matrix F with ``u2^T F u1 = 0`` for ideal (undistorted) pixels."""
        T = self.T
        T_cross = np.array([[0.0, -T[2], T[1]], [T[2], 0.0, -T[0]], [-T[1], T[0], 0.0]])
        K1_inv, K2_inv = np.linalg.inv(self.camera1.K), np.linalg.inv(self.camera2.K)
        return _frozen(K2_inv.T @ T_cross @ self.R @ K1_inv)

    @functools.cached_property
    def projections(self) -> tuple[Array, Array]:
        """The (3, 4) projection matrices of ideal pixels of camera 1 and camera 2 from camera
        1's frame: ``K1 [I | 0]`` and ``K2 [R | T]``."""
        P1 = self.camera1.K @ np.hstack([np.eye(3), np.zeros((3, 1))])
        P2 = self.camera2.K @ np.hstack([self.R, self.T.reshape(3, 1)])
        return _frozen(P1), _frozen(P2)

    @classmethod
    def from_relative(
        cls,
        camera1: PinholeCamera,
        K2: Array,
        dist2: Array,
        R: Array,
        T: Array,
        registered: bool = True,
    ) -> StereoRig:
        """Build camera 2 from its intrinsics and its pose relative to camera 1."""
        R = np.asarray(R, dtype=float)
        T = np.asarray(T, dtype=float).ravel()
        R_world_cam2 = camera1.R_world_cam @ R.T
        p_world_cam2 = camera1.p_world_cam - R_world_cam2 @ T
        camera2 = PinholeCamera(
            name="stereo2",
            K=K2,
            dist=dist2,
            width=camera1.width,
            height=camera1.height,
            R_world_cam=R_world_cam2,
            p_world_cam=p_world_cam2,
        )
        return cls(camera1, camera2, registered)


def stereo_rig(cfg: CameraConfig) -> StereoRig:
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
    return StereoRig(cameras[0], cameras[1])


def stereo_coverage(
    cameras: StereoRig,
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
