"""Figures a reader compares with the paper's Figs. 6-10 (matplotlib, Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gcs.report.error_scale import (  # noqa: E402
    ANGLE_RESOLUTION_DEG,
    POSITION_RESOLUTION_M,
    is_round_off,
    log_limits,
    round_off_note,
)
from gcs.report.phase_bands import draw_phase_bands, spans_of  # noqa: E402

COLORS = ["tab:red", "tab:green", "tab:purple", "tab:orange"]


def tracking_figure(path: Path, logs, title: str, step_time_s: float | None = None) -> None:
    """y, z, theta against time (reference dashed) and the position error; all runs overlaid, the
    first log's phases shaded. The error's log axis ends at its meaningful floor
    (``error_scale.log_limits``); a signal that is only round-off is drawn as exactly 0 and says so."""
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    first = logs[0].columns
    t0 = first["t_s"]
    for ax, key, ref, label in (
        (axes[0], "y_m", "ref_y_m", "y [m]"),
        (axes[1], "z_m", "ref_z_m", "z [m]"),
        (axes[2], "theta_rad", "ref_theta_rad", "theta [deg]"),
    ):
        scale = 180.0 / math.pi if key == "theta_rad" else 1.0
        zero = [_signal(ax, t0, first[ref] * scale, "reference", "b--", lw=1.2, angle=scale != 1.0)]
        for i, log in enumerate(logs):
            c = log.columns
            zero.append(
                _signal(ax, c["t_s"], c[key] * scale, log.name, color=COLORS[i % 4], lw=1.0, angle=scale != 1.0)
            )
        if scale != 1.0 and all(zero):  # nothing but zeros: a plain +-1 deg axis, not a 1e-14 offset
            ax.set_ylim(-1.0, 1.0)
            ax.legend(loc="lower right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _error_panel(axes[3], logs)
    for ax in axes:
        if step_time_s is not None:
            ax.axvline(step_time_s, color="k", ls=":", lw=0.8)
    draw_phase_bands(axes, spans_of(first), names_on=axes[0])
    axes[0].legend(loc="upper right", fontsize=8, ncol=len(logs) + 1)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _signal(ax, t, values, label: str, fmt: str = "-", *, angle: bool, **kw) -> bool:
    """One line; an angle that is only round-off (e.g. 1e-14 deg) is drawn as exactly 0 and labelled
    so. Returns whether the line is (exactly or to round-off) zero."""
    values = np.asarray(values, dtype=float)
    if angle and is_round_off(values, ANGLE_RESOLUTION_DEG):
        if np.nanmax(np.abs(values), initial=0.0) > 0.0:
            label = f"{label}: {round_off_note(values, 'deg')}"
        ax.plot(t, np.zeros_like(values), fmt, label=label, **kw)
        return True
    ax.plot(t, values, fmt, label=label, **kw)
    return False


def _error_panel(ax, logs) -> None:
    """|r - r_d| of every run on a log axis clipped to the meaningful range (error_scale.log_limits)."""
    limits = log_limits(np.concatenate([log.columns["pos_err_m"] for log in logs]), POSITION_RESOLUTION_M)
    for i, log in enumerate(logs):
        c = log.columns
        if limits is None:
            ax.plot(c["t_s"], np.zeros(len(c["t_s"])), color=COLORS[i % 4], lw=1.0, label=log.name)
        else:
            ax.semilogy(c["t_s"], np.clip(c["pos_err_m"], limits[0], None), color=COLORS[i % 4], lw=1.0, label=log.name)
    if limits is None:
        ax.set_ylim(-1e-3, 1e-3)
        ax.text(
            0.5,
            0.6,
            round_off_note(np.concatenate([g.columns["pos_err_m"] for g in logs]), "m"),
            transform=ax.transAxes,
            ha="center",
            fontsize=9,
        )
    else:
        ax.set_ylim(*limits)
        if limits[0] < 0.005 < limits[1]:
            ax.axhline(0.005, color="gray", ls=":", lw=1, label="5 mm")
        ax.text(
            0.01,
            0.03,
            f"clipped at {limits[0]:.1g} m (below: not meaningful; resolution 1 um)",
            transform=ax.transAxes,
            fontsize=7,
            color="0.4",
        )
    ax.set_ylabel("|r - r_d| [m]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper right", fontsize=8)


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
    draw_phase_bands(axes, spans_of(c), names_on=axes[0])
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
BETA_PANELS = (  # the symmetric law's own parameters (drawn when their bounds are given)
    ("beta1_hat_kgm", "beta1_true_kgm", "beta1 = J / p1_y [kg m]"),
    ("beta2_hat", "beta2_true", "beta2 = p1_z / p1_y"),
)
# docs/control.md: what converges depends on excitation; the mass always does (phi holds g e_z).
NOT_CONVERGING = {
    "inertia_hat_kgm2": "J converges only with angular acceleration\nof the reference (docs/control.md)",
    "beta1_hat_kgm": "not expected to converge: needs persistent\nexcitation (docs/control.md)",
    "beta2_hat": "not expected to converge: needs persistent\nexcitation (docs/control.md)",
}


def estimates_figure(path: Path, logs, bounds: dict | None = None) -> None:
    """Adaptive estimates (solid) against the true values (dashed) for every adaptive run: mass,
    inertia and each contact's y and z in {B}, and beta1, beta2 when ``bounds`` has them (the
    symmetric law). ``bounds`` (estimate column -> (lo, hi), from ``gcs.build.estimate_bounds_columns``)
    are drawn dotted on each panel, or written on it when drawing them would flatten the data; a panel
    without bounds says its value is not estimated. The first log's phases are shaded."""
    bounds = bounds or {}
    panels = ESTIMATE_PANELS + (BETA_PANELS if any(k in bounds for k, _, _ in BETA_PANELS) else ())
    rows = len(panels) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.7 * rows), sharex=True)
    flat = list(axes.ravel())  # row by row: mass, inertia; contact 1 y, z; contact 2 y, z; beta1, beta2
    for i, log in enumerate(logs):
        c = log.columns
        for ax, (est, true, _) in zip(flat, panels):
            if est not in c:
                continue
            ax.plot(c["t_s"], c[est], color=COLORS[i % 4], label=f"{log.name} estimate")
            if true in c and i == 0:
                ax.plot(c["t_s"], c[true], "k--", lw=1.0, label="truth")
    for ax, (est, _, label) in zip(flat, panels):
        ax.set_ylabel(label, fontsize=9)
        if est in bounds:
            _bounds(ax, *bounds[est])
        else:
            _corner_note(ax, "no projection bounds: not estimated by this law", "tab:gray")
        if est in NOT_CONVERGING:
            _corner_note(ax, NOT_CONVERGING[est], "tab:brown", top=True)
        ax.grid(alpha=0.3)
    draw_phase_bands(flat, spans_of(logs[0].columns), names_on=None)
    for ax in axes[0]:
        draw_phase_bands([], spans_of(logs[0].columns), names_on=ax)
    flat[0].legend(fontsize=8, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("adaptive estimates against truth (dashed; dotted: projection bounds)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bounds(ax, lo: float, hi: float) -> None:
    """Dotted lines at the projection bounds; a bound far from the data (more than two data spans)
    would flatten it, so the axis stops short of it and the text says where it is."""
    y0, y1 = ax.get_ylim()
    span = max(y1 - y0, 1e-9)
    ax.axhline(lo, color="tab:gray", ls=":", lw=1.0, label="projection bounds")
    ax.axhline(hi, color="tab:gray", ls=":", lw=1.0)
    ax.set_ylim(
        max(y0, lo - 0.1 * span) if lo < y0 - 2 * span else lo - 0.1 * span,
        min(y1, hi + 0.1 * span) if hi > y1 + 2 * span else hi + 0.1 * span,
    )
    _corner_note(ax, f"bounds [{lo:.3g}, {hi:.3g}]", "tab:gray")


def _corner_note(ax, text: str, color: str, top: bool = False) -> None:
    ax.text(
        0.99,
        0.96 if top else 0.04,
        text,
        transform=ax.transAxes,
        ha="right",
        va="top" if top else "bottom",
        fontsize=7,
        color=color,
        bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 1},
    )


# --- Side views of the full plant ----------------------------------------------------------------


def box_outline_W(c, k: int, corners_B) -> np.ndarray:
    th = c["theta_rad"][k]
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return np.array([c["y_m"][k], c["z_m"][k]]) + np.asarray(corners_B) @ R.T


def _contact_W(c, k: int, p_B) -> np.ndarray:
    th = c["theta_rad"][k]
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return np.array([c["y_m"][k], c["z_m"][k]]) + R @ np.asarray(p_B)


class SideView:
    """Draws the box, cables and vehicles of one logged instant onto an axis (reusable artists)."""

    def __init__(self, ax, corners_B, contacts_B, limits, ground_z_m: float | None = None):
        self.corners_B, self.contacts_B = corners_B, contacts_B
        if ground_z_m is not None:
            draw_ground(ax, ground_z_m)
        self.box = ax.fill([], [], color="burlywood", ec="saddlebrown", lw=1.5, label="box")[0]
        self.ref = ax.plot([], [], "b+", ms=10, mew=1.5, label="box reference")[0]
        self.cables = [
            ax.plot([], [], color=col, lw=1.2, label=f"cable {i + 1}")[0]
            for i, col in enumerate(("tab:orange", "tab:purple"))
        ]
        self.vehicles = [ax.plot([], [], color="k", lw=3, label="vehicles" if j == 0 else None)[0] for j in range(4)]
        self.text = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top", fontsize=9)
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_aspect("equal")
        ax.set_xlabel("y [m]")
        ax.set_ylabel("z [m]")
        ax.grid(alpha=0.3)

    def draw(self, c, k: int):
        outline = box_outline_W(c, k, self.corners_B)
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


def draw_ground(ax, ground_z_m: float) -> None:
    """The ground: a line at its height, hatched below."""
    ax.axhline(ground_z_m, color="saddlebrown", lw=1.5, label="ground", zorder=1)
    ax.axhspan(ground_z_m - 100.0, ground_z_m, facecolor="none", edgecolor="tan", hatch="///", lw=0, zorder=0)


def _limits(c, ground_z_m: float | None = None) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits around the box and the vehicles, down to the ground when it is given."""
    ys = np.concatenate([c["y_m"], c["v1_y_m"], c["v2_y_m"]])
    zs = np.concatenate([c["z_m"], c["v1_z_m"], c["v2_z_m"]] + ([[ground_z_m - 0.2]] if ground_z_m is not None else []))
    pad = 1.2
    return (float(np.nanmin(ys)) - pad, float(np.nanmax(ys)) + pad), (
        float(np.nanmin(zs)) - pad,
        float(np.nanmax(zs)) + pad,
    )


def snapshots_figure(path: Path, log, corners_B, contacts_B, n: int = 6, ground_z_m: float | None = None) -> None:
    """Side views (box, cables, vehicles, the ground when given) at n instants spread over the run,
    with one legend for all."""
    c = log.columns
    idx = np.linspace(0, len(c["t_s"]) - 1, n).astype(int)
    cols = 3
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows + 0.5))
    limits = _limits(c, ground_z_m)
    for ax, k in zip(np.ravel(axes), idx):
        SideView(ax, corners_B, contacts_B, limits, ground_z_m).draw(c, k)
    for ax in np.ravel(axes)[len(idx) :]:
        ax.axis("off")
    handles, labels = np.ravel(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9)
    fig.suptitle(f"{log.name}: side view (box, cables, vehicles; + is the reference)")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def animation_gif(
    path: Path,
    log,
    corners_B,
    contacts_B,
    frame_dt_s: float = 0.2,
    fps: int = 10,
    ground_z_m: float | None = None,
    progress=None,
) -> None:
    """An animated GIF of the side view, one frame per ``frame_dt_s`` of simulated time;
    ``progress(fraction)`` is called after each frame (the frames are what takes the time)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    c = log.columns
    t = c["t_s"]
    # Clipped: float steps can land a hair past the last sample.
    idx = np.minimum(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, frame_dt_s)), len(t) - 1)
    fig, ax = plt.subplots(figsize=(5, 5))
    view = SideView(ax, corners_B, contacts_B, _limits(c, ground_z_m), ground_z_m)
    ax.set_title(log.name)
    ax.legend(loc="lower right", fontsize=7)
    anim = FuncAnimation(fig, lambda k: view.draw(c, int(k)), frames=idx, blit=False)
    callback = None if progress is None else (lambda i, n: progress((i + 1) / n))
    anim.save(path, writer=PillowWriter(fps=fps), dpi=70, progress_callback=callback)
    plt.close(fig)
