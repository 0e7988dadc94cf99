"""Six-axis setpoint profiles in the style of thesis Figs 5.10–5.13 and 5.15–5.18.

One panel per quantity (jerk, acceleration, velocity, position), the six slides coloured, time
in s. Long streams are reduced chunk by chunk to a min/max envelope per time bin (so peaks stay
visible and memory stays bounded). matplotlib is imported lazily with the Agg backend.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import UsageError
from ..outputs import figure_format, save_figure

QUANTITIES = {  # name -> (SampleChunk attribute, axis label)
    "jerk": ("jerk", "jerk (mm/s³)"),
    "acceleration": ("acceleration", "acceleration (mm/s²)"),
    "velocity": ("velocity", "velocity (mm/s)"),
    "position": ("position", "position (mm)"),
}
MAX_PLOT_BINS = 4000
"""Time bins per panel: above this many samples each bin is drawn as its min and max."""
AXIS_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def parse_what(text: str) -> tuple[str, ...]:
    """``"jerk,velocity"`` -> ``("jerk", "velocity")``; UsageError for unknown names."""
    names = tuple(w.strip() for w in text.split(",") if w.strip())
    bad = [w for w in names if w not in QUANTITIES]
    if bad or not names:
        raise UsageError(f"--what: unknown quantity {', '.join(bad) or '(none)'}; "
                         f"choose from {','.join(QUANTITIES)}")
    return names


def _envelope(t: np.ndarray, x: np.ndarray, bin_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per bin of ``bin_size`` samples: times (2 per bin) and the min then max of each axis.

    Parameters
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (N, 6)

    Returns
    -------
    t2 : ndarray, shape (2M,)
    x2 : ndarray, shape (2M, 6)
    """
    if bin_size <= 1:
        return t, x
    n = x.shape[0]
    starts = np.arange(0, n, bin_size)
    lo = np.minimum.reduceat(x, starts, axis=0)
    hi = np.maximum.reduceat(x, starts, axis=0)
    ends = np.minimum(starts + bin_size, n) - 1
    t2 = np.stack([t[starts], t[ends]], axis=1).ravel()
    x2 = np.stack([lo, hi], axis=1).reshape(-1, x.shape[1])
    return t2, x2


def collect(reader, what: tuple[str, ...], max_bins: int = MAX_PLOT_BINS):
    """Read a stream chunk by chunk into decimated arrays: ``(t_s, {name: (M, 6)})``."""
    bin_size = max(1, -(-reader.sample_count // max_bins))
    period = reader.meta.sample_period_s
    ts, data = [], {w: [] for w in what}
    for c in reader.chunks():
        t = (c.k0 + np.arange(len(c))) * period
        t2 = None
        for w in what:
            t2, x2 = _envelope(t, getattr(c, QUANTITIES[w][0]), bin_size)
            data[w].append(x2)
        ts.append(t2)
    if not ts:
        return np.empty(0), {w: np.empty((0, 6)) for w in what}
    return np.concatenate(ts), {w: np.concatenate(v) for w, v in data.items()}


def plot_profiles(reader, out_path, what: tuple[str, ...] = tuple(QUANTITIES),
                  title: str | None = None, max_bins: int = MAX_PLOT_BINS,
                  limits: dict | None = None) -> str:
    """Draw the profiles of an open :class:`~tiarapost.stream.StreamReader` to ``out_path``.

    The format follows the extension (``.png``, ``.svg``, ``.pdf``); written to a temp name and
    renamed. ``limits`` (quantity name → peak, e.g. a machine file's dynamics) are drawn as
    dashed ±lines. Returns the path written.
    """
    out_path = os.fspath(out_path)
    figure_format(out_path, "plot")
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    t, data = collect(reader, what, max_bins)
    fig, axes = plt.subplots(len(what), 1, sharex=True, squeeze=False,
                             figsize=(8.0, 2.4 * len(what) + 0.6))
    for ax, w in zip(axes[:, 0], what):
        x = data[w]
        for i in range(6):
            ax.plot(t, x[:, i], color=AXIS_COLOURS[i], lw=0.9, label=f"axis {i}")
        ax.set_ylabel(QUANTITIES[w][1])
        ax.grid(True, lw=0.3)
        if limits and limits.get(w) is not None:
            for sign in (1, -1):
                ax.axhline(sign * limits[w], color="0.3", lw=0.7, ls="--")
    axes[0, 0].legend(ncol=6, fontsize="small", loc="upper center",
                      bbox_to_anchor=(0.5, 1.32 if len(what) > 1 else 1.25), frameon=False)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        fig.suptitle(title, y=0.995, fontsize="medium")
    fig.tight_layout()
    try:
        save_figure(fig, out_path, "plot", dpi=120)
    finally:
        plt.close(fig)
    return out_path
