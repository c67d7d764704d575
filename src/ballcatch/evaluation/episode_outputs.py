"""What ``ballcatch catch`` writes for one episode: ``result.json``, the time-series log
(``log.csv``, ``measurements.csv``), a figure of ball and plate in y and z like the paper's
Fig. 5 (``trajectory.png``), and with a video an MP4 and a snapshot strip like Figs. 6 and 7.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ballcatch.atomic import atomic_path, save_figure, write_json
from ballcatch.sim.episode import Episode

#: What `write_episode` may write: a catch directory holds these and nothing else.
OUTPUT_NAMES = (
    "result.json",
    "log.csv",
    "measurements.csv",
    "trajectory.png",
    "episode.mp4",
    "snapshots.png",
)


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
    from ballcatch.atomic import is_temporary
    from ballcatch.config import ConfigError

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


def write_episode(episode: Episode, out: Path, fps: float | None = None) -> dict[str, Path]:
    """Write the outputs of ``episode`` to the directory ``out``; returns them by name."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "result": out / "result.json",
        "log": out / "log.csv",
        "measurements": out / "measurements.csv",
        "trajectory": out / "trajectory.png",
    }
    write_json(paths["result"], episode.result.to_dict())
    with atomic_path(paths["log"]) as tmp:
        np.savetxt(tmp, episode.log.data, delimiter=",", header=",".join(episode.log.columns),
                   comments="", fmt="%.6g")  # fmt: skip
    with atomic_path(paths["measurements"]) as tmp:
        np.savetxt(tmp, episode.measurements[:, :5], delimiter=",",
                   header="t_capture,t_arrival,x,y,z", comments="", fmt="%.6g")  # fmt: skip
    plot_trajectory(episode, paths["trajectory"])
    if episode.frames:
        paths["video"] = out / "episode.mp4"
        paths["snapshots"] = out / "snapshots.png"
        write_video(episode.frames, paths["video"], fps or 30.0)
        write_snapshots(episode, paths["snapshots"], fps or 30.0)
    return paths


def plot_trajectory(episode: Episode, path: Path) -> None:
    """Ball and plate-centre y and z against time with the event times (Fig. 5 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log, result = episode.log, episode.result
    t = log.t
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, axis in zip(axes, "yz", strict=True):
        ax.plot(t, log.column(f"ball_{axis}"), color="C1", label="ball centre (truth)")
        ax.plot(t, log.column(f"plate_{axis}"), color="C0", label="plate centre (truth)")
        if len(episode.measurements):
            m = episode.measurements
            ax.plot(
                m[:, 0],
                m[:, 2 + "xyz".index(axis)],
                ".",
                color="C1",
                markersize=2,
                alpha=0.5,
                label="ball measured (stereo)",
            )
        marks = [(result.t_a, "t_a", ":"), (result.t_b, "t_b", "--")]
        marks += [
            (
                c["t"],
                "t_c" if c["kind"] == "catch" else "t_r",
                "-" if c["kind"] == "catch" else "-.",
            )
            for c in result.contacts
        ]
        marks.append((result.t_d, "t_d", (0, (1, 3))))
        for when, name, style in marks:
            if when is not None:
                ax.axvline(when, color="grey", linestyle=style, linewidth=1)
                ax.text(
                    when,
                    1.0,
                    name,
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    va="bottom",
                    fontsize=8,
                )
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].set_xlabel("time since release [s]")
    fig.suptitle(
        f"{result.strategy} catch: {result.outcome} "
        f"(seed {result.seed}, {result.perception} perception)",
        y=0.995,
    )
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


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
