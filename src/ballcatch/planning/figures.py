"""Fig. 3 of the paper: normalised dynamic manipulability w_d over yz-planes of the catch region."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ballcatch.atomic import save_figure
from ballcatch.planning.lut import ManipulabilityTable


def manipulability_planes(
    table: ManipulabilityTable, xs: list[float], resolution: float = 0.01
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """w_d on yz-grids at each x (m): for every point, the w_d of the best plate orientation of
    the table (the one with the highest w_j + w_d); NaN where the plate cannot get there."""
    _, ys, zs, tilts = table.grid.axes()
    y = np.arange(ys[0], ys[-1] + 1e-9, resolution)
    z = np.arange(zs[0], zs[-1] + 1e-9, resolution)
    Y, Z = np.meshgrid(y, z, indexing="xy")
    planes = []
    for x in xs:
        positions = np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()])
        best_score = np.full(Y.size, -np.inf)
        best_wd = np.full(Y.size, np.nan)
        for tilt in tilts:
            normal = table.grid.normal(tilt)  # towards the table's own thrower
            score = table.lookup(positions, normal)
            _, wd = table.lookup_parts(positions, normal)
            better = score > best_score
            best_score[better], best_wd[better] = score[better], wd[better]
        best_wd[best_score <= 0.0] = np.nan
        planes.append(best_wd.reshape(Y.shape))
    return y, z, planes


def plot_manipulability(table: ManipulabilityTable, xs: list[float], path: Path) -> Path:
    """Write the Fig. 3 reproduction: one panel per x, colour = w_d."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    y, z, planes = manipulability_planes(table, xs)
    fig, axes = plt.subplots(
        1, len(xs), figsize=(4.4 * len(xs), 4.4), squeeze=False, layout="constrained"
    )
    image = None
    for ax, x, plane, letter in zip(axes[0], xs, planes, "abcdefgh", strict=False):
        image = ax.pcolormesh(y, z, plane, vmin=0.0, vmax=1.0, cmap="viridis", shading="auto")
        ax.set_title(f"({letter}) x = {x:.2f} m")
        ax.set_xlabel("y [m]")
        ax.set_ylabel("z [m]")
        ax.set_aspect("equal")
    fig.colorbar(image, ax=axes[0].tolist(), label="normalised dynamic manipulability $w_d$")
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
