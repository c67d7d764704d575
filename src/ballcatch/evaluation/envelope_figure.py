"""The catch envelope's figure: the oracle's catchable share and both planners' catch rates
against the arrival speed (`ballcatch.evaluation.envelope`'s ``envelope.json``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure


def plot_envelope(summary: dict, path: Path) -> Path:
    """``envelope.png``: the three shares against the arrival speed, with 95 % intervals."""
    return plot_envelopes({"catch envelope": summary}, path, width=7.0)


def plot_envelopes(summaries: dict[str, dict], path: Path, width: float = 5.5) -> Path:
    """Envelopes of several end effectors (or planners) on the same throws side by side, one
    panel (``width`` inches) per ``summaries`` label (e.g. rigid and compliant)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not summaries:
        raise ValueError("summaries: need at least one envelope")
    fig, axes = plt.subplots(1, len(summaries), figsize=(width * len(summaries), 4), sharey=True,
                             squeeze=False)  # fmt: skip
    for ax, (label, summary) in zip(axes[0], summaries.items(), strict=True):
        _draw_envelope(ax, summary)
        ax.set_title(f"{label}: {summary['n_per_bin']} throws per 0.5 m/s bin", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def _draw_envelope(ax, summary: dict) -> None:
    bins = summary["bins"]
    centre = np.array([(b["speed_low"] + b["speed_high"]) / 2 for b in bins])
    for key, label, color, shift in (
        ("oracle", "catchable (oracle)", "black", 0.0),
        ("default", "caught, default planner", "C0", -0.04),
        ("paper", "caught, the paper's planner", "C3", 0.04),
    ):
        if not any(b[key]["n"] for b in bins):
            continue  # not run (`run_envelope` kinds)
        share = np.array([(b[key].get("share") if key == "oracle" else b[key]["rate"]) or 0.0
                          for b in bins])  # fmt: skip
        ci = np.array([b[key]["ci95"] for b in bins])
        ax.errorbar(centre + shift, 100 * share, yerr=100 * np.abs(ci.T - share), fmt="o-",
                    color=color, capsize=3, label=label)  # fmt: skip
    ax.set_xlabel("arrival speed [m/s]")
    ax.set_ylabel("share of throws [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
