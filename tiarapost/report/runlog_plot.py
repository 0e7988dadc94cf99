"""A run log in pictures: commanded against actual slide positions, the following error per
axis over time, and the amplifier/brake state with the run's events marked (``tiarapost plot
RUN.mcap`` on a ``play --log`` file)."""
from __future__ import annotations

import os

import numpy as np

from ..outputs import figure_format, save_figure
from .profiles import AXIS_COLOURS

UM_PER_MM = 1000.0


def plot_run_log(data, out_path, title: str | None = None) -> str:
    """Draw a :class:`tiarapost.runtime.logread.RunLogData` to ``out_path`` (.png/.svg/.pdf,
    written atomically). Returns the path written."""
    out_path = os.fspath(out_path)
    figure_format(out_path, "plot")
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    t = data.t_s
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8.0, 8.0),
                             gridspec_kw={"height_ratios": [3, 3, 1]})
    pos, err, state = axes
    for i in range(6):
        c = AXIS_COLOURS[i]
        pos.plot(t, data.setpoint_mm[:, i], color=c, lw=0.8, ls="--")
        pos.plot(t, data.actual_mm[:, i], color=c, lw=0.9, label=f"axis {i}")
        err.plot(t, (data.setpoint_mm[:, i] - data.actual_mm[:, i]) * UM_PER_MM, color=c, lw=0.8)
    pos.set_ylabel("slide position (mm)\n-- commanded, — actual")
    err.set_ylabel("following error (µm)")
    state.step(t, data.amplifiers_on.astype(float) + 0.02, where="post", color="tab:green",
               label="amplifiers on")
    state.step(t, data.brakes_hold.astype(float) - 0.02, where="post", color="tab:red",
               label="brakes hold")
    state.set_yticks([0, 1], ["off", "on"])
    state.set_xlabel("run time (s)")
    for ev in data.events:
        if ev.get("kind") in ("stop", "brakes_released", "finished", "arm"):
            for ax in axes:
                ax.axvline(ev.get("t_s", 0.0), color="0.5", lw=0.6, ls=":")
        if ev.get("kind") in ("stop", "finished"):
            state.annotate(ev["kind"] + (f" ({ev['reason']})" if ev.get("reason") else ""),
                           (ev.get("t_s", 0.0), 0.5), fontsize="x-small", rotation=90,
                           va="center", ha="right")
    for ax in axes:
        ax.grid(True, lw=0.3)
    pos.legend(ncol=6, fontsize="small", loc="upper center", bbox_to_anchor=(0.5, 1.18),
               frameon=False)
    state.legend(fontsize="x-small", loc="upper right")
    if len(t) == 0:
        pos.text(0.5, 0.5, "no servo rows", transform=pos.transAxes, ha="center")
    fmax = np.abs(data.setpoint_mm - data.actual_mm).max() * UM_PER_MM if len(t) else 0.0
    fig.suptitle(title or f"{os.path.basename(data.path)}: run log, "
                          f"max following error {fmax:.1f} µm", fontsize="medium")
    fig.tight_layout()
    try:
        save_figure(fig, out_path, "plot", dpi=120)
    finally:
        plt.close(fig)
    return out_path
