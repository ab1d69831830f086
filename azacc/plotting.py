"""Maps of J and J_k with matplotlib. Imported on demand: the numerical core never imports it.

A new figure is made with pyplot, so that it shows inline in notebooks and with `plt.show()`;
pass `ax` to draw into a figure of your own.
"""

from typing import NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FormatStrFormatter, MaxNLocator

from ._design.constraints import polygon_signed_distance
from ._engine.biases import display_unit, to_display
from ._engine.criterion import criterion_label
from ._limits import check_count
from ._maps.grid import GridMap

__all__ = [
    "criterion_label",
    "draw_graticule",
    "plot_convergence",
    "plot_correlations",
    "plot_design",
    "plot_difference",
    "plot_flight",
    "plot_map",
    "plot_monitoring",
    "plot_registration_map",
    "plot_residuals",
    "plot_traffic",
    "plot_zones",
    "set_title",
]


def set_title(ax: Axes, text: str) -> None:
    """The axes title, wrapped at word boundaries to the axes' width, so that a long one (a
    criterion, a scenario's name, a schedule) is never clipped at the figure's edges."""
    import textwrap

    fig = ax.figure
    # The axes' width before the layout has run understates it: take its share of the figure,
    # at least 80 % (a map beside its colour bar), as the room the centred title has.
    width_pt = max(ax.get_position().width, 0.8) * fig.get_figwidth() * 72
    size = plt.rcParams["axes.titlesize"]
    size = size if isinstance(size, (int, float)) else 12.0 * {"large": 1.2, "x-large": 1.44}.get(size, 1.0)
    chars = max(20, int(width_pt / (0.55 * size)))  # a proportional font's mean advance: ~0.55 em
    ax.set_title("\n".join(textwrap.wrap(str(text), chars)) if len(str(text)) > chars else text)


def _figure(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """A new figure of `figsize` inches with its axes, or the figure of the caller's `ax`."""
    if ax is None:
        return plt.subplots(figsize=figsize, layout="constrained")
    return ax.figure, ax


# A radar's name over a map's colours: white on a dark box. On plain axes: black, unboxed.
_BOXED = dict(color="white", bbox=dict(boxstyle="round,pad=0.2", fc="black", alpha=0.6, lw=0))


def _name_radars(ax: Axes, positions, names, *, boxed: bool = True, stack: float = 0.0) -> None:
    """Each radar's name beside its site. `stack` > 0 (km): the names of radars that share a site
    (closer than `stack`) are stacked downwards instead of drawn over each other."""
    positions = np.asarray(positions, np.float64)
    for k, ((px, py), name) in enumerate(zip(positions, names)):
        near = int((np.hypot(*(positions[:k] - (px, py)).T) < stack).sum()) if stack > 0 else 0
        ax.annotate(
            name,
            (px, py),
            xytext=(6, 6 - 18 * near),
            textcoords="offset points",
            fontsize=11,
            fontweight="bold",
            **(_BOXED if boxed else {}),
        )


def _circles(ax: Axes, positions, radii, styles) -> None:
    """A circle of each finite radius > 0 in `radii` (km) about its radar's site in `positions`;
    `styles[k]`: the `plot` keywords of radar k's circle."""
    angle = np.linspace(0, 2 * np.pi, 181)
    for (px, py), radius, style in zip(np.asarray(positions, np.float64), radii, styles):
        if np.isfinite(radius) and radius > 0:
            ax.plot(px + radius * np.sin(angle), py + radius * np.cos(angle), **style)


def _coverage_limit(scene, altitude) -> np.ndarray:
    """(M,) km, how far each radar sees a target at `altitude` km (None: its instrumented range)."""
    from ._engine.coverage import Coverage, reach

    return reach(scene, Coverage(altitude))


def _fit_to(ax: Axes, points) -> None:
    """Axis limits around every point of `points` (N, 2) km, with a margin."""
    lo, hi = np.min(points, 0), np.max(points, 0)
    pad = 0.08 * float(np.max(hi - lo)) + 10
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)


def _plane_axes(ax: Axes, plane, color: str = "white") -> None:
    """Equal km axes, labelled east and north, with the `plane`'s graticule (None: none)."""
    ax.set_aspect("equal")
    ax.set_xlabel("x (east), km")
    ax.set_ylabel("y (north), km")
    if plane is not None:
        draw_graticule(ax, plane, color=color)


def _legend_below(ax: Axes, handles=None, ncols: int | None = None) -> None:
    """The legend in one band under the axes (`handles`: default the axes' labelled artists)."""
    handles = ax.get_legend_handles_labels()[0] if handles is None else handles
    ncols = (len(handles) if len(handles) <= 3 else 2) if ncols is None else ncols
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncols=ncols, frameon=False)


def plot_map(
    grid: GridMap,
    radar: str | int | None = None,
    *,
    unit: str = "deg",
    title: str | None = None,
    levels: int = 20,
    upper_percentile: float = 90.0,
    vmax: float | None = None,
    label: str | None = None,
    plane=None,
    allowed=None,
    ax: Axes | None = None,
) -> Figure:
    """Filled contours of J (or J_k of `radar`) with the radars marked and named.

    Colour levels run from the minimum to the `upper_percentile` of the finite values (the
    criterion grows without bound near a radar; higher values share the top colour). Points where
    the criterion is infinite are left grey, with a legend entry for the cause: seen by too few
    radars (hatched), not seen by a radar the criterion counts (dotted, `GridMap.unseen`), or the
    geometry.

    **Arguments:**

    - `grid`: a `GridMap` from `evaluate_grid`.
    - `radar`: None for J, or a radar's name or index for its J_k.
    - `unit`: angle unit of the colour bar: "deg", "arcmin", "mrad" or "rad" (maps of other
      kinds are drawn in their display unit: m, ppm, ms).
    - `title`: the axes title (default: the criterion's name).
    - `levels`: number of colour levels.
    - `upper_percentile`: percentile of the finite values at the top of the colour scale
      (higher values share the top colour; the colour bar says so).
    - `vmax`: the top of the colour scale in the display unit, instead of the percentile.
    - `label`: the quantity's name on the colour bar (default: the criterion's).
    - `plane`: a `TangentPlane` (geodetic scenarios): draws a latitude/longitude graticule over
      the km axes (`draw_graticule`).
    - `allowed`: (ny, nx) booleans, where the best point may lie (a design's constraints): the
      star marks the best allowed node, "best allowed point" in the legend. None: anywhere.
    - `ax`: axes to draw into; a new figure by default.

    **Returns:**

    The matplotlib `Figure`.
    """
    levels = check_count(levels, "levels")
    fig, ax = _figure(ax, (7.5, 8.0))
    name = grid.names[radar] if isinstance(radar, int) else radar
    values = to_display(grid.kind, grid.criterion(radar), unit)
    unit = display_unit(grid.kind, unit)
    finite = np.isfinite(values)
    if not finite.any():
        raise ValueError(f"the criterion is infinite over the whole map: {grid.why_infinite(radar)}")
    scale = _ColourScale.of(values[finite], vmax, upper_percentile, unit)
    ax.set_facecolor("0.75")
    contours = ax.contourf(
        grid.x,
        grid.y,
        np.ma.masked_invalid(values),
        levels=np.linspace(scale.low, scale.high, levels + 1),
        cmap="viridis",
        extend="max",
    )
    cbar = fig.colorbar(contours, ax=ax, shrink=0.85, ticks=scale.ticks(), format=FormatStrFormatter("%.4g"))
    cbar.set_label(scale.label(f"{label or criterion_label(name, grid.kind)}, {unit}"))
    ax.plot(grid.positions[:, 0], grid.positions[:, 1], "^", color="red", mec="black", ms=9, label="radar")
    span = max(grid.x[-1] - grid.x[0], grid.y[-1] - grid.y[0])
    _name_radars(ax, grid.positions, grid.names, stack=0.03 * span)
    bx, by, best = grid.best(radar, allowed)
    if np.isfinite(best) and not scale.flat:  # on a constant map the "best" point is rounding noise
        # Drawn above everything and unclipped, so that a best point on the map's edge shows whole.
        what = "best point" if allowed is None or np.all(allowed) else "best allowed point"
        ax.plot([bx], [by], "*", color="white", mec="black", ms=16, label=what, clip_on=False, zorder=5)
    handles = ax.get_legend_handles_labels()[0] + _mark_infinite(ax, grid, radar, finite)
    _legend_below(ax, handles)
    ax.set_xlim(grid.x[0], grid.x[-1])
    ax.set_ylim(grid.y[0], grid.y[-1])
    _plane_axes(ax, plane)
    set_title(ax, title if title is not None else criterion_label(name))
    return fig


class _ColourScale(NamedTuple):
    """A map's colour scale, display units: from the minimum `low` to `high` (the percentile or
    the caller's `vmax`), `top` the maximum, `flat` a (nearly) constant map, `clipped` how the
    top was chosen."""

    low: float
    high: float
    top: float
    flat: bool
    clipped: str

    @classmethod
    def of(cls, finite: np.ndarray, vmax, upper_percentile: float, unit: str) -> "_ColourScale":
        low, top = float(finite.min()), float(finite.max())
        if vmax is not None:
            if not (np.isfinite(vmax) and vmax > low):
                raise ValueError(f"vmax must be a number above the map's minimum {low:.4g} {unit}")
            high, clipped = float(vmax), f"clipped at {vmax:.4g}"
        else:
            high = float(np.percentile(finite, upper_percentile))
            clipped = f"clipped at its {upper_percentile:g}th percentile"
        flat = high <= low * (1 + 1e-6) or top <= low * (1 + 1e-9)
        return cls(low, max(high, low * (1 + 1e-6) + 1e-300), top, flat, clipped)

    def ticks(self) -> list[float]:
        ticks = [t for t in MaxNLocator(7).tick_values(self.low, self.high) if self.low <= t <= self.high]
        if self.flat or len({f"{t:.4g}" for t in ticks}) < len(ticks):
            return [self.low]  # a (nearly) constant map: one tick, not seven equal labels
        return ticks

    def label(self, text: str) -> str:
        """The colour bar's label `text`, with the clipping said where values lie above it."""
        return text + (
            f" (scale {self.clipped}; max {self.top:.4g})" if self.top > self.high and not self.flat else ""
        )


def _mark_infinite(ax: Axes, grid: GridMap, radar, finite: np.ndarray) -> list:
    """Hatch the map's infinite points by cause and return their legend entries: seen by too
    few radars, not seen by a radar the criterion counts, the geometry (each shown only where it
    covers more than 0.1 % of the map)."""
    handles = []
    few = grid.too_few()
    if few is not None and few.any():
        ax.contourf(grid.x, grid.y, few.astype(float), levels=[0.5, 1.5], colors="none", hatches=["///"])
        what = "seen by no radar" if grid.needs == 1 else f"seen by < {grid.needs} radars"
        handles.append(Patch(facecolor="0.75", edgecolor="0.2", hatch="///", label=what))
    unseen = grid.unseen(radar)
    if unseen is not None and np.mean(unseen) > 1e-3:
        ax.contourf(grid.x, grid.y, unseen.astype(float), levels=[0.5, 1.5], colors="none", hatches=["..."])
        handles.append(
            Patch(facecolor="0.75", edgecolor="0.2", hatch="...", label="∞ (a radar does not see it)")
        )
    explained = finite | (few if few is not None else False) | (unseen if unseen is not None else False)
    if np.mean(~explained) > 1e-3:
        handles.append(Patch(facecolor="0.75", edgecolor="0.4", label="∞ (degenerate geometry)"))
    return handles


def _graticule_step(span_deg: float) -> float:
    for step in (0.1, 0.2, 0.25, 0.5, 1, 2, 5, 10, 15, 30):
        if span_deg / step <= 8:
            return step
    return 30.0


def draw_graticule(ax: Axes, plane, *, color: str = "white") -> None:
    """Parallels and meridians of the WGS84 ellipsoid, projected on the tangent `plane`, over the
    km axes of `ax` (labelled at the axes' edges). A round step gives about 4–8 lines each way."""
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    edge = np.linspace(0, 1, 41)
    frame = np.concatenate(
        [
            np.stack([x0 + (x1 - x0) * edge, np.full_like(edge, y0)], -1),
            np.stack([x0 + (x1 - x0) * edge, np.full_like(edge, y1)], -1),
            np.stack([np.full_like(edge, x0), y0 + (y1 - y0) * edge], -1),
            np.stack([np.full_like(edge, x1), y0 + (y1 - y0) * edge], -1),
            [[(x0 + x1) / 2, (y0 + y1) / 2]],
        ]
    )
    lat, lon = plane.to_geodetic(frame)
    lat_lo, lat_hi, lon_lo, lon_hi = lat.min(), lat.max(), lon.min(), lon.max()
    style = dict(color=color, lw=0.6, alpha=0.7, ls="--")
    fine = np.linspace(0, 1, 200)
    step = _graticule_step(lat_hi - lat_lo)
    for value in np.arange(np.ceil(lat_lo / step) * step, lat_hi, step):
        line = plane.to_plane(np.full_like(fine, value), lon_lo + (lon_hi - lon_lo) * fine)
        ax.plot(line[:, 0], line[:, 1], **style)
        inside = (line[:, 0] >= x0) & (line[:, 0] <= x1) & (line[:, 1] >= y0) & (line[:, 1] <= y1)
        if inside.any():
            i = np.flatnonzero(inside)[0]
            ax.annotate(
                f"{value:g}°N" if value >= 0 else f"{-value:g}°S",
                line[i],
                fontsize=8,
                color=color,
                xytext=(3, 3),
                textcoords="offset points",
            )
    step = _graticule_step(lon_hi - lon_lo)
    for value in np.arange(np.ceil(lon_lo / step) * step, lon_hi, step):
        line = plane.to_plane(lat_lo + (lat_hi - lat_lo) * fine, np.full_like(fine, value))
        ax.plot(line[:, 0], line[:, 1], **style)
        inside = (line[:, 0] >= x0) & (line[:, 0] <= x1) & (line[:, 1] >= y0) & (line[:, 1] <= y1)
        if inside.any():
            i = np.flatnonzero(inside)[0]
            east = ((value + 180) % 360) - 180
            ax.annotate(
                f"{east:g}°E" if east >= 0 else f"{-east:g}°W",
                line[i],
                fontsize=8,
                color=color,
                xytext=(3, 3),
                textcoords="offset points",
            )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def plot_difference(
    exact: GridMap,
    reference: GridMap,
    radar: str | int | None = None,
    *,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Relative difference exact / reference − 1 of J (or J_k), in %, on a diverging colour scale
    symmetric about 0: for example the real scan schedule (eq. 5) against the balanced closed
    form (8). Points where either is infinite are grey."""
    fig, ax = _figure(ax, (7.5, 8.0))
    a, b = exact.criterion(radar), reference.criterion(radar)
    both = np.isfinite(a) & np.isfinite(b)
    if not both.any():
        raise ValueError("the criterion is infinite over the whole map in one of the grids")
    diff = np.where(both, 100 * (a / np.where(both, b, 1) - 1), np.nan)
    top = max(float(np.nanpercentile(np.abs(diff), 99.5)), 1e-12)
    ax.set_facecolor("0.75")
    mesh = ax.pcolormesh(
        exact.x, exact.y, np.ma.masked_invalid(diff), cmap="RdBu_r", vmin=-top, vmax=top, shading="nearest"
    )
    name = exact.names[radar] if isinstance(radar, int) else radar
    cbar = fig.colorbar(mesh, ax=ax, shrink=0.85, extend="both")
    cbar.set_label(f"{criterion_label(name)}: exact / closed form − 1, %")
    ax.plot(exact.positions[:, 0], exact.positions[:, 1], "^", color="red", mec="black", ms=9)
    _name_radars(ax, exact.positions, exact.names, boxed=False)
    ax.set_xlim(exact.x[0], exact.x[-1])
    ax.set_ylim(exact.y[0], exact.y[-1])
    _plane_axes(ax, None)
    set_title(ax, title if title is not None else f"{criterion_label(name)}: real schedule against balanced")
    return fig


def _allowed_nodes(grid: GridMap, bounds, polygon) -> np.ndarray | None:
    """(ny, nx) the map's nodes inside the box `bounds` and the `polygon` (None: no constraint)."""
    if bounds is None and polygon is None:
        return None
    nx, ny = np.meshgrid(grid.x, grid.y)
    allowed = np.ones(nx.shape, dtype=bool)
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        allowed &= (nx >= x0) & (nx <= x1) & (ny >= y0) & (ny <= y1)
    if polygon is not None:
        distance = np.asarray(polygon_signed_distance(np.stack([nx, ny], -1), np.asarray(polygon)))
        allowed &= distance <= 1e-9
    return allowed


def plot_design(
    grid: GridMap,
    *,
    unit: str = "deg",
    radar: str | int | None = None,
    label: str | None = None,
    title: str | None = None,
    old_sites=None,
    new_sites=None,
    region_box=None,
    bounds=None,
    polygon=None,
    zone_points=None,
    ax: Axes | None = None,
) -> Figure:
    """A map (`plot_map`) with a design drawn on it: moved sites with arrows, boxes, a polygon.

    **Arguments:** as `plot_map`, and

    - `old_sites`, `new_sites`: (K, 2) km, radars before and after optimisation (arrows between).
    - `region_box`: (xmin, xmax, ymin, ymax) km of the region of interest (solid outline).
    - `bounds`: (xmin, xmax, ymin, ymax) km where sites or zones may lie (dashed outline).
    - `polygon`: (V, 2) km allowed polygon (dotted outline).
    - `zone_points`: (S, 2) km, the points the starts of a zone optimisation converged to.
    """
    allowed = _allowed_nodes(grid, bounds, polygon)
    fig = plot_map(grid, radar, unit=unit, title=title, label=label, allowed=allowed, ax=ax)
    ax = fig.axes[0] if ax is None else ax

    def outline(box, **style):
        x0, x1, y0, y1 = box
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], **style)

    if region_box is not None:
        halo = [patheffects.withStroke(linewidth=4, foreground="black")]
        outline(region_box, color="white", lw=2, path_effects=halo, label="region of interest")
    if bounds is not None:
        outline(bounds, color="orange", lw=1.5, ls="--", label="allowed box")
    if polygon is not None:
        poly = np.vstack([polygon, polygon[:1]])
        ax.plot(poly[:, 0], poly[:, 1], color="cyan", lw=1.5, ls=":", label="allowed polygon")
    if zone_points is not None:
        ax.plot(*np.asarray(zone_points).T, "o", ms=4, mfc="none", mec="white", label="ends of starts")
    if old_sites is not None and new_sites is not None:
        old, new = np.asarray(old_sites), np.asarray(new_sites)
        ax.plot(*old.T, "^", ms=10, mfc="none", mec="red", mew=2, label="old site")
        for (x0, y0), (x1, y1) in zip(old, new):
            if np.hypot(x1 - x0, y1 - y0) > 0:
                ax.annotate("", (x1, y1), (x0, y0), arrowprops=dict(arrowstyle="-|>", color="red", lw=2))
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(
        handles=handles,
        labels=labels,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.07),
        ncols=min(3, len(handles)),
        frameon=False,
    )
    return fig


def plot_convergence(
    history, *, label: str = "objective", best: int | None = None, ax: Axes | None = None
) -> Figure:
    """Convergence of a multi-start optimisation: each start's excess over the best final value.

    **Arguments:**

    - `history`: (steps + 1, starts) objective after each step (any unit).
    - `label`: the objective's name; `best`: the index of the reported start (drawn bold).
    - `ax`: axes to draw into; a new figure by default.
    """
    fig, ax = _figure(ax, (7, 4.5))
    history = np.asarray(history, dtype=np.float64)
    finite = np.isfinite(history)
    target = np.min(history[finite]) if finite.any() else 1.0
    excess = np.clip((history - target) / abs(target), 1e-16, None)
    steps = np.arange(history.shape[0])
    ax.semilogy(steps, excess, color="0.6", lw=0.8)
    if best is not None:
        ax.semilogy(steps, excess[:, best], color="C3", lw=2.5, label="reported start")
        ax.legend()
    ax.set_xlabel("step")
    ax.set_ylabel(f"({label} − best) / best")
    ax.set_title(f"Convergence of {history.shape[1]} starts")
    ax.grid(True, which="major", alpha=0.3)
    return fig


def plot_traffic(
    scene,
    routes,
    forecast,
    *,
    radar: str | None = None,
    kind: str | None = None,
    plane=None,
    unit: str = "deg",
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Where the bias information of opportunity traffic comes from: the routes coloured by their
    share of one radar's information, over the radars and their coverage.

    **Arguments:**

    - `scene`: the radars (sites; `max_range` and antenna heights for the coverage circles).
    - `routes`: the routes of the forecast (`waypoints` (W, 2) km, `flights_per_hour`,
      `altitude_km`); line widths grow with the flights per hour.
    - `forecast`: a `TrafficForecast` (`azacc._design.traffic.time_to_target`) of these routes.
    - `radar`: the radar whose information is shown (default: the weakest for `kind`).
    - `kind`: the bias kind (default: the forecast's first).
    - `plane`: a `TangentPlane`, to draw parallels and meridians; None for km axes only.
    - `unit`: angle unit of σ in the title (azimuth biases).
    - `title`: the axes title (default: the radar, its σ after 1 h and the hours to the target).
    - `ax`: axes to draw into; a new figure by default.
    """
    kind = forecast.kinds[0] if kind is None else kind
    if kind not in forecast.kinds:
        raise ValueError(f"kind {kind!r} is not in the forecast (kinds: {', '.join(forecast.kinds)})")
    radar = forecast.weakest[kind] if radar is None else radar
    if radar not in forecast.names:
        raise ValueError(f"unknown radar {radar!r}; the forecast has {', '.join(forecast.names)}")
    j, k = forecast.kinds.index(kind), forecast.names.index(radar)
    routes = list(routes)
    if len(routes) != len(forecast.route_names):
        raise ValueError(f"{len(routes)} routes given, the forecast has {len(forecast.route_names)}")
    fig, ax = _figure(ax, (8.0, 7.5))
    cbar = _draw_routes(fig, ax, routes, 100 * np.asarray(forecast.share[:, j, k], np.float64))
    cbar.set_label(f"share of radar {radar}'s {kind} information, %")
    pos = np.asarray(scene.positions, np.float64)
    altitudes = [r.altitude_km for r in routes if getattr(r, "altitude_km", None) is not None]
    # The horizon at the lowest flight level drawn, where it is nearer.
    limit = _coverage_limit(scene, min(altitudes) if altitudes else None)
    chosen = np.arange(len(pos)) == k
    _circles(
        ax, pos, limit, [dict(color="C3" if c else "0.55", lw=1.4 if c else 0.8, ls="--") for c in chosen]
    )
    for (px, py), c in zip(pos, chosen):
        ax.plot(px, py, "^", color="red" if c else "white", mec="black", ms=10 if c else 8)
    _name_radars(ax, pos, scene.names, boxed=False)
    _fit_to(ax, np.vstack([pos] + [np.asarray(r.waypoints, np.float64) for r in routes]))
    _plane_axes(ax, plane, "0.4")
    set_title(ax, _traffic_title(forecast, kind, radar, unit) if title is None else title)
    return fig


def _draw_routes(fig: Figure, ax: Axes, routes, share):
    """The routes coloured by `share` (R,) % with a colour bar (returned), wider the more flights
    an hour, and an arrow at each route's end for the direction of flight."""
    from matplotlib.collections import LineCollection

    flights = np.array([float(r.flights_per_hour) for r in routes])
    widths = 1.0 + 3.0 * flights / max(float(flights.max()), 1e-300)
    segments, colours, lws = [], [], []
    for r, route in enumerate(routes):
        w = np.asarray(route.waypoints, np.float64)
        segments.extend(np.stack([w[:-1], w[1:]], 1))
        colours.extend([share[r]] * (len(w) - 1))
        lws.extend([widths[r]] * (len(w) - 1))
    lines = LineCollection(segments, cmap="viridis", linewidths=lws, capstyle="round")
    lines.set_array(np.asarray(colours))
    lines.set_clim(0, max(float(np.max(share)), 1e-9))
    ax.add_collection(lines)
    for route in routes:
        w = np.asarray(route.waypoints, np.float64)
        ax.annotate("", w[-1], w[-1] - 0.04 * (w[-1] - w[-2]), arrowprops=dict(arrowstyle="-|>", color="0.3"))
    return fig.colorbar(lines, ax=ax, shrink=0.85)


def _traffic_title(forecast, kind: str, radar: str, unit: str) -> str:
    """The radar, its σ after an hour of the traffic, and the hours to the forecast's target."""
    j, k = forecast.kinds.index(kind), forecast.names.index(radar)
    sigma = float(to_display(kind, forecast.sigma_1h[j, k], unit))
    shown = f"{sigma:.3g} {display_unit(kind, unit)}" if np.isfinite(sigma) else "not estimable"
    title = f"Radar {radar}, {kind}: σ after 1 h {shown}"
    if kind in forecast.hours:
        hours = float(forecast.hours[kind][k])
        title += f", target in {hours:.3g} h" if np.isfinite(hours) else ", target never reached"
    return title


def plot_flight(
    scene,
    plan,
    *,
    altitude=None,
    plane=None,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """A calibration flight plan over the radars and their coverage: zone legs bold, transits
    dashed, waypoints numbered in flying order, the direction of flight arrowed.

    **Arguments:**

    - `scene`: the radars (sites; `max_range`, `min_range` and antenna heights for coverage).
    - `plan`: a `FlightPlan` (`azacc._design.flight.plan_flight`).
    - `altitude`: the flight altitude, km, for the radar horizon (default: the plan's).
    - `plane`: a `TangentPlane`, to draw parallels and meridians; None for km axes only.
    - `title`: the axes title (default: the plan's distance and time).
    - `ax`: axes to draw into; a new figure by default.
    """
    fig, ax = _figure(ax, (8.0, 7.5))
    pos = np.asarray(scene.positions, np.float64)
    limit = _coverage_limit(scene, plan.altitude if altitude is None else altitude)
    edge = dict(color="C2", lw=0.9, alpha=0.8)
    for radii in (limit, np.asarray(scene.min_range, np.float64)):
        _circles(ax, pos, radii, [edge] * len(pos))
    if ax.lines:
        ax.lines[0].set_label("coverage edge")
    ax.plot(*pos.T, "^", color="white", mec="black", ms=9, label="radar")
    _name_radars(ax, pos, scene.names, boxed=False)
    w = np.asarray(plan.waypoints, np.float64)
    _draw_legs(ax, w, plan.leg_names)
    _fit_to(ax, np.vstack([pos, w]))
    _plane_axes(ax, plane, "0.4")
    _legend_below(ax, ncols=3)
    set_title(
        ax, f"{title or 'Calibration flight'}: {plan.total_distance:.0f} km, {plan.total_time / 60:.0f} min"
    )
    return fig


def _draw_legs(ax: Axes, w: np.ndarray, leg_names) -> None:
    """The flight's legs between the waypoints `w` (L + 1, 2) km: zone legs bold, transits dashed,
    an arrow midway along each, the waypoints numbered in flying order."""
    labelled = set()
    for i, name in enumerate(leg_names):
        zone = name != "transit"
        label = "zone leg" if zone else "transit"
        ax.plot(
            w[i : i + 2, 0],
            w[i : i + 2, 1],
            color="C3" if zone else "C0",
            lw=3.0 if zone else 1.3,
            ls="-" if zone else "--",
            label=None if label in labelled else label,
        )
        labelled.add(label)
        if np.hypot(*(w[i + 1] - w[i])) > 0:
            mid = (w[i] + w[i + 1]) / 2
            ax.annotate(
                "", mid + 0.02 * (w[i + 1] - w[i]), mid, arrowprops=dict(arrowstyle="-|>", color="0.2")
            )
    for i, (x, y) in enumerate(w):
        ax.annotate(str(i), (x, y), xytext=(4, -10), textcoords="offset points", fontsize=8, color="0.2")
    ax.plot(*w.T, "o", color="0.2", ms=3)


def plot_zones(
    scene,
    zones,
    *,
    altitude=None,
    seen=None,
    bounds=None,
    plane=None,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    """A calibration campaign on a map: the radars, their coverage, and the zones, numbered.

    **Arguments:**

    - `scene`: the radars (sites, names; `max_range` and antenna heights for the coverage).
    - `zones`: a `ZonesResult` (`azacc.optimise_zones`), or (Z, 2) km, the zones' centres (drawn
      as numbered stars).
    - `altitude`: the target altitude, km, for the radar horizon; each radar's coverage radius
      (its instrumented range, or the horizon if nearer) is drawn as a dashed circle.
    - `seen`: (Z, M) bool, which radars see each zone: a thin line joins each zone to them
      (default: the result's `seen`).
    - `bounds`: (xmin, xmax, ymin, ymax) km, the box the zones were allowed in (dashed outline),
      and the map's extent (default: the radars, zones and coverage).
    - `plane`: a `TangentPlane` (geodetic scenarios): a latitude/longitude graticule.
    - `title`: the axes title; `ax`: axes to draw into (a new figure by default).

    **Returns:**

    The matplotlib `Figure`.
    """
    if seen is None:
        seen = getattr(zones, "seen", None)
    zones = np.asarray(getattr(zones, "zones", zones), dtype=float).reshape(-1, 2)
    positions = np.asarray(scene.positions, dtype=float)
    fig, ax = _figure(ax, (7.5, 8.0))
    ax.set_facecolor("0.2")
    if scene.coverage or altitude is not None:
        styles = [dict(color=f"C{k % 10}", lw=1, ls="--") for k in range(len(positions))]
        _circles(ax, positions, _coverage_limit(scene, altitude), styles)
        if ax.lines:
            ax.lines[0].set_label("coverage")
    if seen is not None:
        for z, row in enumerate(np.asarray(seen, bool)):
            for k in np.flatnonzero(row):
                ax.plot(*np.stack([zones[z], positions[k]]).T, color=f"C{k % 10}", lw=0.6, alpha=0.6)
    ax.plot(*positions.T, "^", color="red", mec="black", ms=9, label="radar", zorder=4)
    _name_radars(ax, positions, scene.names)
    ax.plot(*zones.T, "*", color="yellow", mec="black", ms=18, label="zone", zorder=5, clip_on=False)
    for z, (zx, zy) in enumerate(zones):
        ax.annotate(
            str(z + 1), (zx, zy), xytext=(8, -12), textcoords="offset points", color="yellow", fontsize=11
        )
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        ax.plot(
            [x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="orange", lw=1.5, ls="--", label="allowed box"
        )
        pad = 0.03 * max(x1 - x0, y1 - y0)
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
    _plane_axes(ax, None)
    set_title(ax, title if title is not None else f"{len(zones)} observation zones")
    if plane is not None:
        draw_graticule(ax, plane)
    _legend_below(ax, ncols=4)
    return fig


def plot_monitoring(monitoring, *, kinds=None) -> Figure:
    """Each bias of a `Monitoring` over its windows: one panel per kind, every radar's estimates
    with ±1σ bars (display units, time in days from the first window), and a marker at each
    window where a bias moved beyond the alarm threshold.

    **Arguments:** `monitoring` (`azacc.monitor`); `kinds`: the kinds to draw (default all).
    """
    kinds = tuple(monitoring.kinds if kinds is None else kinds)
    fig, axes = plt.subplots(len(kinds), 1, figsize=(8, 2.6 * len(kinds) + 0.8), sharex=True,
                             layout="constrained", squeeze=False)  # fmt: skip
    days = (monitoring.starts - monitoring.starts[0] + monitoring.window / 2) / 86400
    for ax, kind in zip(axes[:, 0], kinds):
        for k, name in enumerate(monitoring.names):
            value, std = monitoring.series(kind, k)
            ax.errorbar(days, to_display(kind, value), yerr=to_display(kind, std), fmt="o-", ms=3, lw=1,
                        capsize=2, color=f"C{k}", label=name)  # fmt: skip
        for c in monitoring.changes:
            if c.kind == kind:
                k = monitoring.names.index(c.radar)
                ax.axvline(days[c.window], color=f"C{k}", ls="--", lw=1)
                ax.annotate(
                    f"{c.radar} moved {to_display(kind, c.step):+.3g} {display_unit(kind)} (z = {c.z:+.1f})",
                    (days[c.window], 0), xycoords=("data", "axes fraction"), xytext=(3, 4),
                    textcoords="offset points", fontsize=8, color=f"C{k}",
                )  # fmt: skip
        ax.set_ylabel(f"{kind} bias, {display_unit(kind)}")
        ax.grid(True, alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside right upper", fontsize=8, title="radar")
    axes[-1, 0].set_xlabel(f"time, days (windows of {monitoring.window / 3600:g} h)")
    axes[0, 0].set_title(
        f"Biases per window; alarms at |z| > {monitoring.threshold:.2f} (false-alarm rate {monitoring.false_alarm:g})"
    )
    return fig


MAX_POINTS_PER_PANEL = 20_000  # residual panels draw at most this many plots (an even subsample)


def _thinned(index: np.ndarray, most: int = MAX_POINTS_PER_PANEL) -> np.ndarray:
    """At most `most` of `index`, evenly spaced (the same ones on every call)."""
    if index.size <= most:
        return index
    return index[np.linspace(0, index.size - 1, most).astype(int)]


def plot_residuals(estimate, plots, scene) -> Figure:
    """The normalised residuals of every radar's plots against azimuth, range and time: one row
    per radar, range residuals (blue) and azimuth residuals (orange). A bias that the fit lacks
    shows as a trend (a gain: range residuals growing with range; an eccentricity of the antenna:
    azimuth residuals varying with azimuth), a jump in time as a step. At most
    `MAX_POINTS_PER_PANEL` plots per panel, evenly sampled; rejected plots are left out.

    **Arguments:** `estimate` (a `BiasEstimate` of these `plots`, in one piece: its per-plot
    residuals) and `scene` (the radars). The ranges and azimuths drawn are the plots' own: what
    the radars measured.
    """
    if estimate.residuals is None:
        raise ValueError("the estimate has no per-plot residuals (an archive in chunks): estimate one file")
    names = estimate.names
    fig, axes = plt.subplots(len(names), 3, figsize=(11, 2.1 * len(names) + 0.8), squeeze=False,
                             layout="constrained", sharey=True)  # fmt: skip
    used = estimate.plot_leg >= 0
    used[estimate.outliers] = False
    t0 = float(np.min(plots.time))
    for row, name in enumerate(names):
        mine = _thinned(np.flatnonzero(used & (plots.radar == scene.index(name))))
        columns = (
            (np.degrees(plots.azimuth[mine]), "azimuth, deg"),
            (plots.range[mine], "range, km"),
            ((plots.time[mine] - t0) / 60, "time, min"),
        )
        for col, (x, label) in enumerate(columns):
            ax = axes[row, col]
            for j, (what, colour) in enumerate((("range", "C0"), ("azimuth", "C1"))):
                ax.plot(x, estimate.residuals[mine, j], ".", ms=1.5, color=colour, alpha=0.5,
                        label=f"{what} residual", rasterized=True)  # fmt: skip
            ax.axhline(0, color="0.3", lw=0.8)
            ax.grid(True, alpha=0.3)
            if row == len(names) - 1:
                ax.set_xlabel(label)
        axes[row, 0].set_ylabel(f"{name}\nresidual / σ")
    axes[0, 0].set_ylim(-5, 5)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles[:2], labels[:2], loc="outside upper right", markerscale=8, fontsize=8)
    fig.suptitle("Normalised residuals of the plots fitted, per radar")
    return fig


def plot_registration_map(estimate, plots, scene, *, sites=None, plane=None) -> Figure:
    """The plots fitted on the plane, coloured by aircraft track, the radars (grey: not
    estimated) and the rejected plots (red crosses). `sites`: the `RadarSites` of a geodetic
    recording (the plots placed as the radars measured them); `plane`: a `TangentPlane`, for
    parallels and meridians."""
    fig, ax = plt.subplots(figsize=(7.5, 7.0), layout="constrained")
    placed = plots if sites is None else plots.on_plane(sites, scene)
    marks = placed.marks(scene.positions, scene.height)
    if estimate.plot_leg is not None:
        used = estimate.plot_leg >= 0
        shown = _thinned(np.flatnonzero(used), 200_000)
        ax.scatter(*marks[shown].T, c=estimate.plot_leg[shown] % 20, cmap="tab20", s=1.5, rasterized=True)
        bad = estimate.outliers
        ax.plot(*marks[bad].T, "x", color="red", ms=4, label=f"rejected ({bad.size:,})")
    if placed.reference is not None and placed.reference.frame == "plane":
        rep = placed.reference
        pick = _thinned(np.arange(len(rep)), 50_000)
        ax.plot(*rep.position[pick].T, ",", color="0.4", alpha=0.5, label="ADS-B reports")
    pos = np.asarray(scene.positions, np.float64)
    for k, name in enumerate(scene.names):
        fitted = name in estimate.names
        ax.plot(*pos[k], "^", color="white" if fitted else "0.6", mec="black", ms=10)
        ax.annotate(name + ("" if fitted else " (not estimated)"), pos[k], xytext=(6, 6),
                    textcoords="offset points", fontsize=10, fontweight="bold")  # fmt: skip
    ax.set_aspect("equal")
    if plane is not None:
        draw_graticule(ax, plane, color="0.5")
    ax.set_xlabel("x (east), km")
    ax.set_ylabel("y (north), km")
    ax.set_title(f"{len(estimate.legs):,} straight legs fitted")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    return fig


def plot_correlations(estimate) -> Figure:
    """The correlation matrix of the bias estimates (kind-major: every radar's first kind, then
    the next): what the data cannot tell apart well shows as |ρ| near 1 — the common mode of the
    gains, an azimuth bias against a time offset of the same radar."""
    cov = np.asarray(estimate.covariance, np.float64)
    d = np.sqrt(np.diag(cov))
    rho = cov / np.outer(d, d)
    labels = [f"{name} {kind}" for kind in estimate.kinds for name in estimate.names]
    size = max(4.5, 0.38 * len(labels) + 2.5)
    fig, ax = plt.subplots(figsize=(size + 1.2, size), layout="constrained")
    image = ax.imshow(rho, cmap="RdBu_r", vmin=-1, vmax=1)
    ax.set_xticks(range(len(labels)), labels, rotation=90, fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    if len(labels) <= 24:
        for i in range(len(labels)):
            for j in range(len(labels)):
                ax.text(j, i, f"{rho[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if abs(rho[i, j]) > 0.6 else "black")  # fmt: skip
    fig.colorbar(image, ax=ax, shrink=0.8, label="correlation")
    ax.set_title("Correlations of the bias estimates")
    return fig
