"""tiarapost machine: the nominal model computed from the machine file."""
from __future__ import annotations

from ._common import add_machine_argument, load_machine, print_json

HELP = "show the nominal model (Appendix A tables) computed from the machine file"


def add_arguments(p):
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def document(m) -> dict:
    tables = {}
    for k in sorted((k for k in m.tables if k.startswith("A.")), key=lambda s: int(s[2:])):
        tables[k] = m.tables[k]
    return {
        "name": m.config.name,
        "file": m.config.path,
        "hash": m.hash,
        "tables": tables,
        "slide_joint_home": m.F_l,
        "slide_axis": m.U,
        "platform_joint": m.P_G,
        "platform_joint_vector": m.joint_vector_G,
        "platform_joint_axis1": m.axis1_G,
        "leg_length": m.L,
        "stroke": m.stroke,
        "overridden": list(m.overridden),
        "dynamics": vars(m.dynamics),
        "blu_mm": m.servo.blu_mm,
    }


def run(args) -> int:
    m = load_machine(args)
    doc = document(m)
    if args.json:
        print_json(doc)
        return 0
    print(f"{m.config.name}  ({m.config.path}, hash {m.hash[:12]})")
    print(f"{'axis':>4} {'F_l x':>10} {'F_l y':>10} {'F_l z':>10} {'leg L':>9} {'stroke':>7}")
    for a in range(6):
        x, y, z = m.F_l[a]
        print(f"{a:>4} {x:>10.4f} {y:>10.4f} {z:>10.4f} {m.L[a]:>9.2f} {m.stroke[a]:>7.1f}")
    if m.overridden:
        print(f"overridden by the machine file: {', '.join(m.overridden)}")
    return 0
