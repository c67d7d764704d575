"""A campaign's report: one self-contained HTML page (``DIR/report.html``).

Everything is inline: the figures are PNG data URIs, the style sheet is in the page, and the
only script is a few inline lines that count the images that loaded (``data-images-loaded``
on ``<body>``) and record script errors (``data-script-errors``), for the headless-browser test.
It works offline.

Figures: catch rate against the ball's speed and height where it crosses the plane
y = ``CROSSING_Y`` in front of the robot (drag-free, from the throw's release state), the
failure reasons, and for one episode of the campaign, run again (results are reproducible),
its prediction at t_b against the measurements (Fig. 4 style) and its ball and plate
trajectories (Fig. 5 style).
"""

from __future__ import annotations

import base64
import html
import io
import json
import tempfile
from pathlib import Path

import numpy as np

from ballcatch.atomic import write_atomic
from ballcatch.evaluation.envelope_figure import plot_envelope
from ballcatch.evaluation.episode_outputs import plot_trajectory
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import throw_from_dict

CROSSING_Y = 0.3  # m, the middle of the catch region in y


#: The pages' style sheet (campaign and fault reports).
_STYLE = """<style>
body { font-family: sans-serif; margin: 2em; max-width: 70em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.7em; text-align: left; }
th { background: #eee; } img { max-width: 100%; } figure { margin: 1em 0; }
</style>"""


def crossing(throw: dict, gravity: float = 9.81) -> tuple[float, float] | None:
    """Speed (m/s) and height (m) of a drag-free ball released in the ``throw`` state where it
    crosses y = CROSSING_Y, or None if it never does."""
    p, v = np.asarray(throw["position"], float), np.asarray(throw["velocity"], float)
    if abs(v[1]) < 1e-9:
        return None
    t = (CROSSING_Y - p[1]) / v[1]
    if t <= 0:
        return None
    z = p[2] + v[2] * t - 0.5 * gravity * t * t
    speed = float(np.linalg.norm(v + np.array([0.0, 0.0, -gravity * t])))
    return speed, float(z)


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def _rate_plot(records: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for r in records:
        c = crossing(r["throw"]) if "result" in r else None
        if c is not None:
            rows.append((*c, r["result"]["outcome"] == "caught"))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    if rows:
        data = np.array(rows)
        for ax, column, label in ((axes[0], 0, "speed [m/s]"), (axes[1], 1, "height [m]")):
            values, caught = data[:, column], data[:, 2]
            edges = np.linspace(values.min(), values.max() + 1e-9, 9)
            index = np.clip(np.digitize(values, edges) - 1, 0, len(edges) - 2)
            centres, rates, counts = [], [], []
            for k in range(len(edges) - 1):
                chosen = index == k
                if chosen.any():
                    centres.append(0.5 * (edges[k] + edges[k + 1]))
                    rates.append(caught[chosen].mean())
                    counts.append(int(chosen.sum()))
            ax.bar(centres, rates, width=0.9 * (edges[1] - edges[0]), color="C2", alpha=0.7)
            for x, y, n in zip(centres, rates, counts, strict=True):
                ax.text(x, y + 0.02, f"n={n}", ha="center", fontsize=7)
            ax.set_ylim(0, 1.1)
            ax.set_xlabel(f"ball {label} at y = {CROSSING_Y} m")
            ax.set_ylabel("catch rate")
            ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _reasons_plot(summary: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reasons = summary["failure_reasons"]
    fig, ax = plt.subplots(figsize=(10, 0.5 + 0.35 * max(1, len(reasons))))
    names = list(reasons)[::-1]
    ax.barh(names, [reasons[n] for n in names], color="C3", alpha=0.7)
    ax.set_xlabel("episodes")
    ax.tick_params(axis="y", labelsize=8)
    fig.tight_layout()
    return _png(fig)


def _episode_plots(record: dict, cfg, table) -> tuple[str, str]:
    """Fig. 4- and Fig. 5-style figures of one episode, run again from its throw and seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = record["result"]
    episode = run_episode(
        cfg, throw_from_dict(record["throw"]), seed=result["seed"],
        perception=result["perception"], table=table,
    )  # fmt: skip
    path = io.BytesIO()
    plot_trajectory(episode, path)
    fig5 = "data:image/png;base64," + base64.b64encode(path.getvalue()).decode()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    m, t = episode.measurements, episode.log.t
    t_b = result["t_b"]
    prediction = episode.catcher.prediction_at_tb
    ahead = None
    if prediction is not None:
        ahead = np.linspace(t_b, min(t[-1], t_b + 1.0), 200)
        horizon = getattr(prediction, "horizon", None)
        if horizon is not None:
            ahead = ahead[ahead <= prediction.t0 + horizon]
        predicted = prediction.state(ahead)[0]
    for ax, axis in zip(axes, "yz", strict=True):
        k = "xyz".index(axis)
        ax.plot(m[:, 0], m[:, 2 + k], ".", markersize=3, color="C1", label="measured")
        ax.plot(t, episode.log.column(f"ball_{axis}"), color="C1", alpha=0.4, label="truth")
        if ahead is not None:
            ax.plot(ahead, predicted[:, k], "--", color="C0", label="prediction at t_b")
            ax.axvline(t_b, color="grey", linestyle=":", linewidth=1)
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time since release [s]")
    error = result["prediction_error_at_catch"]
    fig.suptitle(
        f"the prediction at t_b against the ball; error at the first contact "
        f"{'n/a' if error is None else f'{error * 1000:.0f} mm'}"
    )
    fig.tight_layout()
    return _png(fig), fig5


def _table(rows: list[tuple], header: tuple) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _envelope_section(envelope: dict | None) -> tuple[str, list[tuple[str, str]]]:
    """The envelope's table and figure for the report (empty without one)."""
    if envelope is None:
        return "", []
    rows = [
        (f"{b['speed_low']:.1f}-{b['speed_high']:.1f}",
         f"{b['oracle']['catchable']}/{b['oracle']['n']}",
         f"{b['default']['caught']}/{b['default']['n']}",
         f"{b['paper']['caught']}/{b['paper']['n']}")
        for b in envelope["bins"]
    ]  # fmt: skip
    table = _table(rows, ("arrival speed [m/s]", "catchable (oracle)", "caught, default planner",
                          "caught, the paper's planner"))  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        path = plot_envelope(envelope, Path(tmp) / "envelope.png")
        src = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
    text = (
        f"<h2>Catch envelope</h2><p>{envelope['n_per_bin']} throws per bin, "
        f"{html.escape(str(envelope.get('perception', '')))} perception "
        "(<code>ballcatch experiment envelope</code>)</p>" + table
    )
    return text, [("Catch envelope: catchable share and catch rates", src)]


def write_report(
    out: Path, summary: dict, records: list[dict], cfg, table=None, envelope: dict | None = None
) -> Path:
    """Write ``out/report.html`` for a campaign; returns its path. ``envelope``: an
    ``envelope.json`` summary (`ballcatch.evaluation.envelope`) to show beside it."""
    low, high = summary["catch_rate_ci95"]
    overall = _table(
        [("all", summary["n"], summary["caught"], _pct(summary["catch_rate"]),
          f"{_pct(low)} - {_pct(high)}")]
        + [(name, g["n"], g["caught"], _pct(g["catch_rate"]),
            f"{_pct(g['catch_rate_ci95'][0])} - {_pct(g['catch_rate_ci95'][1])}")
           for name, g in summary["by_strategy"].items() if g["n"]],
        ("strategy", "throws", "caught", "catch rate", "95 % Wilson interval"),
    )  # fmt: skip
    outcome_rows = list(summary["outcomes"].items())
    if summary.get("met"):  # summaries written before it have none
        low_m, high_m = summary["caught_of_met_ci95"]
        outcome_rows.append(
            (f"kept of the {summary['met']} the plate met (95 % Wilson interval "
             f"{_pct(low_m)} - {_pct(high_m)})", _pct(summary["caught_of_met"]))
        )  # fmt: skip
        outcome_rows.append(("episodes with a bounce off the plate (F/T)",
                             summary.get("episodes_with_bounces", 0)))  # fmt: skip
        outcome_rows.append(("re-catches after a bounce", summary.get("recatches", 0)))
    outcomes = _table(outcome_rows, ("outcome", "episodes"))
    reasons = _table(list(summary["failure_reasons"].items()), ("failure reason", "episodes"))
    stats_rows = []
    for key, unit, scale in (("prediction_error_at_catch_m", "mm", 1000.0),
                             ("plan_latency_ms", "ms", 1.0),
                             ("first_plan_latency_ms", "ms", 1.0)):  # fmt: skip
        s = summary.get(key)
        if s:
            stats_rows.append(
                (
                    key,
                    s["n"],
                    f"{s['median'] * scale:.1f} {unit}",
                    f"{s['p95'] * scale:.1f} {unit}",
                    f"{s['max'] * scale:.1f} {unit}",
                )
            )
    settle = summary.get("settle_time_s")
    if settle:  # caught episodes only; summaries written before it have none
        values = [
            "n/a" if settle[k] is None else f"{settle[k]:.2f} s" for k in ("median", "p95", "max")
        ]
        label = f"settle_time_s (caught; {settle['caught_unsettled']} caught never settled)"
        stats_rows.append((label, settle["n"], *values))
    stats = _table(stats_rows, ("figure", "n", "median", "95th percentile", "max"))
    safety = _table(
        [(k, v, summary["episodes_with_safety_events"].get(k, 0))
         for k, v in summary["safety_periods"].items()],
        ("safety event", "control periods", "episodes with it"),
    )  # fmt: skip
    figures = [("Catch rate against ball speed and height", _rate_plot(records))]
    if summary["failure_reasons"]:
        figures.append(("Failure reasons", _reasons_plot(summary)))
    example = next((r for r in records if r.get("result", {}).get("outcome") == "caught"), None)
    example = example or next((r for r in records if "result" in r), None)
    if example is not None:
        fig4, fig5 = _episode_plots(example, cfg, table)
        which = f"throw {example['index']} ({example['result']['outcome']})"
        figures.append((f"Prediction, Fig. 4 style: {which}", fig4))
        figures.append((f"Ball and plate, Fig. 5 style: {which}", fig5))
    envelope_text, envelope_figures = _envelope_section(envelope)
    figures.extend(envelope_figures)
    images = "".join(
        f'<figure><img src="{src}" alt="{html.escape(title)}"><figcaption>'
        f"{html.escape(title)}</figcaption></figure>"
        for title, src in figures
    )
    campaign = html.escape(json.dumps(summary.get("campaign", {})))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>ballcatch campaign report</title>
{_STYLE}
<script>
window.scriptErrors = 0;
window.addEventListener("error", function () {{ window.scriptErrors += 1; }});
window.addEventListener("load", function () {{
  var images = document.images, loaded = 0;
  for (var i = 0; i < images.length; i++) {{
    if (images[i].complete && images[i].naturalWidth > 0) {{ loaded += 1; }}
  }}
  document.body.dataset.imagesTotal = images.length;
  document.body.dataset.imagesLoaded = loaded;
  document.body.dataset.scriptErrors = window.scriptErrors;
}});
</script></head>
<body>
<h1>ballcatch campaign</h1>
<p>{summary["n"]} episodes ({summary["errors"]} crashed); campaign: <code>{campaign}</code></p>
<h2>Catch rate</h2>{overall}
<h2>Outcomes</h2>{outcomes}
<h2>Failure reasons</h2>{reasons}
<h2>Prediction error, planning latency and settle time</h2>{stats}
<h2>Safety events</h2>{safety}
{envelope_text}
<h2>Figures</h2>{images}
</body></html>
"""
    path = out / "report.html"
    write_atomic(path, page)
    return path


def _faults_plot(rows: list[dict]) -> str:
    """Catch rate per fault kind with its 95 % interval, the fault-free rate as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 3.8))
    names = [r["fault"] for r in rows]
    rates = np.array([r["catch_rate"] if r["catch_rate"] is not None else np.nan for r in rows])
    ci = np.array([r["ci95"] for r in rows], dtype=float).reshape(-1, 2)
    colours = ["C2" if name == "none" else "C0" for name in names]
    x = np.arange(len(rows))
    ax.bar(x, 100 * np.nan_to_num(rates), color=colours, alpha=0.75)
    ax.errorbar(x, 100 * np.nan_to_num(rates), yerr=100 * np.abs(ci.T - np.nan_to_num(rates)),
                fmt="none", ecolor="black", capsize=3)  # fmt: skip
    base = next((r for r in rows if r["fault"] == "none"), None)
    if base is not None and base["catch_rate"] is not None:
        ax.axhline(100 * base["catch_rate"], color="C2", linestyle="--", label="no fault")
        ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 0.06))
    for i, r in enumerate(rows):
        ax.text(i, 2, f"n={r['n']}", ha="center", fontsize=7)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("catch rate [%]")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return _png(fig)


def write_faults_report(out: Path, summary: dict) -> Path:
    """Write ``out/report.html`` for a fault campaign (`ballcatch.evaluation.fault_campaign`):
    per fault kind the episodes, catches, catch rate beside the fault-free one, crashes,
    safety violations judged, the supervisor's trips (by kind) and outcomes; returns its path."""
    rows = summary["rows"]
    table = _table(
        [(r["fault"], r["n"], r["caught"], _pct(r["catch_rate"]),
          f"{_pct(r['ci95'][0])} - {_pct(r['ci95'][1])}",
          "" if r.get("vs_none") is None else f"{100 * r['vs_none']:+.1f} pp",
          r["crashes"], r["safety_violations"],
          f"{r.get('safety_trips', 0)}" + "".join(
              f", {k} {v}" for k, v in (r.get("trips_by_kind") or {}).items()),
          ", ".join(f"{k} {v}" for k, v in r["outcomes"].items()))
         for r in rows],
        ("fault", "episodes", "caught", "catch rate", "95 % Wilson interval", "vs no fault",
         "crashes", "safety violations (judged)", "supervisor trips", "outcomes"),
    )  # fmt: skip
    errors = [(r["fault"], e) for r in rows for e in r.get("errors", [])]
    error_text = _table(errors, ("fault", "error")) if errors else "<p>none</p>"
    campaign = html.escape(json.dumps(summary.get("campaign", {})))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>ballcatch fault campaign</title>
{_STYLE}</head>
<body>
<h1>ballcatch fault campaign</h1>
<p>The same throws and episode seeds under every fault kind; <code>none</code> is the
fault-free baseline. Campaign: <code>{campaign}</code></p>
<h2>Catch rate per fault</h2>{table}
<figure><img src="{_faults_plot(rows)}" alt="Catch rate per fault kind">
<figcaption>Catch rate per fault kind (95 % Wilson intervals); dashed: no fault</figcaption>
</figure>
<h2>Crashes</h2>{error_text}
</body></html>
"""
    return write_atomic(out / "report.html", page)
