"""Figures a reader compares with the paper's Figs. 6-10 (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ["tab:red", "tab:green", "tab:purple", "tab:orange"]


def tracking_figure(path: Path, logs, title: str, step_time_s: float | None = None) -> None:
    """y, z, theta against time (reference dashed) and the position error; all runs overlaid."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    first = logs[0].columns
    t0 = first["t_s"]
    for ax, key, ref, label in (
        (axes[0], "y_m", "ref_y_m", "y [m]"),
        (axes[1], "z_m", "ref_z_m", "z [m]"),
        (axes[2], "theta_rad", "ref_theta_rad", "theta [deg]"),
    ):
        scale = 180.0 / math.pi if key == "theta_rad" else 1.0
        ax.plot(t0, first[ref] * scale, "b--", lw=1.2, label="reference")
        for i, log in enumerate(logs):
            c = log.columns
            ax.plot(c["t_s"], c[key] * scale, color=COLORS[i % 4], lw=1.0, label=log.name)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for i, log in enumerate(logs):
        c = log.columns
        axes[3].semilogy(c["t_s"], np.maximum(c["pos_err_m"], 1e-9), color=COLORS[i % 4], lw=1.0, label=log.name)
    axes[3].axhline(0.005, color="gray", ls=":", lw=1, label="5 mm")
    axes[3].set_ylabel("|r - r_d| [m]")
    axes[3].set_xlabel("t [s]")
    axes[3].grid(alpha=0.3, which="both")
    for ax in axes:
        if step_time_s is not None:
            ax.axvline(step_time_s, color="k", ls=":", lw=0.8)
    axes[0].legend(loc="upper right", fontsize=8, ncol=len(logs) + 1)
    axes[3].legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def tensions_figure(path: Path, log, cones_deg: tuple[tuple[float, float], tuple[float, float]]) -> None:
    """Cable tensions, and cable angles against their cones (admissible band shaded)."""
    c = log.columns
    t = c["t_s"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, c["tension1_N"], color=COLORS[0], label="cable 1")
    axes[0].plot(t, c["tension2_N"], color=COLORS[2], label="cable 2")
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].set_ylabel("tension [N]\n(< 0: would push)")
    axes[0].legend(fontsize=8)
    for i, ax in enumerate(axes[1:]):
        lo, hi = cones_deg[i]
        ax.axhspan(lo, hi, color="tab:green", alpha=0.2, label=f"cone [{lo:g}, {hi:g}] deg")
        ax.plot(t, c[f"angle{i + 1}_deg"], color=COLORS[0 if i == 0 else 2], lw=1.0, label=f"cable {i + 1} angle")
        ax.set_ylabel(f"cable {i + 1} angle in {{B}} [deg]")
        angles = c[f"angle{i + 1}_deg"]
        ax.set_ylim(
            max(-180.0, min(lo, np.nanpercentile(angles, 1)) - 15),
            min(180.0, max(hi, np.nanpercentile(angles, 99)) + 15),
        )
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{log.name}: tensions and cable angles")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


ESTIMATE_PANELS = (  # (estimate column, truth column, axis label)
    ("mass_hat_kg", "mass_true_kg", "m [kg]"),
    ("inertia_hat_kgm2", "inertia_true_kgm2", "J [kg m^2]"),
    ("p1y_hat_m", "p1y_true_m", "contact 1 y [m]"),
    ("p1z_hat_m", "p1z_true_m", "contact 1 z [m]"),
    ("p2y_hat_m", "p2y_true_m", "contact 2 y [m]"),
    ("p2z_hat_m", "p2z_true_m", "contact 2 z [m]"),
)


def estimates_figure(path: Path, logs, bounds: dict | None = None) -> None:
    """Adaptive estimates (solid) against the true values (dashed) for every adaptive run: mass,
    inertia and each contact's y and z in {B}; ``bounds`` (estimate column -> (lo, hi), e.g. from
    ``gcs.build.estimate_bounds_columns``) shades the projection box of each."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    flat = list(axes.ravel())  # row by row: mass, inertia; contact 1 y, z; contact 2 y, z
    for i, log in enumerate(logs):
        c = log.columns
        for ax, (est, true, label) in zip(flat, ESTIMATE_PANELS):
            if est not in c:
                continue
            ax.plot(c["t_s"], c[est], color=COLORS[i % 4], label=f"{log.name} estimate")
            if true in c:
                ax.plot(c["t_s"], c[true], "k--", lw=1.0, label="truth" if i == 0 else None)
            ax.set_ylabel(label)
    for ax, (est, _, _) in zip(flat, ESTIMATE_PANELS):
        if bounds and est in bounds:
            lo, hi = bounds[est]
            y0, y1 = ax.get_ylim()
            span = max(y1 - y0, 1e-9)
            # A bound far from the data would flatten it: drawn when within two spans, else written.
            ax.axhline(lo, color="tab:gray", ls=":", lw=1.0, label="projection bounds")
            ax.axhline(hi, color="tab:gray", ls=":", lw=1.0)
            ax.set_ylim(
                max(y0, lo - 0.1 * span) if lo < y0 - 2 * span else lo - 0.1 * span,
                min(y1, hi + 0.1 * span) if hi > y1 + 2 * span else hi + 0.1 * span,
            )
            ax.text(
                0.99,
                0.03,
                f"bounds [{lo:.3g}, {hi:.3g}]",
                transform=ax.transAxes,
                ha="right",
                fontsize=8,
                color="tab:gray",
            )
        ax.grid(alpha=0.3)
    flat[0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("adaptive estimates against truth (dotted: projection bounds)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- Side views of the full plant ----------------------------------------------------------------


def _box_outline(c, k: int, corners_B) -> np.ndarray:
    th = c["theta_rad"][k]
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return np.array([c["y_m"][k], c["z_m"][k]]) + np.asarray(corners_B) @ R.T


def _contact_W(c, k: int, p_B) -> np.ndarray:
    th = c["theta_rad"][k]
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return np.array([c["y_m"][k], c["z_m"][k]]) + R @ np.asarray(p_B)


class SideView:
    """Draws the box, cables and vehicles of one logged instant onto an axis (reusable artists)."""

    def __init__(self, ax, corners_B, contacts_B, limits):
        self.corners_B, self.contacts_B = corners_B, contacts_B
        self.box = ax.fill([], [], color="burlywood", ec="saddlebrown", lw=1.5)[0]
        self.ref = ax.plot([], [], "b+", ms=10, mew=1.5)[0]
        self.cables = [ax.plot([], [], color=col, lw=1.2)[0] for col in ("tab:orange", "tab:purple")]
        self.vehicles = [ax.plot([], [], color="k", lw=3)[0] for _ in range(4)]
        self.text = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top", fontsize=9)
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_aspect("equal")
        ax.set_xlabel("y [m]")
        ax.set_ylabel("z [m]")
        ax.grid(alpha=0.3)

    def draw(self, c, k: int):
        outline = _box_outline(c, k, self.corners_B)
        self.box.set_xy(outline)
        self.ref.set_data([c["ref_y_m"][k]], [c["ref_z_m"][k]])
        for i, line in enumerate(self.cables):
            if c[f"attached{i + 1}"][k] > 0:
                p = _contact_W(c, k, self.contacts_B[i])
                v = np.array([c[f"v{i + 1}_y_m"][k], c[f"v{i + 1}_z_m"][k]])
                line.set_data([p[0], v[0]], [p[1], v[1]])
            else:
                line.set_data([], [])
        for j, line in enumerate(self.vehicles):
            y, z, phi = c[f"v{j + 1}_y_m"][k], c[f"v{j + 1}_z_m"][k], math.radians(c[f"v{j + 1}_phi_deg"][k])
            half = 0.12 * np.array([math.cos(phi), math.sin(phi)])  # the rotor arm, normal to b3
            line.set_data([y - half[0], y + half[0]], [z - half[1], z + half[1]])
        self.text.set_text(f"t = {c['t_s'][k]:.1f} s   |r - r_d| = {1e3 * c['pos_err_m'][k]:.1f} mm")
        return [self.box, self.ref, *self.cables, *self.vehicles, self.text]


def _limits(c) -> tuple[tuple[float, float], tuple[float, float]]:
    ys = np.concatenate([c["y_m"], c["v1_y_m"], c["v2_y_m"]])
    zs = np.concatenate([c["z_m"], c["v1_z_m"], c["v2_z_m"]])
    pad = 1.2
    return (float(np.nanmin(ys)) - pad, float(np.nanmax(ys)) + pad), (
        float(np.nanmin(zs)) - pad,
        float(np.nanmax(zs)) + pad,
    )


def snapshots_figure(path: Path, log, corners_B, contacts_B, n: int = 6) -> None:
    """Side views (box, cables, vehicles) at n instants spread over the run."""
    c = log.columns
    idx = np.linspace(0, len(c["t_s"]) - 1, n).astype(int)
    cols = 3
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows))
    limits = _limits(c)
    for ax, k in zip(np.ravel(axes), idx):
        SideView(ax, corners_B, contacts_B, limits).draw(c, k)
    for ax in np.ravel(axes)[len(idx) :]:
        ax.axis("off")
    fig.suptitle(f"{log.name}: side view (box, cables, vehicles; + is the reference)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def animation_gif(path: Path, log, corners_B, contacts_B, frame_dt_s: float = 0.2, fps: int = 10) -> None:
    """An animated GIF of the side view, one frame per ``frame_dt_s`` of simulated time."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    c = log.columns
    t = c["t_s"]
    # Clipped: float steps can land a hair past the last sample.
    idx = np.minimum(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, frame_dt_s)), len(t) - 1)
    fig, ax = plt.subplots(figsize=(5, 5))
    view = SideView(ax, corners_B, contacts_B, _limits(c))
    ax.set_title(log.name)
    anim = FuncAnimation(fig, lambda k: view.draw(c, int(k)), frames=idx, blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=70)
    plt.close(fig)
