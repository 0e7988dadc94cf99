"""Helpers shared by the command modules: machine option, JSON output."""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def add_machine_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--machine", metavar="F", default=None,
                        help="machine file (TOML); default: the bundled Tiara machine")


def load_machine(args):
    from ..machine import load_machine as _load

    return _load(getattr(args, "machine", None))


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def print_json(doc) -> None:
    """Write one JSON document to stdout (NaN/inf become null)."""
    json.dump(_plain(doc), sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")


def eprint(*args) -> None:
    print(*args, file=sys.stderr)
