"""What ``ballcatch catch`` writes for one episode: ``result.json``, the time-series log
(``log.csv``, ``measurements.csv``), what a replay needs of the scenario (``scene.json``), a
figure of ball and plate in x, y and z and of the ball on the plate (``trajectory.png``), and
with a video an MP4 and a snapshot strip like the paper's Figs. 6 and 7. ``ballcatch replay``
adds ``replay.html`` (`ballcatch.evaluation.replay`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ballcatch.atomic import atomic_path, is_temporary, save_figure, write_json
from ballcatch.config import ConfigError, ScenarioConfig
from ballcatch.robot.kinematics import Array
from ballcatch.robot.model import robot_from_config
from ballcatch.sim.episode import Episode
from ballcatch.sim.episode_log import EpisodeLog
from ballcatch.sim.judge import lies_on_plate

#: What `write_episode` may write: a catch directory holds these and nothing else.
OUTPUT_NAMES = (
    "result.json",
    "log.csv",
    "measurements.csv",
    "scene.json",
    "trajectory.png",
    "episode.mp4",
    "snapshots.png",
    "replay.html",
)


@dataclass(frozen=True)
class Scene:
    """What a run directory records of its scenario for the pictures and the replay
    (``scene.json``): the log holds the states, this the sizes and the arm.

    Attributes:
        robot: the robot model's name (`ballcatch.robot.load_robot`), e.g. ``"rx90b"``.
        end_effector: ``"rigid"`` or ``"compliant"`` (``[robot] end_effector``).
        plate_radius: the plate's radius, m.
        ball_radius: the ball's radius, m.
    """

    robot: str
    end_effector: str
    plate_radius: float
    ball_radius: float

    @classmethod
    def of(cls, cfg: ScenarioConfig | None = None) -> Scene:
        """The scene of ``cfg`` (the built-in scenario if None)."""
        cfg = cfg or ScenarioConfig()
        robot = robot_from_config(cfg.robot)
        return cls(cfg.robot.name, cfg.robot.end_effector, float(robot.plate_radius),
                   float(cfg.ball.radius))  # fmt: skip

    @classmethod
    def load(cls, path: Path) -> Scene:
        """Read a ``scene.json``."""
        data = json.loads(Path(path).read_text())
        return cls(str(data["robot"]), str(data["end_effector"]), float(data["plate_radius"]),
                   float(data["ball_radius"]))  # fmt: skip

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def prepare_output(out: Path, force: bool = False) -> None:
    """Make ``out`` ready for one episode's outputs (so that none of an earlier run's is left
    beside them): a missing or empty directory is used as it is; a non-empty one is refused
    unless ``force``, and then cleared, but only if all it holds is an episode's outputs
    (`OUTPUT_NAMES`, or a temporary file of an interrupted write): anything else in it is
    refused, not deleted.

    Raises:
        ConfigError: (``--out``) a file, a non-empty directory without ``force``, or one with
            files that are not an episode's.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out}: is a file, not a directory")
    entries = sorted(out.iterdir()) if out.is_dir() else []
    if not entries:
        return
    if not force:
        raise ConfigError("--out", f"{out}: not empty (an earlier run's outputs?); pass --force "
                          "to replace them, or use another directory")  # fmt: skip
    ours = {e for e in entries if e.is_file() and (e.name in OUTPUT_NAMES or is_temporary(e.name))}
    foreign = [e.name for e in entries if e not in ours]
    if foreign:
        raise ConfigError(
            "--out", f"{out}: holds {foreign[0]!r}, which is not an episode's output; --force "
            "clears only a catch directory, use another one",
        )  # fmt: skip
    for entry in entries:
        entry.unlink()


def write_episode(
    episode: Episode, out: Path, fps: float | None = None, cfg: ScenarioConfig | None = None
) -> dict[str, Path]:
    """Write the outputs of ``episode`` to the directory ``out``; returns them by name.
    ``cfg`` is the scenario the episode ran (the built-in one if None): its `Scene`."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "result": out / "result.json",
        "log": out / "log.csv",
        "measurements": out / "measurements.csv",
        "scene": out / "scene.json",
        "trajectory": out / "trajectory.png",
    }
    scene = Scene.of(cfg)
    write_json(paths["result"], episode.result.to_dict())
    write_json(paths["scene"], scene.to_dict())
    with atomic_path(paths["log"]) as tmp:
        np.savetxt(tmp, episode.log.data, delimiter=",", header=",".join(episode.log.columns),
                   comments="", fmt="%.6g")  # fmt: skip
    with atomic_path(paths["measurements"]) as tmp:
        np.savetxt(tmp, episode.measurements[:, :5], delimiter=",",
                   header="t_capture,t_arrival,x,y,z", comments="", fmt="%.6g")  # fmt: skip
    plot_trajectory(episode, paths["trajectory"], scene.plate_radius)
    if episode.frames:
        paths["video"] = out / "episode.mp4"
        paths["snapshots"] = out / "snapshots.png"
        write_video(episode.frames, paths["video"], fps or 30.0)
        write_snapshots(episode, paths["snapshots"], fps or 30.0)
    return paths


class Mark(NamedTuple):
    """A phase of the episode as `plot_trajectory` labels it: its time since release (s), its
    label and the line style of its vertical line."""

    t: float
    label: str
    style: str | tuple


def phases(result: dict, log: Array, plate_radius: float) -> list[Mark]:
    """The phases of an episode in time order: ``release``, ``t_a`` and ``t_b``, the final
    plan's contacts (``t_r`` for a rebound, numbered when there are several, ``t_c`` for the
    catch), ``t_d``, the ball's first touch of the plate when the plan had no contact within
    5 ms of it, and from the log, when the ball ``settled`` (the judge's settle time after the
    contact that held), was ``lost`` (the last row in which it lay on the plate, for a ball
    that is not caught) and reached the ``floor`` after that.

    Phases less than 0.5 ms apart share one mark (``release = t_a``). ``log`` is
    (m, columns) or an `EpisodeLog`; ``plate_radius`` m.
    """
    log = EpisodeLog.of(log)
    t = log.t
    marks = [Mark(float(t[0]), "release", "-")]
    for key, style in (("t_a", ":"), ("t_b", "--")):
        if result.get(key) is not None:
            marks.append(Mark(result[key], key, style))
    contacts = result.get("contacts") or []
    rebounds = sum(c["kind"] != "catch" for c in contacts)
    k = 0
    for contact in contacts:
        if contact["kind"] == "catch":
            marks.append(Mark(contact["t"], "t_c", "-"))
        else:
            k += 1
            marks.append(Mark(contact["t"], f"t_r{k}" if rebounds > 1 else "t_r", "-."))
    if result.get("t_d") is not None:
        marks.append(Mark(result["t_d"], "t_d", (0, (1, 3))))
    first = (result.get("details") or {}).get("first_plate_contact")
    if first is not None and all(abs(first - c["t"]) > 0.005 for c in contacts):
        marks.append(Mark(first, "first touch", (0, (4, 2))))
    lies = lies_on_plate(log, plate_radius=plate_radius)
    settle = result.get("settle_time_s")
    if settle is not None and lies[-1]:
        held = len(lies) - int(np.argmin(lies[::-1])) if not lies.all() else 0
        marks.append(Mark(float(t[held] + settle), "settled", (0, (6, 2))))
    if result.get("outcome") != "caught" and lies.any():
        last = len(lies) - 1 - int(np.argmax(lies[::-1]))
        if last < len(lies) - 1:
            marks.append(Mark(float(t[last]), "lost", "-"))
            floor = np.flatnonzero(log.column("ball_on_floor")[last:] > 0.5)
            if len(floor):
                marks.append(Mark(float(t[last + floor[0]]), "floor", ":"))
    merged: list[Mark] = []
    for mark in sorted(marks, key=lambda m: m.t):  # one label for phases at the same time
        if merged and mark.t - merged[-1].t < 5e-4:
            merged[-1] = merged[-1]._replace(label=f"{merged[-1].label} = {mark.label}")
        else:
            merged.append(mark)
    return merged


def plot_trajectory(episode: Episode, path, plate_radius: float | None = None) -> None:
    """The catch in one figure, written to ``path`` (a file name or a binary stream) as PNG.

    Left, against time since release (s): the ball's and the plate centre's x, y and z (world
    frame, m; the delivered stereo measurements as dots) and the ball's gap over the plate
    (its centre's height above where it rests on the plate, mm), under a strip that labels the
    `phases`, with a line at each. Right: the ball's centre in the plate frame (x, y, m) from
    its first touch of the plate on, coloured by time, inside the plate's rim, so that a ball
    lost in any direction shows where it crossed the rim. ``plate_radius`` (m) is the robot's
    (the built-in scenario's if None).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = EpisodeLog.of(episode.log)
    result = episode.result.to_dict()  # the record's form, which the replay reads too
    radius = Scene.of().plate_radius if plate_radius is None else float(plate_radius)
    t = log.column("t")
    marks = phases(result, log, radius)

    fig = plt.figure(figsize=(13, 8.5))
    grid = fig.add_gridspec(5, 2, height_ratios=[0.4, 1, 1, 1, 1], width_ratios=[1.8, 1],
                            hspace=0.1, wspace=0.22, left=0.07, right=0.94, top=0.93,
                            bottom=0.07)  # fmt: skip
    strip = fig.add_subplot(grid[0, 0])
    axes = [fig.add_subplot(grid[i, 0], sharex=strip) for i in range(1, 5)]
    for ax, axis in zip(axes, "xyz", strict=False):
        ax.plot(t, log.column(f"ball_{axis}"), color="C1", label="ball centre (truth)")
        ax.plot(t, log.column(f"plate_{axis}"), color="C0", label="plate centre (truth)")
        if len(episode.measurements):
            m = episode.measurements
            ax.plot(m[:, 0], m[:, 2 + "xyz".index(axis)], ".", color="C1", markersize=2,
                    alpha=0.5, label="ball measured (stereo)")  # fmt: skip
        ax.set_ylabel(f"{axis} [m]")
    gap = axes[3]
    gap.plot(t, 1e3 * log.column("ball_gap"), color="C2")
    gap.axhline(0.0, color="C0", linewidth=1)
    gap.set_ylim(-15.0, 120.0)
    gap.set_ylabel("gap [mm]")
    gap.set_xlabel("time since release [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        for mark in marks:
            ax.axvline(mark.t, color="grey", linestyle=mark.style, linewidth=0.9)
        if ax is not gap:
            ax.tick_params(labelbottom=False)
    fig.align_ylabels(axes)
    strip.set_xlim(t[0], t[-1])
    _label_strip(fig, strip, marks)

    _plate_panel(fig, fig.add_subplot(grid[1:4, 1]), log, radius, marks)
    summary = fig.add_subplot(grid[4, 1])
    summary.legend(*axes[0].get_legend_handles_labels(), fontsize=8, loc="lower left",
                   ncol=2, frameon=False, bbox_to_anchor=(0.0, -0.08))  # fmt: skip
    _summary(summary, result)
    lost = next((m for m in marks if m.label == "lost"), None)
    fig.suptitle(
        f"{result['strategy']} catch: {result['outcome']}"
        + (f", off the plate at {lost.t:.2f} s" if lost else "")
        + f" (seed {result['seed']}, {result['perception']} perception)"
    )
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def _summary(ax, result: dict) -> None:
    """The result's main figures as text in ``ax``."""
    details = result.get("details") or {}
    final = details.get("final_ball_position")
    settle = result.get("settle_time_s")
    lines = [
        f"outcome: {result['outcome']}, strategy {result['strategy']}",
        "planned contacts: "
        + (
            ", ".join(f"{c['kind']} {c['t']:.3f} s" for c in result.get("contacts") or []) or "none"
        ),
        f"bounces after the catch: {result.get('bounces', 0)}, "
        f"re-catches: {result.get('recatches', 0)}",
        f"longest on the plate: {details.get('longest_on_plate_s', 0.0):.2f} s, settled "
        + ("never" if settle is None else f"{settle:.2f} s after the contact that held"),
    ]
    if final is not None:
        where = "on the floor" if details.get("ball_on_floor_at_end") else "at"
        lines.append(f"ball at the end {where} ({final[0]:.3f}, {final[1]:.3f}, "
                     f"{final[2]:.3f}) m")  # fmt: skip
    ax.set_axis_off()
    ax.text(0.0, 0.95, "\n".join(lines), transform=ax.transAxes, va="top", ha="left",
            fontsize=8, linespacing=1.6)  # fmt: skip


def _label_strip(fig, strip, marks: list[Mark]) -> None:
    """Write the labels of ``marks`` in ``strip`` (an axes sharing the time axis) above their
    times, each on the lowest row where it overlaps no other label and no label's line down to
    its time, and where its own line crosses no label if there is such a row (`_free`)."""
    strip.set_axis_off()
    renderer = fig.canvas.get_renderer()
    to_data = strip.transData.inverted()
    x_low, x_high = strip.get_xlim()
    pad = 0.006 * (x_high - x_low)
    placed: list[tuple[float, float, int, float]] = []  # (left, right, row, time), data units
    texts = []
    for mark in marks:
        text = strip.text(mark.t, 0.0, mark.label, ha="center", va="bottom", fontsize=8,
                          clip_on=False)  # fmt: skip
        box = text.get_window_extent(renderer)
        left, right = (to_data.transform((x, 0.0))[0] for x in (box.x0, box.x1))
        if left < x_low:
            text.set_ha("left")
            left, right = mark.t, mark.t + (right - left)
        elif right > x_high:
            text.set_ha("right")
            left, right = mark.t - (right - left), mark.t
        rows = range(len(placed) + 1)  # the top one is always free but for its own line
        row = next((r for r in rows if _free(placed, r, mark.t, left, right, pad)), None)
        if row is None:
            row = next(r for r in rows if _free(placed, r, mark.t, left, right, pad, False))
        # its line goes down to the strip's foot, or to a label below that covers its time
        foot = max(
            (
                p_row + 1
                for p_left, p_right, p_row, _ in placed
                if p_row < row and p_left - pad <= mark.t <= p_right + pad
            ),
            default=0,
        )
        placed.append((left, right, row, mark.t))
        texts.append((text, mark, row, foot))
    strip.set_ylim(0.0, max(2, 1 + max(p[2] for p in placed)))
    for text, mark, row, foot in texts:
        text.set_y(row + 0.15)
        strip.plot([mark.t, mark.t], [foot, row + 0.12], color="grey", linestyle=mark.style,
                   linewidth=0.9)  # fmt: skip


def _free(placed: list, row: int, t: float, left: float, right: float, pad: float,
          line: bool = True) -> bool:  # fmt: skip
    """Whether a label spanning ``left``-``right`` on ``row`` overlaps none of the ``placed``
    labels (left, right, row, time) nor their lines down to their time, and (if ``line``)
    whether its own line down to ``t`` crosses none of them."""
    for p_left, p_right, p_row, p_t in placed:
        if p_row == row and p_left - pad < right and left < p_right + pad:
            return False  # the labels overlap
        if p_row > row and left - pad <= p_t <= right + pad:
            return False  # its line would cross this label
        if line and p_row < row and p_left - pad <= t <= p_right + pad:
            return False  # this label's line would cross it
    return True


def _plate_panel(fig, ax, log: Array, radius: float, marks: list[Mark]) -> None:
    """The ball's centre in the plate frame from its first touch of the plate (or from where
    it came nearest, for a ball that never touched) to the end, coloured by time, with the
    rim; filled dots where the ball lies on the plate, rings where it is off it."""
    from matplotlib.patches import Circle

    log = EpisodeLog.of(log)
    t = log.t
    p = log.ball_on_plate_xy
    gap = log.column("ball_gap")
    lies = lies_on_plate(log, plate_radius=radius)
    touching = (log.column("ball_on_plate") > 0.5) | lies
    ax.add_patch(Circle((0.0, 0.0), radius, facecolor="0.93", edgecolor="C0", linewidth=2))
    ax.plot([0.0], [0.0], "+", color="C0")
    limit = 1.6 * radius
    if touching.any():
        start = int(np.argmax(touching))
        title = "ball on the plate (plate frame)"
    else:
        start = int(np.argmin(np.where(gap > -0.02, np.abs(gap), np.inf)))
        title = "never on the plate: its nearest pass"
    # from the first touch on, while the ball is near the plate's surface
    keep = np.zeros(len(t), dtype=bool)
    keep[start:] = True
    keep &= (np.abs(gap) < 0.25) & (np.hypot(*p.T) < 3.0 * limit)
    on, off = keep & lies, keep & ~lies
    norm = (t[keep].min(), t[keep].max()) if keep.any() else (t[0], t[-1])
    ax.plot(p[keep, 0], p[keep, 1], color="0.6", linewidth=0.6, zorder=1)
    dots = ax.scatter(p[on, 0], p[on, 1], c=t[on], s=8, cmap="viridis", vmin=norm[0],
                      vmax=norm[1], zorder=2, label="lying on the plate")  # fmt: skip
    ax.scatter(p[off, 0], p[off, 1], s=14, facecolors="none", edgecolors=dots.cmap(
        dots.norm(t[off])), linewidths=0.7, zorder=2, label="in the air above it")  # fmt: skip
    if keep.any():
        ax.plot(*p[start], "^", color="k", markersize=7, zorder=3,
                label=f"first touch {t[start]:.2f} s")  # fmt: skip
        ax.plot(*p[-1], "s", color="k", markersize=6, zorder=3, label=f"end {t[-1]:.2f} s")
    lost = next((m for m in marks if m.label == "lost"), None)
    if lost is not None:
        i = int(np.searchsorted(t, lost.t))
        ax.plot(*p[i], "X", color="C3", markersize=10, zorder=4, label=f"lost {lost.t:.2f} s")
    ax.set_xlim(-limit, limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.set_xlabel("plate x [m]")
    ax.set_ylabel("plate y [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", framealpha=0.9)
    bar = fig.colorbar(dots, ax=ax, fraction=0.046, pad=0.03)
    bar.set_label("time since release [s]", fontsize=8)


def write_video(frames: list, path: Path, fps: float) -> None:
    import imageio.v2 as imageio

    with (
        atomic_path(path) as tmp,
        imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=1) as w,
    ):
        for frame in frames:
            w.append_data(frame)


def write_snapshots(episode: Episode, path: Path, fps: float, count: int = 8) -> None:
    """``count`` frames in a strip from the throw trigger to the end of the stop (or the end of
    the episode), each labelled with its time, like the paper's Figs. 6 and 7."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = episode.result
    t0 = r.t_a or 0.0
    t1 = (r.t_d or r.t_c or 1.0) + 0.6
    times = np.linspace(t0, min(t1, (len(episode.frames) - 1) / fps), count)
    fig, axes = plt.subplots(2, count // 2, figsize=(3 * count // 2, 5))
    for ax, t, k in zip(axes.ravel(), times, range(count), strict=True):
        frame = episode.frames[min(round(t * fps), len(episode.frames) - 1)]
        ax.imshow(frame)
        ax.set_title(f"{k + 1}: t = {t:.2f} s", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)
