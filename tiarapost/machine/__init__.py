"""Machine model: design parameters (TOML) → nominal parameters through the HTM chain."""
from __future__ import annotations

from .config import MachineConfig, bundled_machine_path, load_machine_config

__all__ = ["MachineConfig", "bundled_machine_path", "load_machine_config", "load_machine"]


def load_machine(path=None):
    """Load a machine file and compute its nominal model (:class:`~.model.Machine`)."""
    from .model import Machine

    return Machine.from_config(load_machine_config(path))
