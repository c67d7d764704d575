"""Look-up tables of the selection criteria over the catch region (paper III-C.1).

The planner needs w_j + w_d for many candidate catch points in a millisecond; evaluating them
exactly needs the inverse kinematics and the inertia matrix for each. So they are tabulated
offline over a grid of plate positions and plate orientations and interpolated on line.

The grid comes from the scenario's ``[catch_region]`` (`ballcatch.config.CatchRegionConfig`,
`GridSpec.from_config`): the box of plate-centre positions, the tilt range and the thrower's
direction. Its defaults are x 0.25-0.85 m, y -0.6-0.8 m, z 0.2-1.6 m every 5 cm and tilts
0-75 degrees every 7.5 degrees towards a thrower on +y (azimuth 90 degrees).

Orientation: a catch fixes the plate normal (opposite the ball's velocity, eq. 6) but not the
plate's turn about it, which for a round plate is free. The table's fourth axis is the tilt of
the normal from vertical towards the thrower, whose horizontal direction d = (cos b, sin b, 0)
is the scenario's azimuth b: n = (sin a d_x, sin a d_y, cos a), which covers the directions of
throws that come in from the thrower, descending (the paper's geometry: along -y). The turn
about the normal is fixed by convention (the plate's x axis is the world x axis projected onto
the plate; the score does not depend on it); among all IK solutions the best w_j + w_d is
stored. A normal is looked up by its tilt atan2(n . d, n_z) in the vertical plane through d (a
sideways component is ignored); `exact_score` evaluates any pose exactly.

Tables are saved as ``.npz`` with a hash of the robot model file, the grid and the code's table
version, under ``$BALLCATCH_CACHE`` (default ``~/.cache/ballcatch``); a stale or missing table
is rebuilt (with a progress bar, on all cores) the first time one is needed.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from ballcatch.atomic import atomic_path
from ballcatch.config import CatchRegionConfig, ScenarioConfig
from ballcatch.planning.measures import FREE_FRACTION, ManipulabilityModel
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array

TABLE_VERSION = 1


#: The thrower's default azimuth, deg: on +y, the paper's geometry (and the only one before the
#: azimuth was configurable: tables of this azimuth keep their cache key).
DEFAULT_AZIMUTH_DEG = 90.0


@dataclass(frozen=True)
class GridSpec:
    """The table's grid: plate-centre positions (m) and normal tilts (deg), inclusive ranges
    (start, stop, step), the tilts taken towards the thrower at ``thrower_azimuth_deg`` (deg,
    from +x towards +y). The defaults are those of `ballcatch.config.CatchRegionConfig`."""

    x: tuple[float, float, float] = (0.25, 0.85, 0.05)  # start, stop, step
    y: tuple[float, float, float] = (-0.6, 0.8, 0.05)
    z: tuple[float, float, float] = (0.2, 1.6, 0.05)
    tilt_deg: tuple[float, float, float] = (0.0, 75.0, 7.5)
    thrower_azimuth_deg: float = DEFAULT_AZIMUTH_DEG

    @classmethod
    def from_config(cls, cfg: ScenarioConfig | CatchRegionConfig) -> GridSpec:
        """The grid of a scenario's ``[catch_region]`` (or of the section itself)."""
        region = cfg.catch_region if isinstance(cfg, ScenarioConfig) else cfg
        return cls(
            x=region.x,
            y=region.y,
            z=region.z,
            tilt_deg=region.tilt_deg,
            thrower_azimuth_deg=region.thrower_azimuth_deg,
        )

    def axes(self) -> tuple[Array, Array, Array, Array]:
        def axis(spec):
            start, stop, step = spec
            return np.round(np.arange(start, stop + step / 2, step), 10)

        return axis(self.x), axis(self.y), axis(self.z), axis(self.tilt_deg)

    @property
    def thrower_direction(self) -> Array:
        """The unit horizontal direction (3,) from the robot base towards the thrower."""
        return thrower_direction(self.thrower_azimuth_deg)

    def normal(self, tilt_deg: float) -> Array:
        """The plate normal tilted ``tilt_deg`` from vertical towards this grid's thrower."""
        return tilt_normal(tilt_deg, self.thrower_azimuth_deg)

    def hashed(self) -> dict:
        """What the cache key hashes: the fields, without the azimuth when it is the default
        (so that the default table's key is the one it had before the azimuth existed)."""
        fields = asdict(self)
        if self.thrower_azimuth_deg == DEFAULT_AZIMUTH_DEG:
            del fields["thrower_azimuth_deg"]
        return fields


def thrower_direction(azimuth_deg: float = DEFAULT_AZIMUTH_DEG) -> Array:
    """The unit horizontal direction (cos b, sin b, 0) at azimuth ``azimuth_deg`` from +x towards
    +y; exact on the axes (90 gives (0, 1, 0), not (6e-17, 1, 0))."""
    b = np.radians(azimuth_deg)
    d = np.array([np.cos(b), np.sin(b)])
    d[np.abs(d) < 1e-12] = 0.0
    d /= np.linalg.norm(d)
    return np.array([d[0], d[1], 0.0])


def plate_rotation(normal: Array) -> Array:
    """R_world_plate (3, 3) with z along ``normal`` and x along world x projected on the plate
    (world y projected when the normal is along x)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    reference = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = reference - (reference @ n) * n
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(n, x), n])


def tilt_normal(tilt_deg: float, azimuth_deg: float = DEFAULT_AZIMUTH_DEG) -> Array:
    """The plate normal tilted ``tilt_deg`` from vertical towards the thrower at azimuth
    ``azimuth_deg`` (default: +y): (sin a d_x, sin a d_y, cos a) with d = `thrower_direction`.
    A table's own direction: ``table.grid.normal(tilt_deg)``."""
    a = np.radians(tilt_deg)
    d = thrower_direction(azimuth_deg)
    return np.array([np.sin(a) * d[0], np.sin(a) * d[1], np.cos(a)])


def exact_score(
    model: ManipulabilityModel, p: Array, R: Array
) -> tuple[float, float, float, Array | None]:
    """Best (w_j + w_d, w_j, w_d, q) over all IK solutions of the plate pose (p, R); zeros and
    None when the pose is unreachable."""
    solutions = model.robot.ik(p, R)
    if not solutions:
        return 0.0, 0.0, 0.0, None
    Q = np.array(solutions)
    wj = model.wj(Q)
    # w_d depends only on joints 2-5 (not on 1 and 6 nor on the 2 pi twins): evaluate each
    # distinct one once
    keys = [tuple(np.round(np.mod(q[1:5], 2 * np.pi), 9)) for q in Q]
    distinct = {key: i for i, key in reversed(list(enumerate(keys)))}
    rows = np.array(list(distinct.values()))
    detJ = np.abs(np.linalg.det(model.robot.jacobian(Q[rows])))
    value = {
        key: detJ[n] / np.linalg.det(model.dynamics.mass_matrix(Q[i])) / model.wd_max
        for n, (key, i) in enumerate(distinct.items())
    }
    wd = np.array([value[key] for key in keys])
    total = wj + wd
    best = int(np.argmax(total))
    return float(total[best]), float(wj[best]), float(wd[best]), Q[best]


@dataclass
class ManipulabilityTable:
    """Tabulated best w_j + w_d, w_j and w_d over (x, y, z, tilt), with interpolation."""

    grid: GridSpec
    score: Array  # (nx, ny, nz, nt)
    wj: Array
    wd: Array
    wd_max: float
    key: str

    def __post_init__(self) -> None:
        axes = self.grid.axes()
        options = {"bounds_error": False, "fill_value": 0.0}
        self._score = RegularGridInterpolator(axes, self.score, **options)
        self._wj = RegularGridInterpolator(axes, self.wj, **options)
        self._wd = RegularGridInterpolator(axes, self.wd, **options)

    def _tilt(self, normal: Array) -> Array:
        """The tilt (deg) of normals (..., 3) towards the grid's thrower: atan2(n . d, n_z)."""
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        d = self.grid.thrower_direction
        return np.degrees(np.arctan2(n[..., 0] * d[0] + n[..., 1] * d[1], n[..., 2]))

    def _points(self, positions: Array, normals: Array) -> Array:
        positions = np.atleast_2d(np.asarray(positions, dtype=float))
        tilts = np.broadcast_to(self._tilt(normals), positions.shape[:-1])
        return np.column_stack([positions, tilts])

    def lookup(self, positions: Array, normals: Array) -> Array:
        """Interpolated w_j + w_d (N,) for plate positions (N, 3) m and normals (N, 3) or (3,);
        0 outside the table (outside the catch region counts as unreachable)."""
        return self._score(self._points(positions, normals))

    def lookup_parts(self, positions: Array, normals: Array) -> tuple[Array, Array]:
        """Interpolated (w_j, w_d), each (N,)."""
        points = self._points(positions, normals)
        return self._wj(points), self._wd(points)

    def save(self, path: Path) -> None:

        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            self._savez(tmp)

    def _savez(self, path: Path) -> None:
        np.savez_compressed(
            path,
            score=self.score,
            wj=self.wj,
            wd=self.wd,
            wd_max=self.wd_max,
            key=self.key,
            grid=json.dumps(asdict(self.grid)),
        )

    @classmethod
    def load(cls, path: Path) -> ManipulabilityTable:
        with np.load(path) as data:
            fields = json.loads(str(data["grid"]))
            grid = GridSpec(
                **{k: tuple(v) if isinstance(v, list) else float(v) for k, v in fields.items()}
            )
            return cls(
                grid=grid,
                score=data["score"],
                wj=data["wj"],
                wd=data["wd"],
                wd_max=float(data["wd_max"]),
                key=str(data["key"]),
            )


def table_key(robot: Robot, grid: GridSpec) -> str:
    """Hash of what a table depends on: the model file, the grid (`GridSpec.hashed`), the
    measures' constants."""
    digest = hashlib.sha256()
    digest.update(robot.robot_xml.read_bytes())
    digest.update(json.dumps(grid.hashed(), sort_keys=True).encode())
    digest.update(f"v{TABLE_VERSION} free={FREE_FRACTION}".encode())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    return Path(os.environ.get("BALLCATCH_CACHE", Path.home() / ".cache" / "ballcatch"))


def table_path(robot: Robot, grid: GridSpec, directory: Path | None = None) -> Path:
    return (directory or cache_dir()) / f"manipulability-{robot.name}-{table_key(robot, grid)}.npz"


def _build_slice(args: tuple) -> tuple[int, Array, Array, Array]:
    """Worker: the table's values for one x of the grid."""
    robot_name, solver, grid, wd_max, i = args
    from ballcatch.robot import load_robot

    model = ManipulabilityModel(load_robot(robot_name, solver), wd_max=wd_max)
    _, ys, zs, tilts = grid.axes()
    x = grid.axes()[0][i]
    rotations = [plate_rotation(grid.normal(t)) for t in tilts]
    shape = (len(ys), len(zs), len(tilts))
    score, wj, wd = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    for j, y in enumerate(ys):
        for k, z in enumerate(zs):
            for m, R in enumerate(rotations):
                score[j, k, m], wj[j, k, m], wd[j, k, m], _ = exact_score(
                    model, np.array([x, y, z]), R
                )
    return i, score, wj, wd


def build_table(
    robot: Robot, grid: GridSpec | None = None, progress: bool = True, workers: int | None = None
) -> ManipulabilityTable:
    """Evaluate the criteria exactly on every grid point, one x-slice per task on a process
    pool (all cores by default), with a progress bar."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    grid = grid or GridSpec()
    wd_max = ManipulabilityModel(robot).wd_max
    xs, ys, zs, tilts = grid.axes()
    shape = (len(xs), len(ys), len(zs), len(tilts))
    score, wj, wd = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    tasks = [(robot.name, robot.kinematics.name, grid, wd_max, i) for i in range(len(xs))]
    workers = workers or os.cpu_count() or 1
    with tqdm(
        total=len(xs), desc="manipulability table", unit="slice", disable=not progress, leave=False
    ) as bar:
        if workers == 1:
            results = map(_build_slice, tasks)
        else:
            from ballcatch.workers import init_worker

            pool = ProcessPoolExecutor(
                max_workers=workers, initializer=init_worker, initargs=(os.getpid(),)
            )
            results = pool.map(_build_slice, tasks)
        for i, s, j, d in results:
            score[i], wj[i], wd[i] = s, j, d
            bar.update(1)
        if workers != 1:
            pool.shutdown()
    return ManipulabilityTable(grid, score, wj, wd, wd_max, table_key(robot, grid))


def load_or_build(
    robot: Robot, grid: GridSpec | None = None, directory: Path | None = None, progress: bool = True
) -> ManipulabilityTable:
    """The cached table for this robot and grid; built and saved if missing or stale. Pass
    the scenario's grid (``GridSpec.from_config(cfg)``); None is the default region."""
    grid = grid or GridSpec()
    path = table_path(robot, grid, directory)
    key = table_key(robot, grid)
    if path.is_file():
        try:
            table = ManipulabilityTable.load(path)
            if table.key == key:
                return table
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
            # a truncated or corrupt cache (an interrupted write of an older version, a full
            # disk): rebuilt, not an error of every command until deleted by hand
            warnings.warn(f"{path}: unreadable look-up-table cache ({type(error).__name__}: "
                          f"{error}); rebuilding it", RuntimeWarning, stacklevel=2)  # fmt: skip
    table = build_table(robot, grid, progress)
    table.save(path)
    return table
