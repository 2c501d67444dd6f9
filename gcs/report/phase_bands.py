"""The mission's phases as light shaded spans behind every time axis, named on the top one."""

from __future__ import annotations

import numpy as np

# One light colour per phase, the same in every figure; the failsafe phases stand out in red.
PHASE_COLORS = {
    "take_up_slack": "tab:olive",
    "lift": "tab:cyan",
    "transfer": "tab:blue",
    "track": "tab:green",
    "return": "tab:blue",
    "set_down": "tab:cyan",
    "release": "tab:olive",
    "descend": "tab:red",
    "failsafe": "tab:red",
}
BAND_ALPHA = 0.10


def phase_spans(t_s, phase) -> list[tuple[str, float, float]]:
    """Contiguous runs of one phase in a run's records: (name, start s, end s), in time order. Each
    span ends where the next begins (at the last record for the last one), so the bands tile the run."""
    t = np.asarray(t_s, dtype=float)
    names = [str(p) for p in phase]
    if len(t) == 0 or len(names) != len(t):
        return []
    starts = [0] + [i for i in range(1, len(names)) if names[i] != names[i - 1]]
    ends = [float(t[i]) for i in starts[1:]] + [float(t[-1])]
    return [(names[i], float(t[i]), end) for i, end in zip(starts, ends) if names[i]]


def spans_of(columns) -> list[tuple[str, float, float]]:
    """The spans of a log's ``phase`` column (none for logs without one, e.g. the paper's experiments)."""
    if "phase" not in columns:
        return []
    return phase_spans(columns["t_s"], columns["phase"])


def label(name: str) -> str:
    return name.replace("_", " ")


def draw_phase_bands(axes, spans, names_on=None) -> None:
    """Shade each span on every axis in ``axes``; write the phase names above ``names_on`` (slanted,
    so that short phases such as release stay legible)."""
    for ax in axes:
        for name, t0, t1 in spans:
            ax.axvspan(t0, t1, color=PHASE_COLORS.get(name, "tab:gray"), alpha=BAND_ALPHA, lw=0, zorder=0)
    if names_on is not None:  # above the axis, slanted: clear of the data and the legend
        for name, t0, t1 in spans:
            names_on.text(
                0.5 * (t0 + t1),
                1.01,
                label(name),
                transform=names_on.get_xaxis_transform(),
                rotation=35,
                ha="left",
                va="bottom",
                fontsize=7,
                color="0.25",
            )
