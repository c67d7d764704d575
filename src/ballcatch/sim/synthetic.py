"""Synthetic camera images of the ball: a fast OpenCV/numpy stand-in for MuJoCo rendering.

Plant side (it reads the true ball state). `SyntheticImager` makes the RGB uint8 image one camera
of the rig would see, the ball in about 0.15 ms, the whole frame's sensor noise 3 ms more:

* **Ball.** Ray casting of the sphere through every pixel of its bounding box only, so the
  outline is the true perspective ellipse (`ballcatch.perception.sphere.sphere_ellipse`), bent by
  the lens distortion when the camera has one (pixel rays from ``cv2.undistortPoints``). Pixels
  near the outline are supersampled (``supersampling`` x ``supersampling`` rays); a ball whose box
  is small is supersampled whole. Shading copies the MuJoCo scene: ambient, a headlight along the
  optical axis, one directional light and a Blinn-Phong highlight, times the ball's orange albedo.
* **Motion blur.** With a velocity, the ball (``p_world_ball`` is its position at mid-exposure)
  is smeared along the segment its image travels over the exposure: by default a line kernel
  convolved with its layer, or sub-frames ray cast at most a pixel apart and averaged.
* **Background.** Static and cached: by default a procedural scene (sky gradient, checkered floor
  lit like MuJoCo's, cast once per pixel ray), or any image, e.g. the MuJoCo-rendered empty scene
  (`rendered_background`). Optional 2D clutter (shapes of colours far from the ball's hue) and 3D
  distractors of the ball's colour (boxes and cones on the floor, shared by both cameras of a rig)
  are painted into it once.
* **Noise.** Gaussian sensor noise, fresh every frame from the given generator, per channel,
  rounded to grey levels (a 256-entry quantile table: truncated at 2.89 std).
* **Drawn on demand.** `SyntheticImager.capture` composites the ball and fixes where the
  frame's noise lies in the generator's stream (one byte per channel value, in raster order);
  the `SyntheticImage` it returns draws the pixels that are read: the tracker's window alone
  costs the window (`ballcatch.sim.synthetic_kernels` jumps over the rest of the stream), and
  is exactly that window of the whole image, which `render` draws. The ball's ray casting is
  compiled for a camera without distortion, bit for bit the numpy reference (`_sphere_cast`).

Not modelled: occlusion of the ball by the arm, the plate or a distractor (the ball is always in
front), its shadow and reflection, the texture of a real basketball. Randomness only ever comes
from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Annotated, ClassVar, Literal

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from ballcatch.config import (
    Bool,
    Choice,
    ConfigModel,
    Float,
    Int,
    Items,
    invalid,
)
from ballcatch.perception.camera import PinholeCamera
from ballcatch.sim import synthetic_kernels
from ballcatch.sim.render import render_camera
from ballcatch.sim.world import BALL_BODY, World

Array = NDArray[np.float64]
Image = NDArray[np.uint8]

__all__ = [
    "Prop",
    "SyntheticImage",
    "SyntheticImageConfig",
    "SyntheticImager",
    "procedural_background",
    "random_props",
    "rendered_background",
    "stereo_imagers",
]

#: The MuJoCo scene's colours and lights (sim/world.py and the robot's scene.xml).
MUJOCO_BALL_RGB = (0.85, 0.35, 0.08)
_SKY_TOP = np.array([0.55, 0.65, 0.75])
_SKY_BOTTOM = np.array([0.1, 0.1, 0.15])
_FLOOR_RGB = (np.array([0.32, 0.34, 0.36]), np.array([0.26, 0.28, 0.30]))
_FLOOR_MARK = np.array([0.8, 0.8, 0.8])
_FLOOR_CHECK = 0.1  # m, side of a floor check
_FLOOR_TILE = 0.2  # m, marked lines between tiles of 2 x 2 checks
_HAZE = np.array([0.8, 0.8, 0.8])  # towards the horizon the floor fades into a light haze

#: Rim samples used to bound the ball's image, and their cosines and sines.
_RIM_SAMPLES = 64
_RIM_COS = np.cos(2.0 * np.pi * np.arange(_RIM_SAMPLES) / _RIM_SAMPLES)
_RIM_SIN = np.sin(2.0 * np.pi * np.arange(_RIM_SAMPLES) / _RIM_SAMPLES)
#: Boxes up to this many pixels are supersampled whole.
_SMALL_BOX_PX = 1024
_NO_SPECULAR = np.zeros(0)
_ZERO3 = np.zeros(3)


_Level = Annotated[Float, Field(ge=0.0, le=1.0)]


class SyntheticImageConfig(ConfigModel):
    """How the synthetic images are made. Lights are in the world frame. Change fields with
    `ballcatch.config.replace`."""

    _section: ClassVar[str] = "synthetic"

    noise_std: Float = Field(
        2.0, ge=0.0, description="sensor noise std, grey levels (of 255); 0 for noise-free images"
    )
    exposure: Float = Field(0.002, ge=0.0, description="exposure time, s")
    motion_blur: Bool = Field(
        True, description="draw the ball smeared over the exposure when a velocity is given"
    )
    blur_method: Annotated[Literal["kernel", "subframes"], Choice] = Field(
        "kernel",
        description="kernel: the ball at mid-exposure convolved with the segment its image "
        "centre travels over the exposure (fast); subframes: the ball ray cast at sub-frames "
        "spread over the exposure and averaged (also follows its change of size). The kernel "
        "needs both ends of the exposure in front of the camera, else sub-frames",
    )
    blur_step_px: Float = Field(
        1.0, gt=0.0, description="largest image travel of the ball between two blur sub-frames, px"
    )
    max_blur_subframes: Int = Field(
        32, ge=1, description="most sub-frames averaged for motion blur"
    )
    supersampling: Int = Field(
        4, ge=1, description="rays per pixel side on the ball's outline (4: 16 rays)"
    )
    n_clutter: Int = Field(
        0, ge=0, description="number of 2D shapes of other colours painted into the background"
    )
    n_distractors: Int = Field(
        0, ge=0, description="number of ball-coloured boxes and cones on the floor"
    )
    distractor_region: Annotated[tuple[Float, Float, Float, Float], Items(4)] = Field(
        (-1.0, 2.0, -1.5, 2.0),
        description="(x_min, x_max, y_min, y_max) of the floor where distractors stand, m",
    )
    distractor_hue_jitter: Float = Field(
        0.01,
        ge=0.0,
        description="largest hue change of a distractor from the ball's albedo, fraction of the "
        "hue circle",
    )
    albedo: Annotated[tuple[_Level, _Level, _Level], Items(3)] = Field(
        MUJOCO_BALL_RGB, description="the ball's RGB albedo, each in [0, 1] (MuJoCo's ball rgba)"
    )
    ambient: Float = Field(0.3, ge=0.0, description="ambient light (MuJoCo headlight ambient)")
    headlight_diffuse: Float = Field(
        0.6, ge=0.0, description="diffuse light along the camera's optical axis"
    )
    light_direction: Annotated[tuple[Float, Float, Float], Items(3)] = Field(
        (0.0, -0.3, -1.0),
        description="direction in which the scene's directional light travels, world frame",
    )
    light_diffuse: Float = Field(0.7, ge=0.0, description="its diffuse intensity")
    specular: Float = Field(
        0.15, ge=0.0, description="its specular intensity times the ball's specularity"
    )
    shininess: Float = Field(64.0, gt=0.0, description="Blinn-Phong exponent")

    @model_validator(mode="after")
    def _consistent(self) -> SyntheticImageConfig:
        if math.hypot(*self.light_direction) == 0.0:
            invalid("must not be zero", "light_direction")
        x0, x1, y0, y1 = self.distractor_region
        if not (x0 < x1 and y0 < y1):
            invalid("need x_min < x_max and y_min < y_max", "distractor_region")
        return self


@dataclass(frozen=True)
class Prop:
    """A static distractor standing on the floor, world frame.

    Attributes:
        kind: ``"box"`` or ``"cone"``.
        base: (3,) centre of its base, m.
        size: (3,) half extents along its own x, y and the height (box) or base radius, base
            radius and height (cone), m.
        yaw: rotation about the vertical, rad.
        albedo: (3,) RGB albedo in [0, 1].
    """

    kind: str
    base: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float
    albedo: tuple[float, float, float]

    def faces(self) -> list[tuple[Array, Array]]:
        """The prop's faces as (vertices (n, 3), outward normal (3,)), world frame, m."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        base = np.asarray(self.base, dtype=float)
        a, b, h = self.size
        faces: list[tuple[Array, Array]] = []
        if self.kind == "box":
            corners = np.array([[x, y, z] for z in (0.0, h) for y in (-b, b) for x in (-a, a)])
            quads = {  # corner indices (x fastest, then y, then z), outward local normal
                (0, 1, 3, 2): (0.0, 0.0, -1.0),
                (4, 5, 7, 6): (0.0, 0.0, 1.0),
                (0, 1, 5, 4): (0.0, -1.0, 0.0),
                (2, 3, 7, 6): (0.0, 1.0, 0.0),
                (0, 2, 6, 4): (-1.0, 0.0, 0.0),
                (1, 3, 7, 5): (1.0, 0.0, 0.0),
            }
            for idx, normal in quads.items():
                faces.append((corners[list(idx)] @ R.T + base, R @ np.array(normal)))
        elif self.kind == "cone":
            n = 24
            phi = 2.0 * np.pi * np.arange(n + 1) / n
            rim = np.column_stack([a * np.cos(phi), b * np.sin(phi), np.zeros(n + 1)])
            apex = np.array([0.0, 0.0, h])
            for i in range(n):
                tri = np.array([rim[i], rim[i + 1], apex])
                normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
                faces.append((tri @ R.T + base, R @ (normal / np.linalg.norm(normal))))
        else:
            raise ValueError(f"Prop.kind: must be box or cone, got {self.kind!r}")
        return faces


def _unit(v: Array) -> Array:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _hue_shifted(rgb: tuple[float, float, float], shift: float) -> tuple[float, float, float]:
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    r, g, b = colorsys.hsv_to_rgb((h + shift) % 1.0, s, v)
    return (r, g, b)


def random_props(config: SyntheticImageConfig, rng: np.random.Generator) -> list[Prop]:
    """``config.n_distractors`` ball-coloured boxes and cones at random on the floor region,
    kept 0.5 m clear of the robot's base."""
    props: list[Prop] = []
    x0, x1, y0, y1 = config.distractor_region
    while len(props) < config.n_distractors:
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if math.hypot(x, y) < 0.5:
            continue
        kind = "box" if rng.random() < 0.5 else "cone"
        if kind == "box":
            size = (rng.uniform(0.04, 0.12), rng.uniform(0.04, 0.12), rng.uniform(0.08, 0.25))
        else:
            radius = rng.uniform(0.05, 0.12)
            size = (radius, radius, rng.uniform(0.12, 0.3))
        jitter = config.distractor_hue_jitter
        albedo = _hue_shifted(config.albedo, rng.uniform(-jitter, jitter))
        brightness = rng.uniform(0.85, 1.1)
        albedo = tuple(float(min(1.0, c * brightness)) for c in albedo)
        props.append(Prop(kind, (x, y, 0.0), size, float(rng.uniform(0, np.pi)), albedo))
    return props


class _Rays:
    """Pixel rays of a camera, camera frame, unnormalised with z = 1."""

    def __init__(self, camera: PinholeCamera):
        self.camera = camera
        self.distorted = bool(np.any(np.asarray(camera.dist) != 0.0))
        self.K_inv = np.linalg.inv(camera.K)
        self._map: NDArray[np.float32] | None = None

    @property
    def map(self) -> NDArray[np.float32]:
        """(H, W, 2) normalised image coordinates of every pixel centre (built once)."""
        if self._map is None:
            cam = self.camera
            u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
            if self.distorted:
                pixels = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
                criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
                # to convergence: the default is a fixed 5 iterations, loose in the corners
                xy = cv2.undistortPoints(
                    pixels.reshape(-1, 1, 2), cam.K, cam.dist, None, None, None, criteria
                ).reshape(cam.height, cam.width, 2)
            else:
                Ki = self.K_inv
                x = Ki[0, 0] * u + Ki[0, 1] * v + Ki[0, 2]
                y = Ki[1, 1] * v + Ki[1, 2]
                xy = np.stack([x, y], axis=-1)
            self._map = xy.astype(np.float32)
        return self._map

    def at(
        self, u: Array, v: Array, iu: Array | None = None, iv: Array | None = None
    ) -> tuple[Array, Array]:
        """Normalised coordinates (x, y) of the pixel points (u, v), each shaped like u.

        Without distortion they are exact. With distortion they are interpolated to first order
        from the map at the integer pixels (iu, iv) the points belong to (default: rounded).
        """
        if not self.distorted:
            Ki = self.K_inv
            return Ki[0, 0] * u + Ki[0, 1] * v + Ki[0, 2], Ki[1, 1] * v + Ki[1, 2]
        cam, m = self.camera, self.map
        iu = np.clip(np.rint(u).astype(int) if iu is None else iu, 0, cam.width - 1)
        iv = np.clip(np.rint(v).astype(int) if iv is None else iv, 0, cam.height - 1)
        xy = m[iv, iu].astype(np.float64)
        du, dv = u - iu, v - iv
        if np.any(du != 0.0) or np.any(dv != 0.0):
            ul, ur = np.maximum(iu - 1, 0), np.minimum(iu + 1, cam.width - 1)
            vl, vr = np.maximum(iv - 1, 0), np.minimum(iv + 1, cam.height - 1)
            d_du = (m[iv, ur] - m[iv, ul]) / np.maximum(ur - ul, 1)[..., None]
            d_dv = (m[vr, iu] - m[vl, iu]) / np.maximum(vr - vl, 1)[..., None]
            xy += d_du * du[..., None] + d_dv * dv[..., None]
        return xy[..., 0], xy[..., 1]


def procedural_background(camera: PinholeCamera, rays: _Rays | None = None) -> Image:
    """A plausible empty scene (H, W, 3) RGB uint8: MuJoCo's gradient sky and checkered floor at
    z = 0, lit by the default scene's lights, cast through every pixel once."""
    rays = rays or _Rays(camera)
    xy = rays.map.astype(np.float64)
    d_cam = np.concatenate([xy, np.ones((*xy.shape[:2], 1))], axis=-1)
    d = d_cam @ camera.R_world_cam.T  # world directions
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    dz = d[..., 2]
    # sky: gradient by elevation, light at the zenith, dark at the nadir (MuJoCo's skybox)
    t = (0.5 * (1.0 + dz))[..., None]
    image = _SKY_BOTTOM + (_SKY_TOP - _SKY_BOTTOM) * t
    floor = dz < -1e-6
    if np.any(floor):
        h = camera.p_world_cam[2]
        dist = h / -dz[floor]
        p = camera.p_world_cam[:2] + d[floor][:, :2] * dist[:, None]
        # footprint of a pixel on the floor, m: what the pattern is averaged over (no aliasing)
        footprint = dist / (camera.focal_length_px * np.maximum(-dz[floor], 0.05))
        parity = (np.floor(p[:, 0] / _FLOOR_CHECK) + np.floor(p[:, 1] / _FLOOR_CHECK)) % 2
        colour = np.where(parity[:, None] == 0, _FLOOR_RGB[0], _FLOOR_RGB[1])
        fade = np.clip(footprint / _FLOOR_CHECK - 0.25, 0.0, 1.0)[:, None]
        colour = colour * (1.0 - fade) + 0.5 * (_FLOOR_RGB[0] + _FLOOR_RGB[1]) * fade
        # thin marked lines on the tile edges, as wide as the footprint with the contrast of
        # their width over it
        to_line = np.abs((p / _FLOOR_TILE + 0.5) % 1.0 - 0.5) * _FLOOR_TILE  # m
        width = 0.002  # m
        near = (to_line < 0.5 * np.maximum(width, footprint)[:, None]).any(axis=1)
        alpha = (near * np.minimum(1.0, width / footprint))[:, None]
        colour = colour * (1.0 - alpha) + _FLOOR_MARK * alpha
        light = _unit([0.0, -0.3, -1.0])
        forward = camera.R_world_cam[:, 2]
        shade = 0.3 + 0.6 * max(0.0, -forward[2]) + 0.7 * max(0.0, -light[2])
        colour = colour * shade
        haze = (1.0 - np.exp(-dist / 30.0))[:, None]
        image[floor] = colour * (1.0 - haze) + _HAZE * haze
    return np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)


#: Procedural backgrounds by camera geometry: they cost a few hundred ms each to cast.
_BACKGROUNDS: dict[bytes, Image] = {}
_BACKGROUNDS_KEPT = 8


def _cached_background(camera: PinholeCamera, rays: _Rays) -> Image:
    """`procedural_background`, computed once per camera geometry (read-only)."""
    parts = (camera.K, camera.dist, camera.R_world_cam, camera.p_world_cam)
    key = np.array([camera.width, camera.height], dtype=float).tobytes() + b"".join(
        np.ascontiguousarray(a, dtype=float).tobytes() for a in parts
    )
    if key not in _BACKGROUNDS:
        if len(_BACKGROUNDS) >= _BACKGROUNDS_KEPT:
            del _BACKGROUNDS[next(iter(_BACKGROUNDS))]
        image = procedural_background(camera, rays)
        image.flags.writeable = False
        _BACKGROUNDS[key] = image
    return _BACKGROUNDS[key]


def rendered_background(world: World, camera_name: str, width: int, height: int) -> Image:
    """The MuJoCo-rendered scene without the ball (H, W, 3) RGB uint8, for a `SyntheticImager`.

    The ball is moved behind the camera for the render and put back afterwards; the robot stays
    in its current pose (the background is static: it will not follow the arm).
    """
    data = world.data
    qpos, qvel, time = data.qpos.copy(), data.qvel.copy(), data.time
    cam = data.camera(camera_name)
    behind = cam.xpos + 20.0 * cam.xmat.reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
    data.joint(BALL_BODY).qpos[:3] = behind
    mujoco.mj_forward(world.model, data)
    try:
        return render_camera(world, camera_name, width, height)
    finally:
        data.qpos[:], data.qvel[:], data.time = qpos, qvel, time
        mujoco.mj_forward(world.model, data)


def _cross(a, b) -> tuple[float, float, float]:
    """np.cross of two 3-vectors (sequences of floats), the same operations on floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _shade_rgb(
    normal_cam: Array,
    view_cam: Array,
    config: SyntheticImageConfig,
    light_cam: Array,
    albedo: Array,
) -> Array:
    """Lambert + ambient + headlight + Blinn-Phong colour (..., 3) in [0, 1]."""
    n_dot_l = np.maximum(normal_cam @ light_cam, 0.0)
    head = np.maximum(-normal_cam[..., 2], 0.0)
    diffuse = config.ambient + config.headlight_diffuse * head + config.light_diffuse * n_dot_l
    rgb = diffuse[..., None] * albedo
    if config.specular > 0.0:
        half = light_cam + view_cam
        half /= np.maximum(np.linalg.norm(half, axis=-1, keepdims=True), 1e-12)
        n_dot_h = np.maximum(np.sum(normal_cam * half, axis=-1), 0.0)
        rgb = rgb + (config.specular * n_dot_h**config.shininess)[..., None]
    return np.minimum(rgb, 1.0)


def _noise_tables(std: float) -> tuple[Image, Image]:
    """Lookup tables byte -> positive part, negative part of round(std * z) at the byte's
    quantile of the standard normal distribution."""
    normal = NormalDist()
    values = np.array([round(std * normal.inv_cdf((k + 0.5) / 256.0)) for k in range(256)])
    values = np.clip(values, -255, 255)
    return np.maximum(values, 0).astype(np.uint8), np.maximum(-values, 0).astype(np.uint8)


def _line_kernel(travel: Array) -> NDArray[np.float32]:
    """Normalised (2 ky + 1, 2 kx + 1) kernel of a segment ``travel`` (2,) px long centred on the
    kernel's centre: points every 0.1 px along it, splatted bilinearly."""
    dx, dy = float(travel[0]), float(travel[1])
    kx, ky = math.ceil(abs(dx) / 2.0) + 1, math.ceil(abs(dy) / 2.0) + 1
    n = max(2, math.ceil(math.hypot(dx, dy) * 10.0) + 1)
    kernel = synthetic_kernels.line_kernel_splat(dx, dy, kx, ky, n)
    return (kernel / kernel.sum()).astype(np.float32)


#: Ball centres (m) over the catch region and throw corridor (x 0.2..0.8, y -0.3..2.4,
#: z 0.4..2.0), whole in both images of the default rig and not behind the arm: where the
#: synthetic images are validated against MuJoCo's (tests and benchmarks/synthetic_validation.py).
VALIDATION_POSITIONS = (
    (0.2, -0.3, 1.6),
    (0.8, -0.3, 1.0),
    (0.5, 0.3, 0.6),
    (0.2, 0.6, 1.9),
    (0.8, 0.9, 0.4),
    (0.35, 1.2, 1.4),
    (0.65, 1.5, 0.8),
    (0.2, 1.9, 2.0),
    (0.8, 2.1, 1.2),
    (0.5, 2.4, 0.5),
)


class SyntheticImager:
    """Synthetic images of the ball for one camera.

    Args:
        camera: the camera (intrinsics, distortion, pose).
        radius: ball radius, m.
        config: how the images are made.
        rng: the only source of randomness: clutter and distractors at construction, sensor noise
            at every `render`.
        background: (H, W, 3) RGB uint8 static background; default `procedural_background`.
            Clutter and distractors are painted onto a copy.
        props: the distractors; default ``random_props(config, rng)``. Pass the same list to the
            imagers of both cameras so that they see the same objects (`stereo_imagers` does).
    """

    def __init__(
        self,
        camera: PinholeCamera,
        radius: float,
        config: SyntheticImageConfig,
        rng: np.random.Generator,
        *,
        background: Image | None = None,
        props: list[Prop] | None = None,
    ):
        if radius <= 0.0:
            raise ValueError(f"radius: must be > 0, got {radius}")
        self.camera = camera
        self.radius = float(radius)
        self.config = config
        self.rng = rng
        self._rays = _Rays(camera)
        self._R_cam_world = camera.R_world_cam.T
        self._light_cam = self._R_cam_world @ -_unit(config.light_direction)
        self._albedo = np.asarray(config.albedo, dtype=float)
        Ki = self._rays.K_inv
        self._kinv = np.array([Ki[0, 0], Ki[0, 1], Ki[0, 2], Ki[1, 1], Ki[1, 2]])
        s = config.supersampling
        self._sub = (np.arange(s) + 0.5) / s - 0.5  # sub-pixel offsets
        self._noise_pos, self._noise_neg = _noise_tables(config.noise_std)
        self._noise_table = synthetic_kernels.noise_table(self._noise_pos, self._noise_neg)
        self._jump: tuple[tuple[int, int], tuple[int, int]] | None = None  # a frame's noise
        shape = (camera.height, camera.width, 3)
        if background is None:
            background = _cached_background(camera, self._rays)
        elif background.shape != shape or background.dtype != np.uint8:
            raise ValueError(
                f"background: expected uint8 {shape}, got {background.dtype} {background.shape}"
            )
        self.props = random_props(config, rng) if props is None else list(props)
        self.background = self._decorate(background.copy())
        self.background.flags.writeable = False

    # ---- public ----------------------------------------------------------------------------
    def capture(self, p_world_ball: Array, v_world_ball: Array | None = None) -> SyntheticImage:
        """The camera image of the ball centred at ``p_world_ball`` (3,) m at mid-exposure,
        moving at ``v_world_ball`` (3,) m/s (None: no motion blur), drawn on demand: the
        ball is composited now and the frame's noise taken from the generator now (its state
        moves on as `render`'s would), the pixels when they are read (`SyntheticImage`)."""
        layer = self.ball_layer(p_world_ball, v_world_ball)
        patch = None
        if layer is not None:
            (x0, y0), coverage, premultiplied = layer
            h, w = coverage.shape
            under = self.background[y0 : y0 + h, x0 : x0 + w]
            patch = (x0, y0, synthetic_kernels.composite(under, coverage, premultiplied))
        noise = None
        if self.config.noise_std > 0.0:
            noise = self._take_noise()
        return SyntheticImage(self, patch, noise)

    def render(self, p_world_ball: Array, v_world_ball: Array | None = None) -> Image:
        """The camera image (H, W, 3) RGB uint8 of the ball centred at ``p_world_ball`` (3,) m at
        mid-exposure, moving at ``v_world_ball`` (3,) m/s (None: no motion blur): `capture`'s
        image, drawn whole (a new, writeable array)."""
        return self.capture(p_world_ball, v_world_ball).draw()

    def ball_layer(
        self, p_world_ball: Array, v_world_ball: Array | None = None
    ) -> tuple[tuple[int, int], NDArray[np.float32], NDArray[np.float32]] | None:
        """The ball alone: ``((x0, y0), coverage (h, w), premultiplied RGB (h, w, 3))`` of the
        image box whose top-left pixel is (x0, y0), values in [0, 1]; None if not visible."""
        p = np.asarray(p_world_ball, dtype=float)
        centres = [p]
        cfg = self.config
        if v_world_ball is not None and cfg.motion_blur and cfg.exposure > 0.0:
            v = np.asarray(v_world_ball, dtype=float)
            ends = np.array([p - 0.5 * cfg.exposure * v, p + 0.5 * cfg.exposure * v])
            in_front = bool(np.all(self.camera.to_camera(ends)[:, 2] > self.radius))
            if cfg.blur_method == "kernel" and in_front:
                uv = self.camera.project(ends)
                return self._kernel_blurred(p, uv[1] - uv[0])
            n = self._n_subframes(p, v)
            if n > 1:
                offsets = ((np.arange(n) + 0.5) / n - 0.5) * cfg.exposure
                centres = [p + v * dt for dt in offsets]
        layers = [lay for c in centres if (lay := self._sphere(self.camera.to_camera(c)))]
        if not layers:
            return None
        if len(centres) == 1:
            return layers[0]
        x0 = min(lay[0][0] for lay in layers)
        y0 = min(lay[0][1] for lay in layers)
        x1 = max(lay[0][0] + lay[1].shape[1] for lay in layers)
        y1 = max(lay[0][1] + lay[1].shape[0] for lay in layers)
        coverage = np.zeros((y1 - y0, x1 - x0), np.float32)
        premultiplied = np.zeros((y1 - y0, x1 - x0, 3), np.float32)
        for (bx, by), cov, pre in layers:
            h, w = cov.shape
            coverage[by - y0 : by - y0 + h, bx - x0 : bx - x0 + w] += cov
            premultiplied[by - y0 : by - y0 + h, bx - x0 : bx - x0 + w] += pre
        scale = np.float32(1.0 / len(centres))
        return (x0, y0), coverage * scale, premultiplied * scale

    # ---- the ball ----------------------------------------------------------------------------
    def _kernel_blurred(
        self, p: Array, travel: Array
    ) -> tuple[tuple[int, int], NDArray[np.float32], NDArray[np.float32]] | None:
        """The ball at p convolved with the segment ``travel`` (2,) px of its image over the
        exposure, centred on it."""
        kernel = _line_kernel(travel)
        ky, kx = (kernel.shape[0] - 1) // 2, (kernel.shape[1] - 1) // 2
        c = self.camera.to_camera(p)
        box = self._box(c, pad=(kx, ky))
        if box is None:
            return None
        x0, y0 = box[0], box[1]
        if self._rays.distorted:
            layer = self._sphere_cast(c, box)
            if layer is None:
                return None
            _, coverage, premultiplied = layer
            h, w = coverage.shape
            stack = np.zeros((h + 2 * ky, w + 2 * kx, 4), np.float32)
            stack[ky : ky + h, kx : kx + w, 0] = coverage
            stack[ky : ky + h, kx : kx + w, 1:] = premultiplied
        else:  # the layer cast straight into its margin
            stack = self._sphere_compiled(c, box, margin=(kx, ky))
            if stack is None:
                return None
        stack = cv2.filter2D(stack, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        x0, y0 = x0 - kx, y0 - ky  # top-left of the stack; crop it to the image
        cx0, cy0 = max(0, -x0), max(0, -y0)
        cx1 = min(stack.shape[1], self.camera.width - x0)
        cy1 = min(stack.shape[0], self.camera.height - y0)
        if cx1 <= cx0 or cy1 <= cy0:
            return None
        stack = stack[cy0:cy1, cx0:cx1]
        if not stack[..., 0].any():
            return None
        return (x0 + cx0, y0 + cy0), stack[..., 0], stack[..., 1:]

    def _n_subframes(self, p: Array, v: Array) -> int:
        """Sub-frames so that the ball's image moves at most ``blur_step_px`` between two."""
        cfg = self.config
        ends = np.array([p - 0.5 * cfg.exposure * v, p + 0.5 * cfg.exposure * v])
        depth = self.camera.to_camera(ends)[:, 2]
        if np.any(depth <= self.radius):
            return cfg.max_blur_subframes
        uv = self.camera.project(ends)
        f = self.camera.focal_length_px
        travel = np.linalg.norm(uv[1] - uv[0]) + f * self.radius * abs(1 / depth[1] - 1 / depth[0])
        return int(min(cfg.max_blur_subframes, max(1, math.ceil(travel / cfg.blur_step_px))))

    def _box(self, c: Array, pad: tuple[int, int] = (0, 0)) -> tuple[int, int, int, int] | None:
        """Pixel box [x0, x1) x [y0, y1) holding the image of the sphere at c (camera frame),
        clipped to the image grown by ``pad`` (x, y) px on each side."""
        cam, r = self.camera, self.radius
        d2 = float(c @ c)
        if d2 <= r * r or c[2] + r <= 0.0:
            return None  # camera inside the ball, or ball wholly behind the camera
        # the rim: circle of the points where the viewing rays touch the sphere
        d = math.sqrt(d2)
        axis = (c / d).tolist()
        e1 = np.array(_cross(axis, (1.0, 0.0, 0.0) if abs(axis[0]) < 0.9 else (0.0, 1.0, 0.0)))
        e1 /= np.linalg.norm(e1)
        e2 = np.array(_cross(axis, e1.tolist()))
        rho = r * math.sqrt(d2 - r * r) / d
        rim = c * (1.0 - r * r / d2) + rho * (_RIM_COS[:, None] * e1 + _RIM_SIN[:, None] * e2)
        if rim[:, 2].min() <= 1e-3 * d:
            # the outline is unbounded: cast everything
            x0, y0, x1, y1 = -pad[0], -pad[1], cam.width + pad[0], cam.height + pad[1]
        else:
            uv, _ = cv2.projectPoints(rim, _ZERO3, _ZERO3, cam.K, cam.dist)
            uv = uv.reshape(-1, 2)
            lo, hi = uv.min(axis=0).tolist(), uv.max(axis=0).tolist()
            if not all(math.isfinite(x) for x in (*lo, *hi)):
                return None
            margin = 2.0
            x0 = max(-pad[0], math.floor(lo[0] - margin))
            y0 = max(-pad[1], math.floor(lo[1] - margin))
            x1 = min(cam.width + pad[0], math.ceil(hi[0] + margin) + 1)
            y1 = min(cam.height + pad[1], math.ceil(hi[1] + margin) + 1)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def _cast(self, x: Array, y: Array, c: Array) -> tuple[NDArray[np.bool_], Array]:
        """Rays (x, y, 1) of the camera frame against the sphere at c: which hit it, (...), and
        the shaded colour of the hits (n_hits, 3) in [0, 1]."""
        cfg, r = self.config, self.radius
        a = x * x + y * y + 1.0
        b = x * c[0] + y * c[1] + c[2]
        disc = b * b - a * (float(c @ c) - r * r)
        hit = (disc >= 0.0) & (b > 0.0)
        if not hit.any():
            return hit, np.zeros((0, 3))
        x, y, a, b, disc = x[hit], y[hit], a[hit], b[hit], disc[hit]
        t = (b - np.sqrt(disc)) / a  # hit point t (x, y, 1)
        nx, ny, nz = (t * x - c[0]) / r, (t * y - c[1]) / r, (t - c[2]) / r
        lx, ly, lz = self._light_cam
        diffuse = (
            cfg.ambient
            + cfg.headlight_diffuse * np.maximum(-nz, 0.0)
            + cfg.light_diffuse * np.maximum(nx * lx + ny * ly + nz * lz, 0.0)
        )
        rgb = diffuse[:, None] * self._albedo
        if cfg.specular > 0.0:
            inv = 1.0 / np.sqrt(a)  # view direction: -(x, y, 1) / sqrt(a)
            hx, hy, hz = lx - x * inv, ly - y * inv, lz - inv
            n_dot_h = (nx * hx + ny * hy + nz * hz) / np.sqrt(hx * hx + hy * hy + hz * hz)
            rgb += (cfg.specular * np.maximum(n_dot_h, 0.0) ** cfg.shininess)[:, None]
        return hit, np.minimum(rgb, 1.0)

    def _sphere(
        self, c: Array, pad: tuple[int, int] = (0, 0)
    ) -> tuple[tuple[int, int], NDArray[np.float32], NDArray[np.float32]] | None:
        """The sphere at c (camera frame) alone, as `ball_layer`; the box may reach ``pad`` px
        beyond the image."""
        box = self._box(c, pad)
        if box is None:
            return None
        if self._rays.distorted:
            return self._sphere_cast(c, box)
        layer = self._sphere_compiled(c, box)
        return None if layer is None else ((box[0], box[1]), layer[..., 0], layer[..., 1:])

    def _sphere_compiled(
        self, c: Array, box: tuple[int, int, int, int], margin: tuple[int, int] = (0, 0)
    ) -> NDArray[np.float32] | None:
        """`_sphere_cast` for a camera without distortion, compiled: the same rays and the
        same arithmetic (`ballcatch.sim.synthetic_kernels`), so the same bits, a few times
        faster; only the specular power is numpy's. Returns the layer as one (h, w, 4) array
        (coverage, then premultiplied colour), grown by ``margin`` (x, y) zeros on each side;
        None where `_sphere_cast` gives None."""
        x0, y0, x1, y1 = box
        h, w = y1 - y0, x1 - x0
        q = float(c @ c) - self.radius * self.radius
        if h * w <= _SMALL_BOX_PX:
            mask = band = np.ones((h, w), np.uint8)  # small: supersample the whole box
        else:
            mask, band, any_hit = synthetic_kernels.sphere_hits(x0, y0, h, w, self._kinv, c, q)
            if not any_hit:
                return None  # a large box without a pixel centre on the ball: off the image
        cfg = self.config
        hit, diffuse, n_dot_h = synthetic_kernels.sphere_rays(
            mask, band, x0, y0, self._kinv, self._sub, c, q, self.radius, self._light_cam,
            cfg.ambient, cfg.headlight_diffuse, cfg.light_diffuse,
        )  # fmt: skip
        specular = _NO_SPECULAR
        if cfg.specular > 0.0:  # of the hits
            specular = cfg.specular * np.maximum(n_dot_h, 0.0) ** cfg.shininess
        layer, covered = synthetic_kernels.sphere_layer(
            mask, band, hit, diffuse, specular, self._albedo, self._sub.size**2, *margin
        )
        return layer if covered else None

    def _sphere_cast(
        self, c: Array, box: tuple[int, int, int, int]
    ) -> tuple[tuple[int, int], NDArray[np.float32], NDArray[np.float32]] | None:
        """`_sphere` in numpy, for any camera: the reference of `_sphere_compiled`."""
        x0, y0, x1, y1 = box
        u, v = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
        coverage = np.zeros(u.shape, np.float32)
        premultiplied = np.zeros((*u.shape, 3), np.float32)
        if (x1 - x0) * (y1 - y0) <= _SMALL_BOX_PX:
            band = np.ones(u.shape, bool)  # small: supersample the whole box
        else:
            hit, rgb = self._cast(*self._rays.at(u, v), c)
            if not hit.any():
                return None  # a large box without a pixel centre on the ball: off the image
            mask = hit.astype(np.uint8)
            kernel = np.ones((3, 3), np.uint8)
            band = cv2.dilate(mask, kernel) != cv2.erode(mask, kernel)
            inner = ~band[hit]
            coverage[hit] = inner
            premultiplied[hit] = rgb * inner[:, None]
        bu, bv = u[band], v[band]
        s, n_sub = self._sub, self._sub.size**2
        su = (bu[:, None, None] + s[None, None, :]).repeat(s.size, axis=1).reshape(-1, n_sub)
        sv = (bv[:, None, None] + s[None, :, None]).repeat(s.size, axis=2).reshape(-1, n_sub)
        iu = np.broadcast_to(bu[:, None], su.shape)
        iv = np.broadcast_to(bv[:, None], sv.shape)
        sub_hit, sub_rgb = self._cast(*self._rays.at(su, sv, iu, iv), c)
        if sub_hit.any():
            samples = np.zeros((*su.shape, 3))
            samples[sub_hit] = sub_rgb
            coverage[band] = np.count_nonzero(sub_hit, axis=1) / n_sub
            premultiplied[band] = samples.sum(axis=1) / n_sub
        if not coverage.any():
            return None
        return (x0, y0), coverage, premultiplied

    # ---- background and noise ---------------------------------------------------------------
    def _decorate(self, image: Image) -> Image:
        """Paint the clutter, then the distractors, into the background."""
        cam, rng = self.camera, self.rng
        for _ in range(self.config.n_clutter):
            # a colour far from the ball's hue (OpenCV 0..16 is red-orange): 35..330 degrees
            hue = rng.uniform(35.0, 330.0) / 360.0
            rgb = colorsys.hsv_to_rgb(hue, rng.uniform(0.2, 1.0), rng.uniform(0.25, 0.95))
            colour = tuple(round(255 * x) for x in rgb)
            size = rng.uniform(8.0, 90.0)
            centre = rng.uniform([0, 0], [cam.width, cam.height])
            kind = rng.integers(3)
            if kind == 0:
                cv2.circle(image, tuple(int(x) for x in centre), int(size), colour, -1, cv2.LINE_AA)
            else:
                n = 4 if kind == 1 else 3
                angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
                radii = size * rng.uniform(0.5, 1.0, n)
                pts = centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
                cv2.fillConvexPoly(image, np.rint(pts).astype(np.int32), colour, cv2.LINE_AA)
        # distractors: far ones first, so that near ones cover them
        order = sorted(self.props, key=lambda prop: -float(self.camera.to_camera(prop.base)[2]))
        for prop in order:
            self._draw_prop(image, prop)
        return image

    def _draw_prop(self, image: Image, prop: Prop) -> None:
        cam = self.camera
        albedo = np.asarray(prop.albedo, dtype=float)
        shift = 4  # sub-pixel bits for cv2's polygon filling
        for vertices, normal in prop.faces():
            to_camera = cam.p_world_cam - vertices.mean(axis=0)
            if to_camera @ normal <= 0.0:
                continue  # facing away
            if np.any(cam.to_camera(vertices)[:, 2] <= 0.05):
                continue
            n_cam = self._R_cam_world @ normal
            view = self._R_cam_world @ _unit(to_camera)
            rgb = _shade_rgb(n_cam, view, self.config, self._light_cam, albedo)
            colour = tuple(round(255 * x) for x in rgb)
            uv = cam.project(vertices)
            if not np.all(np.isfinite(uv)) or np.abs(uv).max() > 1e5:
                continue
            pts = np.rint(uv * (1 << shift)).astype(np.int32)
            cv2.fillConvexPoly(image, pts, colour, cv2.LINE_AA, shift)

    def _take_noise(self) -> _Noise:
        """This frame's stretch of the generator's stream (one byte per channel value), the
        generator moved past it."""
        n_words = (self.camera.height * self.camera.width * 3 + 7) // 8
        bit_generator = self.rng.bit_generator
        if not isinstance(bit_generator, np.random.PCG64):  # no jump: draw the bytes now
            return _Noise(None, bit_generator.random_raw(n_words))
        state = bit_generator.state
        pcg = state["state"]
        if self._jump is None or self._jump[0] != (pcg["inc"], n_words):
            self._jump = (
                (pcg["inc"], n_words),
                synthetic_kernels.pcg64_jump_map(pcg["inc"], n_words),
            )
        multiplier, increment = self._jump[1]
        jumped = (multiplier * pcg["state"] + increment) & ((1 << 128) - 1)
        bit_generator.state = {**state, "state": {"state": jumped, "inc": pcg["inc"]}}
        return _Noise(state, None)

    def _add_noise(self, image: Image, noise: _Noise) -> None:
        """Add ``noise`` to the whole image (H, W, 3), in place: what `render` always did, from
        the generator's own ``random_raw`` and OpenCV's look-up tables."""
        n = image.size
        raw = noise.raw
        if raw is None:
            bit_generator = np.random.PCG64()
            bit_generator.state = noise.state
            raw = bit_generator.random_raw((n + 7) // 8)
        u = raw.view(np.uint8)[:n].reshape(image.shape)
        cv2.add(image, cv2.LUT(u, self._noise_pos), dst=image)
        cv2.subtract(image, cv2.LUT(u, self._noise_neg), dst=image)

    def _add_region_noise(self, region: Image, x0: int, y0: int, noise: _Noise) -> None:
        """Add ``noise`` to ``region`` (h, w, 3), the pixels from (x0, y0), in place: exactly
        the values `_add_noise` gives them in the whole image."""
        width = self.camera.width
        if noise.raw is not None:
            h, w = region.shape[:2]
            u = noise.raw.view(np.uint8)[: self.camera.height * width * 3]
            u = u.reshape(self.camera.height, width, 3)[y0 : y0 + h, x0 : x0 + w]
            cv2.add(region, cv2.LUT(u, self._noise_pos), dst=region)
            cv2.subtract(region, cv2.LUT(u, self._noise_neg), dst=region)
            return
        pcg = noise.state["state"]
        s_hi, s_lo = synthetic_kernels.halves(pcg["state"])
        i_hi, i_lo = synthetic_kernels.halves(pcg["inc"])
        synthetic_kernels.add_region_noise(
            region, x0, y0, width, s_hi, s_lo, i_hi, i_lo, self._noise_table
        )


@dataclass(frozen=True)
class _Noise:
    """One frame's sensor noise: where it starts in a PCG64 stream (the generator's ``state``
    dict), or, from another generator, its raw words (drawn at the capture)."""

    state: dict | None
    raw: NDArray[np.uint64] | None


class SyntheticImage:
    """One camera's synthetic image of one exposure (`SyntheticImager.capture`), drawn when
    its pixels are read.

    It reads like a read-only (H, W, 3) RGB uint8 array: ``shape``, ``dtype``, indexing,
    ``np.asarray`` and `copy` give the whole image (drawn once, then kept), and it pickles
    as that array. `region` draws the pixels of a window alone, at the cost of the window:
    the colour tracker (`ballcatch.perception.tracker.ColorTracker`) reads only its search
    window while it follows the ball. What a pixel is does not depend on what is read, or
    when: the ball was composited and the noise's place in the generator's stream fixed at
    the capture, so a window is exactly that window of the whole image.
    """

    dtype = np.dtype(np.uint8)
    ndim = 3

    def __init__(
        self,
        imager: SyntheticImager,
        patch: tuple[int, int, Image] | None,
        noise: _Noise | None,
    ) -> None:
        self._imager, self._patch, self._noise = imager, patch, noise
        camera = imager.camera
        self.shape = (camera.height, camera.width, 3)
        self._whole: Image | None = None

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    def region(self, x0: int, y0: int, x1: int, y1: int) -> Image:
        """The pixels [y0, y1) x [x0, x1) (h, w, 3) uint8 (inside the image)."""
        height, width = self.shape[:2]
        if not (0 <= x0 <= x1 <= width and 0 <= y0 <= y1 <= height):
            raise ValueError(f"region ({x0}, {y0}, {x1}, {y1}) outside the {width}x{height} image")
        if self._whole is not None:
            return self._whole[y0:y1, x0:x1]
        imager = self._imager
        region = imager.background[y0:y1, x0:x1].copy()
        self._paste(region, x0, y0)
        if self._noise is not None and region.size:
            imager._add_region_noise(region, x0, y0, self._noise)
        return region

    def draw(self) -> Image:
        """The whole image, drawn anew (H, W, 3) uint8, writeable."""
        if self._whole is not None:
            return self._whole.copy()
        image = self._imager.background.copy()
        self._paste(image, 0, 0)
        if self._noise is not None:
            self._imager._add_noise(image, self._noise)
        return image

    def whole(self) -> Image:
        """The whole image (H, W, 3) uint8, read-only (drawn on the first call)."""
        if self._whole is None:
            image = self.draw()
            image.flags.writeable = False
            self._whole = image
        return self._whole

    def copy(self) -> Image:
        """The whole image as a new, writeable array."""
        return self.whole().copy()

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        image = self.whole()
        if dtype is not None and np.dtype(dtype) != image.dtype:
            return image.astype(dtype)
        return image.copy() if copy else image

    def __getitem__(self, key):
        return self.whole()[key]

    def __len__(self) -> int:
        return self.shape[0]

    def __reduce__(self):
        return self.whole().__reduce__()

    def _paste(self, region: Image, x0: int, y0: int) -> None:
        """Put the ball's composited pixels into ``region`` (whose top-left is (x0, y0))."""
        if self._patch is None:
            return
        px, py, patch = self._patch
        h, w = region.shape[:2]
        ax0, ay0 = max(px, x0), max(py, y0)
        ax1, ay1 = min(px + patch.shape[1], x0 + w), min(py + patch.shape[0], y0 + h)
        if ax1 > ax0 and ay1 > ay0:
            region[ay0 - y0 : ay1 - y0, ax0 - x0 : ax1 - x0] = patch[
                ay0 - py : ay1 - py, ax0 - px : ax1 - px
            ]


def stereo_imagers(
    cameras: tuple[PinholeCamera, ...],
    radius: float,
    config: SyntheticImageConfig,
    rng: np.random.Generator,
    backgrounds: tuple[Image, ...] | None = None,
) -> tuple[SyntheticImager, ...]:
    """One `SyntheticImager` per camera, seeing the same distractors (drawn once from ``rng``);
    each imager keeps its own generator spawned from ``rng`` for clutter and noise."""
    props = random_props(config, rng)
    children = rng.spawn(len(cameras))
    return tuple(
        SyntheticImager(
            camera,
            radius,
            config,
            child,
            background=None if backgrounds is None else backgrounds[i],
            props=props,
        )
        for i, (camera, child) in enumerate(zip(cameras, children, strict=True))
    )
