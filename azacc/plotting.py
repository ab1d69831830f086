"""Maps of J and J_k with matplotlib. Imported on demand: the numerical core never imports it.

A new figure is made with pyplot, so that it shows inline in notebooks and with `plt.show()`;
pass `ax` to draw into a figure of your own.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import FormatStrFormatter, MaxNLocator
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ._grid import GridMap
from ._units import from_rad

__all__ = ["plot_map", "criterion_label"]


def criterion_label(radar: str | None) -> str:
    """"J" or "J_k (radar NAME)" for titles and colour bars."""
    return "J" if radar is None else f"J_k (radar {radar})"


def plot_map(
    grid: GridMap,
    radar: str | int | None = None,
    *,
    unit: str = "deg",
    title: str | None = None,
    levels: int = 20,
    upper_percentile: float = 90.0,
    ax: Axes | None = None,
) -> Figure:
    """Filled contours of J (or J_k of `radar`) with the radars marked and named.

    Colour levels run from the minimum to the `upper_percentile` of the finite values (the
    criterion grows without bound near a radar; higher values share the top colour). Points where
    the criterion is infinite (degenerate geometry) are left grey, with a legend entry.

    **Arguments:**

    - `grid`: a `GridMap` from `evaluate_grid`.
    - `radar`: None for J, or a radar's name or index for its J_k.
    - `unit`: angle unit of the colour bar: "deg", "arcmin", "mrad" or "rad".
    - `title`: the axes title (default: the criterion's name).
    - `levels`: number of colour levels.
    - `upper_percentile`: percentile of the finite values at the top of the colour scale.
    - `ax`: axes to draw into; a new figure by default.

    **Returns:**

    The matplotlib `Figure`.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.5, 8.0), layout="constrained")
    else:
        fig = ax.figure
    name = grid.names[radar] if isinstance(radar, int) else radar
    values = from_rad(grid.criterion(radar), unit)
    finite = np.isfinite(values)
    if not finite.any():
        raise ValueError("the criterion is infinite over the whole map (degenerate geometry)")
    low = values[finite].min()
    high = max(np.percentile(values[finite], upper_percentile), low * (1 + 1e-6))
    ax.set_facecolor("0.75")
    contours = ax.contourf(
        grid.x, grid.y, np.ma.masked_invalid(values), levels=np.linspace(low, high, levels + 1),
        cmap="viridis", extend="max",
    )  # fmt: skip
    ticks = [t for t in MaxNLocator(7).tick_values(low, high) if low <= t <= high]
    cbar = fig.colorbar(contours, ax=ax, shrink=0.85, ticks=ticks, format=FormatStrFormatter("%.4g"))
    cbar.set_label(f"{criterion_label(name)}, {unit}")
    ax.plot(grid.positions[:, 0], grid.positions[:, 1], "^", color="red", mec="black", ms=9, label="radar")
    span = max(grid.x[-1] - grid.x[0], grid.y[-1] - grid.y[0])
    for k, ((px, py), radar_name) in enumerate(zip(grid.positions, grid.names)):
        # Stack the labels of radars that share a site (closer than 3 % of the map) downwards.
        near = np.hypot(*(grid.positions[:k] - (px, py)).T) < 0.03 * span
        ax.annotate(radar_name, (px, py), xytext=(6, 6 - 18 * int(near.sum())), textcoords="offset points",
                    fontsize=11, fontweight="bold", color="white",
                    bbox=dict(boxstyle="round,pad=0.2", fc="black", alpha=0.6, lw=0))  # fmt: skip
    bx, by, _ = grid.best(radar)
    ax.plot([bx], [by], "*", color="white", mec="black", ms=16, label="best point")
    handles, labels = ax.get_legend_handles_labels()
    if not finite.all():
        handles.append(Patch(facecolor="0.75", edgecolor="0.4", label="∞ (degenerate geometry)"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncols=len(handles), frameon=False)
    ax.set_xlim(grid.x[0], grid.x[-1])
    ax.set_ylim(grid.y[0], grid.y[-1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (east), km")
    ax.set_ylabel("y (north), km")
    ax.set_title(title if title is not None else criterion_label(name))
    return fig
