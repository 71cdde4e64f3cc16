"""Trajectory pictures, as in the paper's Fig. 3: the arena, its obstacles, the start, the
robot's path and the optimal path, the outcome in the title; and contact sheets of many.

Pure (no ROS): matplotlib draws on its Agg canvas, never through pyplot, so the pictures can
be drawn from any thread. Coordinates are cell units, x along the columns and y along the
rows, row 0 (the goal row, behind the end line) at the top as the overhead camera sees it.
A grid-world path is a list of cell centres; a path from the physical arena
(:class:`gridnav_sim.arena.EpisodeRecord`'s ``path``) is where the robot's centre was.
Images are RGB, uint8, height x width x 3.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from gridnav_core.gridworld import Cell, GridSpec

from .planner import UnsolvableLayout, plan

OUTCOME_COLOURS = {"success": "#1a7f37", "collision": "#c62828", "timeout": "#b26a00"}
POLICY_COLOUR = "#e4572e"
OPTIMAL_COLOUR = "#1f5fbf"
START_COLOUR = "#222222"
OBSTACLE_COLOUR = (30 / 255, 170 / 255, 40 / 255)   # the overhead picture's (config/gridnav.yaml, render)
BOARD_COLOUR = "#ececec"
GOAL_COLOUR = "#fff6cc"
DPI = 100
END_MARKERS = {"success": ("*", 15), "collision": ("X", 12), "timeout": ("s", 9)}   # marker, size


@dataclass(frozen=True)
class PictureGeometry:
    """Where the arena lies in a trajectory picture, in pixels."""

    rows: int
    cols: int
    cell_px: int
    left: int
    right: int
    top: int
    bottom: int

    @classmethod
    def of(cls, spec: GridSpec, cell_px: int = 40, legend: bool = True) -> "PictureGeometry":
        # The top band holds a two-line title, the bottom one the legend.
        return cls(spec.rows, spec.cols, int(cell_px), left=10, right=10, top=44, bottom=58 if legend else 10)

    @property
    def width(self) -> int:
        return self.left + self.cols * self.cell_px + self.right

    @property
    def height(self) -> int:
        return self.top + self.rows * self.cell_px + self.bottom

    def to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """Cell coordinates (x along columns, y along rows) to pixel (column, row) of the image."""
        return self.left + x * self.cell_px, self.top + y * self.cell_px


def draw_trajectory(spec: GridSpec, start: Cell, obstacles: Iterable[Cell], path: Sequence[Sequence[float]],
                    optimal: Sequence[Cell] | None = None, outcome: str = "", *, title: str = "",
                    subtitle: str = "", contact: Sequence[float] | None = None, legend: bool = True,
                    path_label: str = "policy's path", footprint: float | None = None,
                    cell_px: int = 40) -> np.ndarray:
    """One episode's picture.

    ``start`` and ``obstacles`` are (row, col) cells; ``path`` the robot's (x, y) points, start
    first; ``optimal`` the planner's cells (:func:`gridnav_sim.planner.plan`), drawn through
    their centres; ``outcome`` success, collision or timeout (the title says it, and the end of
    the path is marked by it); ``contact`` where a collision touched (default: the path's end);
    ``footprint`` the robot's radius (cells), drawn around the contact point of a collision.
    """
    geo = PictureGeometry.of(spec, cell_px, legend)
    fig, canvas = _figure(geo.width, geo.height)
    ax = fig.add_axes((geo.left / geo.width, geo.bottom / geo.height,
                       spec.cols * cell_px / geo.width, spec.rows * cell_px / geo.height))
    _arena(ax, spec, obstacles)
    points = np.asarray(path, dtype=float).reshape(-1, 2)
    if optimal:
        cells = np.asarray(optimal, dtype=float).reshape(-1, 2)
        ax.plot(cells[:, 1] + 0.5, cells[:, 0] + 0.5, color=OPTIMAL_COLOUR, lw=1.8, ls=(0, (4, 2.5)), zorder=4,
                solid_capstyle="round")
    if len(points):
        # Under the optimal path's dashes: where the two agree, both show.
        ax.plot(points[:, 0], points[:, 1], color=POLICY_COLOUR, lw=3.2, alpha=0.9, zorder=3,
                solid_joinstyle="round", solid_capstyle="round")
        ax.plot(points[:, 0], points[:, 1], ls="none", marker="o", ms=3.2, color=POLICY_COLOUR, zorder=3)
        end = np.asarray(contact, dtype=float) if contact is not None and outcome == "collision" else points[-1]
        if outcome in END_MARKERS:
            marker, size = END_MARKERS[outcome]
            ax.plot(*end, ls="none", marker=marker, ms=size, mfc=OUTCOME_COLOURS[outcome], mec="white", mew=1.0,
                    zorder=6)
        if footprint and outcome == "collision":   # what touched the obstacle: the round chassis, not the centre
            from matplotlib.patches import Circle
            ax.add_patch(Circle(tuple(end), footprint, fill=False, ec=OUTCOME_COLOURS["collision"], lw=1.3,
                                ls=(0, (2, 1.5)), zorder=6))
    ax.plot(start[1] + 0.5, start[0] + 0.5, ls="none", marker="o", ms=11, mfc=START_COLOUR, mec="white", mew=1.5,
            zorder=5)
    heading = f"{title}: {outcome}" if title and outcome else title or outcome
    fig.text(0.5, 1 - 6 / geo.height, heading, ha="center", va="top", fontsize=10.5, weight="bold",
             color=OUTCOME_COLOURS.get(outcome, "black"))
    if subtitle:
        fig.text(0.5, 1 - 25 / geo.height, subtitle, ha="center", va="top", fontsize=8.5, color="#333333")
    if legend:
        fig.legend(handles=legend_handles(path_label, bool(footprint)), loc="lower center", ncol=3, fontsize=7.5, frameon=False,
                   handlelength=1.8, handletextpad=0.5, columnspacing=0.9, borderaxespad=0.2)
    return _pixels(fig, canvas)


def legend_handles(path_label: str = "policy's path", footprint: bool = False) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    dot = dict(ls="none", mec="white")
    return [Line2D([], [], marker="o", ms=9, mfc=START_COLOUR, mew=1.5, label="start", **dot),
            Line2D([], [], color=POLICY_COLOUR, lw=3, marker="o", ms=3, label=path_label),
            Line2D([], [], color=OPTIMAL_COLOUR, lw=1.8, ls=(0, (4, 2.5)), label="optimal path (planner)"),
            Patch(facecolor=OBSTACLE_COLOUR, label="obstacle"),
            Line2D([], [], color="black", lw=3, label="end line (goal: row 0)"),
            Line2D([], [], marker="*", ms=13, mfc=OUTCOME_COLOURS["success"], label="reached the goal", **dot),
            Line2D([], [], marker="X", ms=9, mfc=OUTCOME_COLOURS["collision"], label="collision", **dot),
            Line2D([], [], marker="s", ms=7, mfc=OUTCOME_COLOURS["timeout"], label="timed out", **dot)] + (
           [Line2D([], [], ls="none", marker="o", ms=11, mfc="none", mec=OUTCOME_COLOURS["collision"],
                   label="chassis at contact")] if footprint else [])


def optimal_cells(spec: GridSpec, start: Cell, obstacles: Iterable[Cell]) -> list[Cell] | None:
    """The planner's path, or None where the layout has none."""
    try:
        return list(plan(spec, start, obstacles).path)
    except UnsolvableLayout:
        return None


def draw_record(spec: GridSpec, record: Mapping, title: str | None = None, **options) -> np.ndarray:
    """The picture of one ``/sim/episode`` record (:class:`gridnav_sim.arena.EpisodeRecord` as a dict)."""
    start = tuple(int(v) for v in record["start"])
    obstacles = [tuple(int(v) for v in o) for o in record.get("obstacles", [])]
    path = list(record.get("path") or [[start[1] + 0.5, start[0] + 0.5]])
    contact = record.get("contact")
    if record.get("outcome") == "collision" and contact and len(path) > 1:
        # The robot stopped where it touched; the path's last point is the pose shown to the camera
        # after that, nudged into the obstacle's cell (docs/sim.md), which it never drove to.
        path[-1] = contact
    cost, best = record.get("cost"), record.get("optimal_cost")
    moves = record.get("moves", "?")
    subtitle = f"{moves} move{'' if moves == 1 else 's'}, cost {cost:.2f} (optimal {best:.2f})" \
        if isinstance(cost, (int, float)) and isinstance(best, (int, float)) else ""
    options.setdefault("path_label", "robot's centre")
    if record.get("world") == "physical":
        options.setdefault("footprint", physical_footprint())
    return draw_trajectory(spec, start, obstacles, path, optimal_cells(spec, start, obstacles),
                           record.get("outcome", ""), title=f"episode {record.get('episode', '?')}" if title is None
                           else title, subtitle=subtitle, contact=contact, **options)


def physical_footprint() -> float | None:
    """The physical arena model's chassis radius in cells (config/arena.yaml), None if unreadable."""
    from gridnav_core.config import ConfigError

    from .physical.arena import WorldConfig
    try:
        return WorldConfig.from_config("physical").footprint_radius_cells
    except (ConfigError, OSError):
        return None


def pick_episodes(outcomes: Sequence[str], k: int) -> list[int]:
    """Up to ``k`` episode indices worth drawing, in episode order: the first failures (up to
    half of ``k``, more if there are too few successes) and the first successes for the rest."""
    failures = [i for i, o in enumerate(outcomes) if o != "success"]
    successes = [i for i, o in enumerate(outcomes) if o == "success"]
    n_failures = min(len(failures), max(k // 2, k - len(successes)))
    return sorted(failures[:n_failures] + successes[:k - n_failures])


def contact_sheet(images: Sequence[np.ndarray], columns: int = 4, title: str = "", legend: bool = True,
                  path_label: str = "policy's path", gap: int = 8, footprint: bool = False) -> np.ndarray:
    """Pictures in a grid, ``columns`` wide, with a title band above and one legend below."""
    if not images:
        raise ValueError("a contact sheet needs at least one picture")
    if columns < 1:
        raise ValueError(f"columns must be at least 1, got {columns}")
    columns = min(columns, len(images))
    h = max(i.shape[0] for i in images)
    w = max(i.shape[1] for i in images)
    n_rows = -(-len(images) // columns)
    grid = np.full((n_rows * h + (n_rows + 1) * gap, columns * w + (columns + 1) * gap, 3), 255, np.uint8)
    for k, image in enumerate(images):
        r, c = divmod(k, columns)
        y, x = gap + r * (h + gap), gap + c * (w + gap)
        grid[y:y + image.shape[0], x:x + image.shape[1]] = image[..., :3]
    bands = []
    if title:
        bands.append(_text_band(grid.shape[1], title))
    bands.append(grid)
    if legend:
        bands.append(legend_band(grid.shape[1], path_label, footprint))
    return np.concatenate(bands, axis=0)


def legend_band(width: int, path_label: str = "policy's path", footprint: bool = False) -> np.ndarray:
    """The legend, ``width`` pixels wide: one row on a wide sheet, more on a narrow one."""
    handles = legend_handles(path_label, footprint)
    columns = max(2, min(len(handles), width // 165))
    fig, canvas = _figure(width, 14 + 20 * -(-len(handles) // columns))
    fig.legend(handles=handles, loc="center", ncol=columns, fontsize=9, frameon=False,
               handlelength=2.2, columnspacing=1.6)
    return _pixels(fig, canvas)


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image as PNG; OSError if it cannot be written."""
    from matplotlib.image import imsave

    path = Path(path)
    imsave(path, np.ascontiguousarray(image), format="png")
    return path


# ------------------------------------------------------------------- internals
def _figure(width: int, height: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="white")
    return fig, FigureCanvasAgg(fig)


def _pixels(fig, canvas) -> np.ndarray:
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _text_band(width: int, text: str, height: int = 36) -> np.ndarray:
    fig, canvas = _figure(width, height)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=13, weight="bold")
    return _pixels(fig, canvas)


def _arena(ax, spec: GridSpec, obstacles: Iterable[Cell]) -> None:
    from matplotlib.patches import Rectangle

    rows, cols = spec.rows, spec.cols
    ax.set_xlim(0, cols)
    ax.set_ylim(rows, 0)   # row 0 at the top, as the camera sees the arena
    ax.set_axis_off()
    ax.add_patch(Rectangle((0, 0), cols, rows, facecolor=BOARD_COLOUR, edgecolor="none", zorder=0))
    ax.add_patch(Rectangle((0, spec.goal_row), cols, 1, facecolor=GOAL_COLOUR, edgecolor="none", zorder=0))
    for r in range(rows + 1):
        ax.plot([0, cols], [r, r], color="#c4c4c4", lw=0.8, zorder=1)
    for c in range(cols + 1):
        ax.plot([c, c], [0, rows], color="#c4c4c4", lw=0.8, zorder=1)
    inset = 0.08   # blocks a little smaller than their cell, as in the overhead picture
    for r, c in obstacles:
        ax.add_patch(Rectangle((c + inset, r + inset), 1 - 2 * inset, 1 - 2 * inset, facecolor=OBSTACLE_COLOUR,
                               edgecolor=(0.05, 0.4, 0.1), lw=0.8, zorder=2))
    # The end line: the robot has arrived once it crosses into row 0.
    ax.plot([0, cols], [spec.goal_row + 1] * 2, color="black", lw=3, zorder=2, solid_capstyle="butt")
    ax.add_patch(Rectangle((0, 0), cols, rows, facecolor="none", edgecolor="#555555", lw=1.2, zorder=7))
