"""Self-contained HTML feasibility report (PNG plots embedded as base64 data URIs).

:func:`render_html` returns the page; :func:`write_html` writes it atomically (temp + rename).
"""
from __future__ import annotations

import base64
import html
import math

from ..check.report import MARGIN_UNITS
from ..outputs import atomic_output

MAX_VIOLATION_ROWS = 500
TILT_SHOWN_DEG = 0.05           # poses tilted more than this show their tilt


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _where(v) -> str:
    if v.pair is not None:
        return f"struts {v.pair[0]}–{v.pair[1]}"
    if v.axis is None:
        return "—"
    return f"strut {v.axis} / envelope" if v.kind == "collision" else f"axis {v.axis}"


def _fmt(x, digits=4) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _pose(G, n) -> str:
    if G is None:
        return "—"
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, n[2])))) if n is not None else 0.0
    where = ", ".join(f"{c:.2f}" for c in G)
    return where if tilt < TILT_SHOWN_DEG else f"{where} (tilt {tilt:.1f}°)"


def render_html(report, machine, *, program_name: str = "program",
                workspace_step_mm: float | None = None, placement=None) -> str:
    """The report page: summary, worst margins, violations, and the plots.

    ``workspace_step_mm``: grid of the workspace background (default
    ``feasibility_plots.WORKSPACE_STEP_MM``); ``placement``: a
    :class:`~tiarapost.check.placement.Placement` hint shown under the verdict, or None.
    """
    from . import feasibility_plots as fp

    esc = html.escape
    state = "FEASIBLE" if report.feasible else "NOT FEASIBLE"
    color = "#1a7f37" if report.feasible else "#cf222e"
    worst = "".join(
        f"<tr><td>{esc(k)}</td><td>{_fmt(w.value)} {MARGIN_UNITS[k]}</td>"
        f"<td>{'' if w.block is None else w.block}</td><td>{'' if w.line is None else w.line}"
        f"</td><td>{_fmt(w.at, 3)}</td><td>"
        f"{esc('' if w.G is None else ', '.join(f'{c:.2f}' for c in w.G))}</td></tr>"
        for k, w in report.worst.items())
    rows, count = [], 0
    for b in report.blocks:
        for v in b.violations:
            count += 1
            if count > MAX_VIOLATION_ROWS:
                continue
            cls = "warn" if v.severity == "warning" else "err"
            extra = f" (feed ≤ {v.feed_max_mm_s:.1f} mm/s)" if v.feed_max_mm_s else ""
            start = ("<td>—</td><td>—</td>" if v.start_G is None else
                     f"<td>{v.span[0]:.3f}</td><td>{esc(_pose(v.start_G, v.start_n))}</td>")
            rows.append(
                f'<tr class="{cls}"><td>{b.index}</td><td>{b.line}</td><td>{esc(v.kind)}'
                f"{' (' + esc(v.detail) + ')' if v.detail else ''}</td><td>{esc(_where(v))}</td>"
                f"{start}<td>{v.at:.3f}</td><td>{esc(_pose(v.G, v.n))}</td>"
                f"<td>{v.by:.4f} {esc(v.unit)}{esc(extra)}</td></tr>")
    more = (f"<p>… {count - MAX_VIOLATION_ROWS} more violations (see --json)</p>"
            if count > MAX_VIOLATION_ROWS else "")
    viol = ("<p>No violations.</p>" if not rows else
            "<table><tr><th>block</th><th>line</th><th>kind</th><th>where</th>"
            "<th>starts at</th><th>start pose G (mm)</th><th>worst at</th>"
            "<th>worst pose G (mm)</th><th>by (at worst)</th></tr>"
            + "".join(rows) + "</table>" + more)
    step = workspace_step_mm or fp.WORKSPACE_STEP_MM
    fig, ws = fp.workspace_view(report, machine, step_mm=step)
    more = f" (of {ws['axes_total']} distinct)" if ws["axes_total"] > ws["axes"] else ""
    ws_caption = (
        f"XY: each grid column coloured by the share of the program's {ws['combos']} "
        f"(tool axis, height) combinations reachable there — {ws['axes']} tool axes{more}, "
        f"tilt up to {ws['tilt_max_deg']:.1f}°, Z {ws['z_mm'][0]:.1f}–{ws['z_mm'][1]:.1f} mm; "
        f"green (1.0): all of them, {ws['columns_all']} cells. 3-D: the positions reachable "
        f"with all those tool axes ({ws['points_3d']} grid points); Z_B points toward the "
        "floor and is drawn downward, as in tiarapost workspace --plot. "
        "▶ where a violation starts, ✕ its worst point.")
    plots = [_img(fp._png(fig), "program path in the workspace for its own tool axes and "
                  "heights") + f'<p class="caption" id="workspace-caption">{esc(ws_caption)}</p>',
             _img(fp.slides_figure(report, machine), "slide positions against strokes"),
             _img(fp.margins_figure(report, machine), "margins along the program, with "
                  "program lines, violation starts and worst points")]
    lim = machine.limits
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>tiarapost check: {esc(program_name)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }}
td, th {{ border: 1px solid #ccc; padding: 2px 8px; text-align: left; }}
tr.err td {{ background: #ffebe9; }} tr.warn td {{ background: #fff8c5; }}
img {{ max-width: 100%; display: block; margin: 1em 0 0.2em; }}
.caption {{ font-size: 0.85em; color: #444; margin: 0 0 1.5em; max-width: 70em; }}
.state {{ color: {color}; font-weight: bold; }}
.placement {{ white-space: pre-wrap; max-width: 70em; }}
</style></head><body>
<h1>Feasibility: {esc(program_name)}</h1>
<p class="state">{state}</p>
{'' if placement is None else f'<p class="placement">{esc(placement.text())}</p>'}
<p>Machine {esc(machine.config.name)} (hash {esc(machine.hash[:12])}); {len(report.blocks)}
blocks, {report.samples} poses checked; slide positions between samples within
{report.sample_bound_mm:.4g} mm of the sampled chord. Limits: pivot ≤ {lim.pivot_max_deg:g}°,
strut Ø {lim.strut_diameter_mm:g} mm with ≥ {lim.min_strut_clearance_mm:g} mm clearance,
rcond ≥ {lim.singularity_min_rcond:g}.</p>
<h2>Worst margins</h2>
<table><tr><th>margin</th><th>value</th><th>block</th><th>line</th><th>at</th><th>pose G (mm)</th>
</tr>{worst}</table>
<h2>Violations and warnings</h2>
{viol}
<h2>Plots</h2>
{''.join(plots)}
</body></html>
"""


def write_html(report, machine, path, *, program_name: str = "program",
               workspace_step_mm: float | None = None, placement=None) -> None:
    """Write :func:`render_html` to ``path`` atomically (no half-written file under that name)."""
    page = render_html(report, machine, program_name=program_name,
                       workspace_step_mm=workspace_step_mm, placement=placement)
    with atomic_output(path, "w", what="HTML report", encoding="utf-8") as f:
        f.write(page)
