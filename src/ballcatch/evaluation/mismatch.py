"""Mismatch campaigns: the closed loop with the plant's ball differing from the controller's
prior (issue 17, item 4).

A grid point (`MismatchSetting`) is a plant drag scale (the plant's drag constant over the
configured ball's: ``[ball] plant_drag_scale``), a backspin rate r (rev/s) and an estimator
(``[estimation] estimator``). The controller side keeps assuming the configured ball: only the
plant (`ballcatch.sim.world`) reads the drag scale and the spin. With r > 0 the scenario has
``[ball] spin = true`` (Magnus lift and spin decay in the plant) and every throw leaves the
hand with backspin ``2 pi r`` rad/s about the horizontal axis perpendicular to its release
velocity, turned so that the Magnus force (along omega x v) lifts the ball; with
r = 0 the spin is off. The matched point of an estimator (drag scale 1, no spin) is always in
the grid: every other point is compared with it.

It is a grid experiment (`ballcatch.evaluation.grid`): throw ``i`` runs at every point with
the same episode seed, records stream to ``DIR/mismatch_records.jsonl`` in a run directory
(manifest, lock, resume). ``DIR/mismatch.json`` holds per point the catch rate with its Wilson
95 % interval, the outcomes and loss reasons, the median and 90th percentile of the
prediction error at the first contact (``prediction_error_at_catch``: the t_b prediction's;
``prediction_error_at_catch_final``: that of the plan the arm executed, the last adopted
before the contact; m), and the paired difference of the catch rate from the matched point of
the same estimator on the same throws (`paired_difference`: Newcombe's square-and-add
interval for paired proportions). ``DIR/mismatch.png`` shows the catch rate and the prediction
error against the drag scale.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure, write_json
from ballcatch.config import EstimationConfig, ScenarioConfig, field_choices, replace
from ballcatch.evaluation.grid import judged, run_grid
from ballcatch.evaluation.runner import RunOptions
from ballcatch.evaluation.summary import wilson_interval
from ballcatch.sim.distributions import spin_axis
from ballcatch.sim.throws import Throw

#: The estimators a point may name (``[estimation] estimator``).
ESTIMATORS = field_choices(EstimationConfig, "estimator")
#: The percentile of the prediction errors reported beside the median.
PERCENTILE = 90


@dataclass(frozen=True)
class MismatchSetting:
    """One grid point: the plant's drag over the configured ball's, the backspin (rev/s, 0:
    none) and the controller's estimator."""

    drag_scale: float
    spin_rps: float
    estimator: str

    @property
    def key(self) -> str:
        return f"drag{self.drag_scale:g}-spin{self.spin_rps:g}-{self.estimator}"

    @property
    def matched(self) -> bool:
        """Whether the plant's ball is the one the controller assumes."""
        return self.drag_scale == 1.0 and self.spin_rps == 0.0

    @property
    def reference(self) -> MismatchSetting:
        """The matched point of this point's estimator."""
        return MismatchSetting(1.0, 0.0, self.estimator)

    def apply(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """The scenario: the plant's drag and spin (``[ball]``, read by the plant only) and the
        estimator; the rest of the controller's scenario as it is."""
        ball = replace(cfg.ball, plant_drag_scale=self.drag_scale, spin=self.spin_rps > 0.0)
        estimation = replace(cfg.estimation, estimator=self.estimator)
        return replace(cfg, ball=ball, estimation=estimation)

    def apply_throw(self, throw: Throw) -> Throw:
        """The throw with this point's backspin, ``2 pi spin_rps`` rad/s about the backspin
        axis of its release velocity (`ballcatch.sim.distributions.spin_axis`: omega x v points
        up); without spin, the throw with no spin (a spinning throw file or distribution must
        not make the matched point spin)."""
        if self.spin_rps == 0.0:  # no spin at all, whatever the throws carried
            return dataclasses.replace(throw, angular_velocity=np.zeros(3))
        omega = 2.0 * math.pi * self.spin_rps * spin_axis(throw.velocity)
        return dataclasses.replace(throw, angular_velocity=omega)


def grid(
    drag_scales: Sequence[float], spin_rps: Sequence[float], estimators: Sequence[str]
) -> list[MismatchSetting]:
    """The points of a mismatch campaign: every (estimator, spin, drag scale), each
    estimator's matched point first (added if the axes leave it out); repeated values once.

    Raises:
        ValueError: an empty axis, a drag scale not finite and > 0, a spin rate not finite
            and >= 0, or an unknown estimator (the message names the axis).
    """
    for name, values in (("drag scales", drag_scales), ("spin rates", spin_rps),
                         ("estimators", estimators)):  # fmt: skip
        if not values:
            raise ValueError(f"{name}: needs at least one value")
    if any(not math.isfinite(v) or v <= 0.0 for v in drag_scales):
        raise ValueError(f"drag scales: must be finite and > 0, got {list(drag_scales)}")
    if any(not math.isfinite(v) or v < 0.0 for v in spin_rps):
        raise ValueError(f"spin rates: must be finite and >= 0 rev/s, got {list(spin_rps)}")
    unknown = [e for e in estimators if e not in ESTIMATORS]
    if unknown:
        raise ValueError(f"estimators: expected some of {', '.join(ESTIMATORS)}, got {unknown}")
    points: list[MismatchSetting] = []
    for estimator in dict.fromkeys(estimators):
        points.append(MismatchSetting(1.0, 0.0, estimator))
        for spin, drag in itertools.product(dict.fromkeys(spin_rps), dict.fromkeys(drag_scales)):
            point = MismatchSetting(float(drag) + 0.0, float(spin) + 0.0, estimator)  # no -0
            if not point.matched:
                points.append(point)
    keys = [p.key for p in points]
    twins = sorted({k for k in keys if keys.count(k) > 1})
    if twins:
        raise ValueError(f"drag scales / spin rates: values too close to tell apart ({twins})")
    return points


def paired_difference(pairs: Sequence[tuple[bool, bool]], z: float = 1.959964) -> dict:
    """The difference of two catch rates on the same throws, with its 95 % interval.

    ``pairs``: per throw (caught here, caught at the reference). The interval is Newcombe's
    square-and-add interval for paired proportions (Newcombe 1998, method 10; as in Altman
    et al., *Statistics with Confidence*, 2000): the Wilson intervals of the two rates
    combined with the correlation phi of the pairs (continuity-corrected towards 0, 0 when a
    margin is empty). Unlike the normal approximation on the per-throw differences it does
    not collapse to a point when no throw differs.

    Returns:
        ``n``, the counts ``both``, ``only_here``, ``only_reference``, ``neither``, the
        ``difference`` (here minus reference, a fraction; None for no pairs) and ``ci95``
        [low, high] ([-1, 1] for no pairs).
    """
    a = sum(here and ref for here, ref in pairs)
    b = sum(here and not ref for here, ref in pairs)
    c = sum(ref and not here for here, ref in pairs)
    d = len(pairs) - a - b - c
    n = len(pairs)
    counts = {"n": n, "both": a, "only_here": b, "only_reference": c, "neither": d}
    if n == 0:
        return {**counts, "difference": None, "ci95": [-1.0, 1.0]}
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = wilson_interval(a + b, n, z)
    l2, u2 = wilson_interval(a + c, n, z)
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    phi = 0.0
    if margins > 0:
        cross = a * d - b * c
        phi = (cross - n / 2 if cross > n / 2 else min(cross, 0)) / math.sqrt(margins)
    theta = p1 - p2
    low = theta - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2)
                                + (u2 - p2) ** 2))  # fmt: skip
    high = theta + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1)
                                 + (u1 - p1) ** 2))  # fmt: skip
    return {**counts, "difference": theta, "ci95": [max(-1.0, low), min(1.0, high)]}


def _spread(values: list[float]) -> dict:
    """``n``, ``median`` and ``p90`` of some errors (m; None for none)."""
    if not values:
        return {"n": 0, "median": None, f"p{PERCENTILE}": None}
    a = np.asarray(values, dtype=float)
    return {"n": int(a.size), "median": float(np.median(a)),
            f"p{PERCENTILE}": float(np.percentile(a, PERCENTILE))}  # fmt: skip


def summarize_mismatch(points: Sequence[MismatchSetting], records: list[dict], n: int) -> dict:
    """``mismatch.json`` (module docstring): one row per point; ``vs_matched`` is
    `paired_difference` against the point's reference on the throws judged at both."""
    by_point: dict[str, dict[int, dict]] = {}
    for r in records:
        by_point.setdefault(r["point"], {})[r["index"]] = r
    rows = []
    for point in points:
        mine = by_point.get(point.key, {})
        ran = {i: r for i, r in mine.items() if judged(r)}
        caught = sum(r["outcome"] == "caught" for r in ran.values())
        reference = {i: r for i, r in by_point.get(point.reference.key, {}).items() if judged(r)}
        pairs = [(ran[i]["outcome"] == "caught", reference[i]["outcome"] == "caught")
                 for i in sorted(ran.keys() & reference.keys())]  # fmt: skip
        errors = {
            name: _spread([r[name] for r in ran.values() if r.get(name) is not None])
            for name in ("prediction_error_at_catch", "prediction_error_at_catch_final")
        }
        rows.append({
            "key": point.key,
            "drag_scale": point.drag_scale,
            "spin_rps": point.spin_rps,
            "estimator": point.estimator,
            "matched": point.matched,
            "n": len(ran),
            "errors": sum("error" in r for r in mine.values()),
            "caught": caught,
            "rate": caught / len(ran) if ran else None,
            "ci95": wilson_interval(caught, len(ran)),
            "outcomes": dict(Counter(r.get("outcome", "error") for r in mine.values())),
            "reasons": dict(Counter(r["reason"] for r in ran.values() if r["reason"])),
            **errors,
            "vs_matched": paired_difference(pairs),
        })  # fmt: skip
    return {
        "n_throws": n,
        "interval": "Wilson 95 % per rate; vs_matched: Newcombe square-and-add 95 % (paired)",
        "points": rows,
    }


def plot_mismatch(summary: dict, path: Path) -> Path:
    """Left: catch rate (Wilson 95 % bars) against the drag scale, one line per spin rate and
    estimator; right: the median prediction error at the first contact, of the executed plan
    (solid) and of the t_b prediction (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (rate_ax, error_ax) = plt.subplots(1, 2, figsize=(11, 4.2))
    lines = sorted({(r["spin_rps"], r["estimator"]) for r in summary["points"]})
    for number, (spin, estimator) in enumerate(lines):
        rows = sorted((r for r in summary["points"] if (r["spin_rps"], r["estimator"]) ==
                       (spin, estimator)), key=lambda r: r["drag_scale"])  # fmt: skip
        colour = f"C{number % 10}"
        label = f"{estimator}, spin {spin:g} rev/s"
        # lines side by side at each drag scale, so that their bars do not hide each other
        drag = [r["drag_scale"] * 1.03 ** (number - (len(lines) - 1) / 2) for r in rows]
        rate = np.array([np.nan if r["rate"] is None else 100 * r["rate"] for r in rows])
        low = np.array([100 * r["ci95"][0] for r in rows])
        high = np.array([100 * r["ci95"][1] for r in rows])
        rate_ax.errorbar(drag, rate, yerr=[np.clip(rate - low, 0, None), np.clip(high - rate, 0,
                         None)], color=colour, marker="o", capsize=3, label=label)  # fmt: skip
        for name, style in (("prediction_error_at_catch_final", "-"),
                            ("prediction_error_at_catch", "--")):  # fmt: skip
            median = [np.nan if r[name]["median"] is None else 1000 * r[name]["median"]
                      for r in rows]  # fmt: skip
            error_ax.plot(drag, median, style, color=colour, marker="o",
                          label=label if style == "-" else None)  # fmt: skip
    scales = sorted({r["drag_scale"] for r in summary["points"]})
    for ax in (rate_ax, error_ax):
        ax.set_xscale("log")
        ax.set_xticks(scales, [f"{x:g}" for x in scales])
        ax.minorticks_off()
        ax.set_xlabel("plant drag / controller's prior drag")
        ax.grid(True, which="both", alpha=0.3)
    rate_ax.set_ylabel("catch rate [%] (Wilson 95 %)")
    rate_ax.set_ylim(-2, 102)
    rate_ax.legend(fontsize=8)
    error_ax.set_ylabel("median prediction error at the first contact [mm]")
    error_ax.plot([], [], "k-", label="executed plan")
    error_ax.plot([], [], "k--", label="t_b prediction")
    error_ax.legend(fontsize=8)
    fig.suptitle(f"mismatch campaign, {summary['n_throws']} throws per point", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def run_mismatch(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    throws: list[Throw],
    points: Sequence[MismatchSetting],
) -> dict:
    """Run the mismatch campaign (module docstring) into ``out``: ``mismatch_records.jsonl``,
    ``mismatch.json``, ``mismatch.png``; returns the summary. ``cfg``: the controller's
    scenario (default: the built-in one); ``options``: seed, perception, workers, backend,
    ... (`RunOptions`, default its defaults). Each point's matched reference must be among
    ``points`` (`grid` adds them).

    Raises:
        ValueError: a reference missing, or as `run_grid`.
        ConfigError: as `run_grid`.
    """
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()
    keys = {p.key for p in points}
    missing = sorted({p.reference.key for p in points} - keys)
    if missing:
        raise ValueError(f"points: the matched references {missing} are not in the grid")

    def finish(records: list[dict]) -> dict:
        summary = summarize_mismatch(points, records, len(throws))
        summary["seed"] = o.seed
        summary["perception"] = o.perception or cfg.perception.source
        write_json(out / "mismatch.json", summary)
        plot_mismatch(summary, out / "mismatch.png")
        return summary

    return run_grid(out, cfg, o, kind="mismatch", throws=throws, points=points, finish=finish)
