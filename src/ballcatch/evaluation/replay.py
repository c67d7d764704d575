"""An interactive 3-D replay of one catch, as a single HTML page that needs no network.

`write_replay` reads a catch directory (``ballcatch catch``'s: ``log.csv``, ``result.json``,
``scene.json``; `ballcatch.evaluation.episode_outputs`) and draws, with plotly and its
library embedded in the page: the ball (a sphere of its radius), the plate (a disc of its
radius, at its centre and normal), the arm (a polyline through its joint axes' anchors, from
the logged joint angles through the robot model's forward kinematics, to the plate centre),
the ball's and plate's paths, the final plan's contacts and the ball's touches of the plate,
with a time slider and play/pause. Everything drawn is the logged truth (world frame, m).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import write_atomic
from ballcatch.evaluation.episode_outputs import Scene
from ballcatch.robot.kinematics import Array
from ballcatch.sim.episode import LOG_COLUMNS

#: Frames of the animation at most; the log (one row per control period) is decimated to it.
MAX_FRAMES = 200
#: Coordinates are written with this many decimals (0.1 mm).
DECIMALS = 4
#: Points on the plate's rim and on the ball's meridians and parallels.
RIM_POINTS, SPHERE_MERIDIANS, SPHERE_PARALLELS = 32, 12, 7


@dataclass(frozen=True)
class RunLog:
    """What a replay reads of a catch directory.

    Attributes:
        t: (m,) time since release, s.
        ball: (m, 3) ball centre, world frame, m.
        plate: (m, 3) plate centre, m.
        normal: (m, 3) plate normal (unit).
        q: (m, n) joint angles, rad.
        touching: (m,) whether the ball touched the plate in that row (MuJoCo's contacts).
        result: the episode's ``result.json``.
        scene: its `Scene` (``scene.json``; the built-in scenario's for a directory without one).
    """

    t: Array
    ball: Array
    plate: Array
    normal: Array
    q: Array
    touching: Array
    result: dict
    scene: Scene

    @classmethod
    def load(cls, run_dir: Path) -> RunLog:
        """Read ``run_dir``.

        Raises:
            FileNotFoundError: it holds no ``log.csv`` or ``result.json``.
        """
        run_dir = Path(run_dir)
        for name in ("log.csv", "result.json"):
            if not (run_dir / name).is_file():
                raise FileNotFoundError(f"{run_dir}: no {name} (not a catch directory?)")
        with open(run_dir / "log.csv") as f:
            header = f.readline().strip().split(",")
        log = np.loadtxt(run_dir / "log.csv", delimiter=",", skiprows=1, ndmin=2)
        col = {name: i for i, name in enumerate(header)}

        def block(names: list[str]) -> Array:
            return log[:, [col[n] for n in names]]

        joints = [name for name in LOG_COLUMNS if name.startswith("q") and name[1:].isdigit()]
        scene_file = run_dir / "scene.json"
        return cls(
            t=log[:, col["t"]],
            ball=block(["ball_x", "ball_y", "ball_z"]),
            plate=block(["plate_x", "plate_y", "plate_z"]),
            normal=block(["plate_nx", "plate_ny", "plate_nz"]),
            q=block([j for j in joints if j in col]),
            touching=log[:, col["ball_on_plate"]] > 0.5,
            result=json.loads((run_dir / "result.json").read_text()),
            scene=Scene.load(scene_file) if scene_file.is_file() else Scene.of(),
        )


def arm_points(robot_name: str, q: Array) -> Array:
    """The anchors of the arm's joint axes (base first) for joint angles ``q`` (m, n) rad:
    (m, n, 3), world frame, m, by MuJoCo's forward kinematics of the robot's model file (the
    robot stands at the origin)."""
    import mujoco

    from ballcatch.robot.model import load_robot

    robot = load_robot(robot_name)
    model = mujoco.MjModel.from_xml_path(str(robot.robot_xml))
    data = mujoco.MjData(model)
    joints = [model.joint(name).id for name in robot.joint_names]
    address = model.jnt_qposadr[joints]
    points = np.empty((len(q), len(joints), 3))
    for k, angles in enumerate(np.asarray(q, dtype=float)):
        data.qpos[address] = angles
        mujoco.mj_kinematics(model, data)
        points[k] = data.xanchor[joints]
    return points


def _disc(centre: Array, normal: Array, radius: float) -> Array:
    """The plate as a fan: its centre then ``RIM_POINTS`` rim points, (1 + RIM_POINTS, 3)."""
    n = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    angle = np.linspace(0.0, 2.0 * np.pi, RIM_POINTS, endpoint=False)
    rim = centre + radius * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)
    return np.vstack([centre, rim])


def _disc_faces() -> tuple[list[int], list[int], list[int]]:
    k = list(range(1, RIM_POINTS + 1))
    return [0] * RIM_POINTS, k, k[1:] + k[:1]


def _sphere(centre: Array, radius: float) -> Array:
    """A sphere's vertices: the poles, then the parallels' points, (2 + P * M, 3)."""
    polar = np.linspace(0.0, np.pi, SPHERE_PARALLELS + 2)[1:-1]
    azimuth = np.linspace(0.0, 2.0 * np.pi, SPHERE_MERIDIANS, endpoint=False)
    p, a = np.meshgrid(polar, azimuth, indexing="ij")
    ring = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], -1).reshape(-1, 3)
    unit = np.vstack([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], ring])
    return centre + radius * unit


def _sphere_faces() -> tuple[list[int], list[int], list[int]]:
    m, rows = SPHERE_MERIDIANS, SPHERE_PARALLELS
    i, j, k = [], [], []

    def at(row: int, col: int) -> int:
        return 2 + row * m + col % m

    for c in range(m):
        i += [0, 1]
        j += [at(0, c), at(rows - 1, c + 1)]
        k += [at(0, c + 1), at(rows - 1, c)]
        for r in range(rows - 1):
            i += [at(r, c), at(r, c + 1)]
            j += [at(r + 1, c), at(r + 1, c)]
            k += [at(r, c + 1), at(r + 1, c + 1)]
    return i, j, k


def _xyz(points: Array) -> dict:
    points = np.round(np.asarray(points, dtype=float), DECIMALS)
    return {"x": points[:, 0].tolist(), "y": points[:, 1].tolist(), "z": points[:, 2].tolist()}


def _moving(run: RunLog, rows: Array, arm: Array) -> list[dict]:
    """Per frame: the ball, the plate and the arm (in this order of the figure's traces)."""
    return [
        [
            _xyz(_sphere(run.ball[r], run.scene.ball_radius)),
            _xyz(_disc(run.plate[r], run.normal[r], run.scene.plate_radius)),
            _xyz(np.vstack([arm[k], run.plate[r]])),
        ]
        for k, r in enumerate(rows)
    ]


def _contacts(run: RunLog) -> list:
    """The final plan's contacts (plate centre) and the ball's touches of the plate (the first
    row of each run of rows that touch), as scatter traces."""
    import plotly.graph_objects as go

    traces = []
    planned = run.result.get("contacts") or []
    if planned:
        points = np.array([c["p_plate"] for c in planned])
        traces.append(go.Scatter3d(
            **_xyz(points), mode="markers", name="planned contacts (plate centre)",
            text=[f"planned {c['kind']} {c['t']:.3f} s" for c in planned], hoverinfo="text",
            marker={"size": 5, "color": "black", "symbol": "diamond"},
        ))  # fmt: skip
    starts = np.flatnonzero(run.touching & ~np.concatenate([[False], run.touching[:-1]]))
    if len(starts):
        traces.append(go.Scatter3d(
            **_xyz(run.ball[starts]), mode="markers", name="ball touches the plate",
            text=[f"touch {run.t[s]:.3f} s" for s in starts], hoverinfo="text",
            marker={"size": 4, "color": "crimson", "symbol": "x"},
        ))  # fmt: skip
    return traces


def _scene_layout(run: RunLog, arm: Array) -> dict:
    """Fixed axes around everything drawn (so that the view does not jump), to scale."""
    points = np.vstack([run.ball, run.plate, arm.reshape(-1, 3), np.zeros((1, 3))])
    low = points.min(axis=0) - run.scene.plate_radius
    high = points.max(axis=0) + run.scene.plate_radius
    low[2] = min(low[2], 0.0)
    span = high - low
    ratio = span / span.max()
    return {
        "xaxis": {"range": [low[0], high[0]], "title": "x [m]"},
        "yaxis": {"range": [low[1], high[1]], "title": "y [m]"},
        "zaxis": {"range": [low[2], high[2]], "title": "z [m]"},
        "aspectmode": "manual",
        "aspectratio": {"x": ratio[0], "y": ratio[1], "z": ratio[2]},
        "camera": {"eye": {"x": 1.25, "y": -0.8, "z": 0.5}},
    }


def replay_figure(run: RunLog, max_frames: int = MAX_FRAMES):
    """The replay as a plotly ``Figure``: the moving ball, plate and arm (traces 0-2, one
    plotly frame per shown row: at most ``max_frames``, evenly spaced in the log, the last row
    always), the paths and the contacts, a slider and play/pause."""
    import plotly.graph_objects as go

    rows = np.unique(np.linspace(0, len(run.t) - 1, min(max_frames, len(run.t))).round())
    rows = rows.astype(int)
    arm = arm_points(run.scene.robot, run.q[rows])
    moving = _moving(run, rows, arm)
    sphere, disc = _sphere_faces(), _disc_faces()
    traces = [
        go.Mesh3d(**moving[0][0], i=sphere[0], j=sphere[1], k=sphere[2], color="orange",
                  name="ball", lighting={"ambient": 0.5, "diffuse": 0.7, "specular": 0.05}),
        go.Mesh3d(**moving[0][1], i=disc[0], j=disc[1], k=disc[2], color="steelblue",
                  opacity=0.8, name="plate"),
        go.Scatter3d(**moving[0][2], mode="lines+markers", name="arm (joint axes)",
                     line={"width": 8, "color": "dimgray"}, marker={"size": 3}),
        go.Scatter3d(**_xyz(run.ball), mode="lines", name="ball path",
                     line={"width": 2, "color": "orange"}, opacity=0.6),
        go.Scatter3d(**_xyz(run.plate), mode="lines", name="plate path",
                     line={"width": 2, "color": "steelblue"}, opacity=0.6),
        *_contacts(run),
    ]  # fmt: skip
    names = [f"{run.t[r]:.3f}" for r in rows]
    frames = [
        go.Frame(name=name, traces=[0, 1, 2], data=[
            go.Mesh3d(**ball), go.Mesh3d(**plate), go.Scatter3d(**links)])
        for name, (ball, plate, links) in zip(names, moving, strict=True)
    ]  # fmt: skip
    step_ms = 1e3 * float(np.median(np.diff(run.t[rows]))) if len(rows) > 1 else 50.0
    play = {"frame": {"duration": step_ms, "redraw": True}, "fromcurrent": True,
            "transition": {"duration": 0}}  # fmt: skip
    pause = {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"}
    slider = {  # the current time shown above it; the steps' own labels would crowd
        "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"color": "black"}},
        "font": {"color": "rgba(0, 0, 0, 0)"},
        "x": 0.12, "len": 0.86, "pad": {"t": 20, "b": 10},
        "steps": [{"label": name, "method": "animate",
                   "args": [[name], {**pause, "frame": {"duration": 0, "redraw": True}}]}
                  for name in names],
    }  # fmt: skip
    r = run.result
    title = (f"{r.get('strategy', '?')} catch: {r.get('outcome', '?')} (seed {r.get('seed')}, "
             f"{r.get('perception')} perception; {run.scene.robot})")  # fmt: skip
    figure = go.Figure(data=traces, frames=frames)
    figure.update_layout(
        title=title,
        scene=_scene_layout(run, arm),
        sliders=[slider],
        updatemenus=[{"type": "buttons", "direction": "left", "x": 0.11, "y": 0.0,
                      "xanchor": "right", "yanchor": "top", "pad": {"t": 45, "r": 10},
                      "buttons": [{"label": "play", "method": "animate", "args": [None, play]},
                                  {"label": "pause", "method": "animate",
                                   "args": [[None], pause]}]}],
        legend={"x": 0.0, "y": 1.0},
        margin={"l": 0, "r": 0, "t": 40, "b": 0},
    )  # fmt: skip
    return figure


def write_replay(run_dir: Path, out: Path | None = None, max_frames: int = MAX_FRAMES) -> Path:
    """Write the replay page of the catch directory ``run_dir`` to ``out`` (default
    ``run_dir/replay.html``) and return its path. The page embeds plotly.js (about 5 MB) and
    at most ``max_frames`` frames; it loads nothing from the network.

    Raises:
        FileNotFoundError: ``run_dir`` holds no ``log.csv`` or ``result.json``.
    """
    import plotly.io as pio

    run_dir = Path(run_dir)
    run = RunLog.load(run_dir)
    out = run_dir / "replay.html" if out is None else Path(out)
    page = pio.to_html(replay_figure(run, max_frames), include_plotlyjs=True, full_html=True,
                       auto_play=False, div_id="replay", config={"displaylogo": False})  # fmt: skip
    write_atomic(out, page)
    return out
