"""Write the CAM acceptance programs of issue 12 (benchmarks/cam/*.ngc) and translate LinuxCNC's
3D_Chips.ngc into the workspace.

Run: ``python benchmarks/cam/generate.py [--out DIR]`` (default: this folder). The three
generated programs are committed; running this again rewrites them identically.

* ``wavy_row.ngc`` — 500 mm of 1 mm G1 moves at F3000 with a 5 mm Z wave (period 100 mm),
  G64 P0.01 (the issue's first example);
* ``freeform_raster.ngc`` — a zig-zag raster over a smooth freeform surface, 0.5 mm steps along
  X, 5 mm step-over, F3000, G64 P0.01;
* ``tilting_chain.ngc`` — a 5-axis chain of 1 mm moves at F2400 whose tool axis tilts slowly
  (A and B change ≤ 0.1° a block), G64 P0.01;
* ``linuxcnc_3d_chips.ngc`` — *not committed* (the original is GPL, this project MIT): LinuxCNC's
  sample 3D_Chips.ngc (a CAM finishing pass, 10 mm ball nose, 4700 lines of G1) with its scale
  parameters evaluated, moved into the workspace (X+0, Y+0, Z+2100: the part's top at Z2100)
  and its feeds ×10 (F1000–4500 mm/min instead of 100–450). Written by
  :func:`linuxcnc_3d_chips` when LinuxCNC is installed; ``benchmarks/interpolation.py --cam``
  does it in a temporary folder.
"""
from __future__ import annotations

import argparse
import os
import re

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
LINUXCNC_3D_CHIPS = ("/usr/share/linuxcnc/ncfiles/3D_Chips.ngc",
                     "/usr/share/doc/linuxcnc/examples/nc_files/3D_Chips.ngc")
#: where the LinuxCNC part goes in the workspace (mm, frame B) and its feed scale
CHIPS_OFFSET = (0.0, 0.0, 2100.0)
CHIPS_FEED_SCALE = 10.0
Z0 = 2064.0          # a plane well inside the workspace (examples/*.ngc)


def _head(title: str, tol: float = 0.01) -> list[str]:
    return ["%", f"( {title} )", "G21 G90 G94 G17", f"G64 P{tol:g}"]


def wavy_row() -> str:
    x = np.arange(-250.0, 250.0 + 1e-9, 1.0)
    z = Z0 + 5.0 * np.sin(2 * np.pi * (x + 250.0) / 100.0)
    out = _head("wavy row: 500 x 1 mm G1 at F3000, 5 mm Z wave, period 100 mm")
    out += [f"G0 X{x[0]:.4f} Y0 Z{z[0]:.4f}", f"G1 X{x[0]:.4f} Y0 Z{z[0]:.4f} F3000"]
    out += [f"X{a:.4f} Z{b:.4f}" for a, b in zip(x[1:], z[1:])]
    return "\n".join(out + ["M2", "%", ""])


def surface(x, y):
    """A smooth freeform surface (mm): two crossed waves and a bump."""
    return (Z0 + 4.0 * np.sin(x / 18.0) * np.cos(y / 23.0)
            + 6.0 * np.exp(-((x - 20.0) ** 2 + (y + 10.0) ** 2) / 900.0))


def freeform_raster() -> str:
    xs = np.arange(-40.0, 40.0 + 1e-9, 0.5)
    ys = np.arange(-20.0, 20.0 + 1e-9, 5.0)
    out = _head("freeform raster: 0.5 mm steps along X, 5 mm step-over, F3000")
    out += [f"G0 X{xs[0]:.4f} Y{ys[0]:.4f} Z{surface(xs[0], ys[0]) + 5:.4f}",
            f"G1 Z{surface(xs[0], ys[0]):.4f} F3000"]
    for i, y in enumerate(ys):
        row = xs if i % 2 == 0 else xs[::-1]
        z = surface(row, y)
        if i:
            out.append(f"Y{y:.4f} Z{z[0]:.4f}")         # step-over at the row end
        out += [f"X{a:.4f} Z{b:.4f}" for a, b in zip(row[1:], z[1:])]
    return "\n".join(out + ["M2", "%", ""])


def tilting_chain() -> str:
    k = np.arange(601)
    s = k / 600.0
    x = -150.0 + 300.0 * s
    y = 40.0 * np.sin(2 * np.pi * s)
    a = 8.0 * np.sin(np.pi * s)                  # dA ≤ 8·π/600 = 0.042° a block
    b = -8.0 + 16.0 * s * s                      # dB ≤ 32/600 = 0.053° a block
    seg = np.hypot(np.diff(x), np.diff(y))
    assert np.max(np.abs(np.diff(a))) <= 0.1 and np.max(np.abs(np.diff(b))) <= 0.1
    out = _head(f"tilting 5-axis chain: {len(seg)} moves of {seg.min():.2f}-{seg.max():.2f} mm, "
                "A/B change <= 0.1 deg a block, F2400")
    out += [f"G0 X{x[0]:.4f} Y{y[0]:.4f} Z{Z0 + 40:.4f} A{a[0]:.4f} B{b[0]:.4f}",
            f"G1 Z{Z0:.4f} F2400"]
    out += [f"X{p:.4f} Y{q:.4f} A{r:.4f} B{t:.4f}" for p, q, r, t in zip(x[1:], y[1:], a[1:], b[1:])]
    return "\n".join(out + ["M2", "%", ""])


_SCALED = re.compile(r"\[#<([xyzf])scale>\*(-?[0-9.]+)\]")


def linuxcnc_3d_chips(out_path: str, source: str | None = None) -> str | None:
    """Translate LinuxCNC's 3D_Chips.ngc into the workspace (see the module docstring); returns
    ``out_path``, or None when LinuxCNC's file is not installed."""
    src = source or next((p for p in LINUXCNC_3D_CHIPS if os.path.exists(p)), None)
    if src is None or not os.path.exists(src):
        return None
    off = dict(zip("xyz", CHIPS_OFFSET))
    lines = [f"( translated from {src}: scales evaluated, moved by X{off['x']:g} Y{off['y']:g} "
             f"Z{off['z']:g}, feeds x{CHIPS_FEED_SCALE:g} )"]

    def value(m):
        axis, v = m.group(1), float(m.group(2))
        return f"{v * CHIPS_FEED_SCALE:g}" if axis == "f" else f"{v + off[axis]:.4f}"

    with open(src) as f:
        for raw in f:
            line = raw.strip()
            if not line or line.startswith("#<"):
                continue
            if line.startswith("("):
                lines.append(line)
                continue
            line = line.replace("T#<toolno>", "T1").replace("S#<rpm>", "S1600")
            lines.append(_SCALED.sub(value, line))
    with open(out_path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return out_path


PROGRAMS = {"wavy_row.ngc": wavy_row, "freeform_raster.ngc": freeform_raster,
            "tilting_chain.ngc": tilting_chain}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=HERE)
    ap.add_argument("--linuxcnc", action="store_true",
                    help="also write linuxcnc_3d_chips.ngc (do not commit it: GPL)")
    args = ap.parse_args()
    for name, make in PROGRAMS.items():
        with open(os.path.join(args.out, name), "w") as f:
            f.write(make())
    if args.linuxcnc:
        print(linuxcnc_3d_chips(os.path.join(args.out, "linuxcnc_3d_chips.ngc")))


if __name__ == "__main__":
    main()
