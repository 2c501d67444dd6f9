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
        ax.set_ylim(max(-180.0, min(lo, np.nanpercentile(angles, 1)) - 15), min(180.0, max(hi, np.nanpercentile(angles, 99)) + 15))
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{log.name}: tensions and cable angles")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def estimates_figure(path: Path, logs) -> None:
    """Adaptive estimates (solid) against the true values (dashed) for every adaptive run."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    pairs = (("mass_hat_kg", "mass_true_kg", "m [kg]"), ("beta1_hat_kgm", "beta1_true_kgm", "J/p_y [kg m]"),
             ("beta2_hat", "beta2_true", "p_z/p_y"))
    for i, log in enumerate(logs):
        c = log.columns
        for ax, (est, true, label) in zip(axes, pairs):
            ax.plot(c["t_s"], c[est], color=COLORS[i % 4], label=f"{log.name} estimate")
            ax.plot(c["t_s"], c[true], "k--", lw=1.0, label="truth" if i == 0 else None)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("adaptive estimates against truth")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
