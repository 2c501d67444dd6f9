"""The box's path in the y-z plane: reference and measured, the box outline at intervals, the ground."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gcs.report.plots import box_outline_W, draw_ground, plt

OUTLINES = 10  # box outlines drawn over the run, evenly in time


def box_corners_B(cfg) -> list[tuple[float, float]]:
    """The box's outline in {B} (m): its bottom edges at the true contacts, ``height`` above them."""
    height = cfg.plant.box_height_m if cfg.plant is not None else cfg.box.height_m
    (p1y, p1z), (p2y, p2z) = cfg.box.p1_B_m, cfg.box.p2_B_m
    return [(p1y, p1z), (p1y, p1z + height), (p2y, p2z + height), (p2y, p2z)]


def outline_rows(y_m, z_m, n: int = OUTLINES) -> np.ndarray:
    """Indices of the rows whose outline is drawn: n points evenly spread along the path's length
    (not in time: the box rests for seconds at the start and end), first and last included."""
    y, z = np.asarray(y_m, dtype=float), np.asarray(z_m, dtype=float)
    if len(y) == 0:
        return np.array([], dtype=int)
    steps = np.hypot(np.diff(y), np.diff(z))
    s = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(steps), steps, 0.0))])
    wanted = np.linspace(0.0, s[-1], max(n, 1))
    return np.unique(np.minimum(np.searchsorted(s, wanted), len(y) - 1))


def path_figure(path: Path, log, corners_B, ground_z_m: float | None = None, title: str = "") -> None:
    """y-z path: the box reference (dashed) and the measured box (solid), the box outline (rotated
    by theta) at ``OUTLINES`` points evenly along the path, coloured by time, the ground line, equal axes."""
    c = log.columns
    fig, ax = plt.subplots(figsize=(8, 7))
    if ground_z_m is not None:
        draw_ground(ax, ground_z_m)
    idx = outline_rows(c["y_m"], c["z_m"])
    colors = plt.cm.viridis(np.linspace(0.0, 1.0, len(idx)))
    for color, k in zip(colors, idx):
        outline = box_outline_W(c, int(k), corners_B)
        ax.fill(outline[:, 0], outline[:, 1], facecolor=(*color[:3], 0.06), edgecolor=color, lw=1.2)
    ax.plot(c["ref_y_m"], c["ref_z_m"], "b--", lw=1.2, label="box reference")
    ax.plot(c["y_m"], c["z_m"], color="tab:red", lw=1.0, label="box (measured)")
    ax.plot(c["y_m"][:1], c["z_m"][:1], "o", color="tab:red", ms=5, label="start")
    ax.plot(c["y_m"][-1:], c["z_m"][-1:], "s", color="tab:red", ms=5, label="end")
    if len(idx):
        sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(float(c["t_s"][0]), float(c["t_s"][-1])))
        fig.colorbar(sm, ax=ax, shrink=0.8, label="box outline at t [s]")
    _frame(ax, c, corners_B, ground_z_m)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{log.name}: the box in the y-z plane")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _frame(ax, c, corners_B, ground_z_m) -> None:
    """Limits around the path and the box (its largest extent), down to the ground when given."""
    reach = max(math.hypot(y, z) for y, z in corners_B)
    ys = np.concatenate([c["y_m"], c["ref_y_m"]]).astype(float)
    zs = np.concatenate([c["z_m"], c["ref_z_m"]]).astype(float)
    if not (np.isfinite(ys).any() and np.isfinite(zs).any()):  # no pose at all: matplotlib's defaults
        return
    lo_z = float(np.nanmin(zs)) - reach
    if ground_z_m is not None:
        lo_z = min(lo_z, ground_z_m - 0.2)
    ax.set_xlim(float(np.nanmin(ys)) - reach, float(np.nanmax(ys)) + reach)
    ax.set_ylim(lo_z, float(np.nanmax(zs)) + reach)
