"""Design by simulation: a grid of compliant-mount settings, each run on the same seeded throws.

Every grid point (stiffness k N/m, damping c N s/m, stroke m) is the scenario with ``[robot]
end_effector = "compliant"`` and those three values; throw ``i`` runs at every point with the
same episode seed (`ballcatch.evaluation.runner.episode_seed`), so the points differ by the
mount alone (common random numbers: a grid experiment, `ballcatch.evaluation.grid`).
``rigid = True`` adds the rigid plate on the same throws as the baseline. Records stream to
``sweep_records.jsonl`` (one line per point and throw, resumed like a campaign);
``sweep.json`` holds per point the catch rate with its Wilson interval, the planner's mismatch
allowance, the loss reasons, the settle-time median and the effective restitution of a 1 m/s
mismatch (an impact test), and names the best point: the highest rate among the points below
`MAX_RESTITUTION` (ties: the lower restitution, then the lower allowance); ``sweep.png`` maps
the catch rate over stiffness and damping, one panel per stroke.

The outcome of a record depends on the throw, the point and the seed only: the local process
pool and Ray give the same records (tests/evaluation/test_sweep.py).
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure, write_json
from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation.grid import judged, run_grid, run_grid_job
from ballcatch.evaluation.runner import RunOptions
from ballcatch.evaluation.summary import wilson_interval
from ballcatch.planning.strategy import mount_allowance
from ballcatch.sim.impact_trial import impact_trial
from ballcatch.sim.throws import Throw

RIGID = "rigid"
#: The effective restitution of a 1 m/s mismatch a chosen mount must stay below (issue 14).
MAX_RESTITUTION = 0.2


@dataclass(frozen=True)
class MountSetting:
    """One grid point: spring rate (N/m), damping (N s/m), stroke (m); or the rigid plate."""

    stiffness: float
    damping: float
    travel: float
    rigid: bool = False

    @property
    def key(self) -> str:
        if self.rigid:
            return RIGID
        return f"k{self.stiffness:g}-c{self.damping:g}-t{self.travel:g}"

    def apply_throw(self, throw: Throw) -> Throw:
        """The throw as it is (a mount changes the scenario only)."""
        return throw

    def apply(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """The scenario with this end effector."""
        if self.rigid:
            return replace(cfg, robot=replace(cfg.robot, end_effector=RIGID))
        robot = replace(
            cfg.robot,
            end_effector="compliant",
            mount_stiffness=self.stiffness,
            mount_damping=self.damping,
            mount_travel=self.travel,
        )
        return replace(cfg, robot=robot)


def grid(
    stiffness: Sequence[float], damping: Sequence[float], travel: Sequence[float], rigid: bool
) -> list[MountSetting]:
    """The settings of a sweep, the rigid baseline first if asked for."""
    for name, values in (("stiffness", stiffness), ("damping", damping), ("travel", travel)):
        if not values:
            raise ValueError(f"{name}: needs at least one value")
        if any(not np.isfinite(v) or v <= 0.0 for v in values):
            raise ValueError(f"{name}: every value must be finite and > 0, got {list(values)}")
    points = [MountSetting(0.0, 0.0, 0.0, rigid=True)] if rigid else []
    points += [
        MountSetting(float(k), float(c), float(t))
        for t, k, c in itertools.product(travel, stiffness, damping)
    ]
    return points


#: One episode of a grid point, as a record (`ballcatch.evaluation.grid.run_grid_job`).
run_sweep_job = run_grid_job


def summarize_sweep(
    cfg: ScenarioConfig,
    points: list[MountSetting],
    records: list[dict],
    n: int,
    restitution: dict | None = None,
) -> dict:
    """``sweep.json`` (module docstring); with ``restitution`` (per key, at 1 m/s) the best
    point is chosen among those below `MAX_RESTITUTION` only."""
    rows = []
    for point in points:
        mine = [r for r in records if r["point"] == point.key and judged(r)]
        caught = sum(r["outcome"] == "caught" for r in mine)
        settle = [r["settle_time_s"] for r in mine if r["settle_time_s"] is not None]
        rows.append(
            {
                "key": point.key,
                "rigid": point.rigid,
                "stiffness": point.stiffness,
                "damping": point.damping,
                "travel": point.travel,
                "allowance": round(mount_allowance(point.apply(cfg)), 4),
                "n": len(mine),
                "errors": sum(r["point"] == point.key and "error" in r for r in records),
                "caught": caught,
                "rate": caught / len(mine) if mine else None,
                "ci95": wilson_interval(caught, len(mine)),
                "reasons": dict(Counter(r["reason"] for r in mine if r["reason"])),
                "settle_median_s": float(np.median(settle)) if settle else None,
            }
        )
    compliant = [r for r in rows if not r["rigid"] and r["rate"] is not None]
    if restitution:
        for r in rows:
            r["restitution_1ms"] = restitution.get(r["key"])
        compliant = [r for r in compliant if (r["restitution_1ms"] or 0.0) < MAX_RESTITUTION]
    best = max(
        compliant,
        key=lambda r: (r["rate"], -(r.get("restitution_1ms") or 0.0), -r["allowance"]),
        default=None,
    )
    return {
        "n_throws": n,
        "max_restitution": MAX_RESTITUTION,
        "points": rows,
        "best": None if best is None else best["key"],
    }


def restitution_at_one_metre_per_second(cfg: ScenarioConfig, points: list[MountSetting]) -> dict:
    """Per grid point the effective restitution of a 1 m/s mismatch onto the held plate
    (`ballcatch.sim.impact_trial`), by key."""
    return {p.key: round(impact_trial(p.apply(cfg), 1.0).restitution, 4) for p in points}


def plot_sweep(summary: dict, path: Path) -> Path:
    """Catch rate over stiffness x damping, one panel per stroke; the rigid rate in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in summary["points"] if not r["rigid"]]
    rigid = next((r for r in summary["points"] if r["rigid"]), None)
    travels = sorted({r["travel"] for r in rows})
    ks = sorted({r["stiffness"] for r in rows})
    cs = sorted({r["damping"] for r in rows})
    width = max(6.5, 4.2 * len(travels) + 1)
    fig, axes = plt.subplots(1, len(travels), figsize=(width, 4.2), squeeze=False)
    image = None
    for ax, travel in zip(axes[0], travels, strict=True):
        rate = np.full((len(cs), len(ks)), np.nan)
        labels = {}
        for r in rows:
            if r["travel"] == travel and r["rate"] is not None:
                cell = cs.index(r["damping"]), ks.index(r["stiffness"])
                rate[cell] = 100 * r["rate"]
                labels[cell] = f"{rate[cell]:.0f}"
                if r.get("restitution_1ms") is not None:
                    labels[cell] += f"\ne {r['restitution_1ms']:.2f}"
                if r["key"] == summary.get("best"):
                    labels[cell] = "best\n" + labels[cell]
        image = ax.imshow(rate, origin="lower", vmin=0, vmax=100, cmap="viridis", aspect="auto")
        for (i, j), text in labels.items():
            ax.text(j, i, text, ha="center", va="center", fontsize=8,
                    color="white" if rate[i, j] < 60 else "black")  # fmt: skip
        ax.set_xticks(range(len(ks)), [f"{k:g}" for k in ks])
        ax.set_yticks(range(len(cs)), [f"{c:g}" for c in cs])
        ax.set_xlabel("stiffness k [N/m]")
        ax.set_ylabel("damping c [N s/m]")
        ax.set_title(f"stroke {1000 * travel:g} mm")
    title = f"catch rate [%], {summary['n_throws']} throws per setting"
    if rigid is not None and rigid["rate"] is not None:
        title += f" (rigid plate: {100 * rigid['rate']:.0f} %)"
    title += "\ne: effective restitution of a 1 m/s mismatch"
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(top=0.8, wspace=0.35)
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), shrink=0.85)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def run_sweep(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    throws: list[Throw],
    points: list[MountSetting],
    impact: bool = True,
) -> dict:
    """Run the sweep (module docstring): writes ``sweep_records.jsonl``, ``sweep.json`` and
    ``sweep.png`` under ``out``; returns the summary. ``options``: seed, perception, workers,
    backend, ... (`RunOptions`, default its defaults). With ``impact`` every point also gets
    an impact test at 1 m/s (`restitution_at_one_metre_per_second`) and the best is chosen
    among those that absorb it (below `MAX_RESTITUTION`). The directory is a run directory
    (`ballcatch.evaluation.grid.run_grid`)."""
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()

    def finish(records: list[dict]) -> dict:
        restitution = restitution_at_one_metre_per_second(cfg, points) if impact else None
        summary = summarize_sweep(cfg, points, records, len(throws), restitution)
        summary["seed"] = o.seed
        summary["perception"] = o.perception or cfg.perception.source
        write_json(out / "sweep.json", summary)
        plot_sweep(summary, out / "sweep.png")
        return summary

    return run_grid(out, cfg, o, kind="sweep", throws=throws, points=points, finish=finish,
                    fn=run_sweep_job)  # fmt: skip
