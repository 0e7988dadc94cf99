"""Runtime backends: one :class:`Backend` protocol, a simulator and the STG-II card driver.

* ``sim`` (:class:`~.sim.SimBackend`): six simulated axes (plant.py), deterministic,
  virtual time, with fault injection.
* ``stg`` (:class:`~.stg.StgBackend`): the Servo-To-Go STG-II register-level driver over an
  injectable port-I/O object (``/dev/port`` on the real machine; :mod:`.card_emulator` in tests).
"""
from __future__ import annotations

from typing import Protocol, Sequence


class Backend(Protocol):
    """What the servo loop needs from the machine, once per 0.3 ms cycle.

    DAC codes are signed 13-bit integers (−4096..4095, 2.44 mV each, 0 = 0 V). Positions are raw
    encoder counts (the runtime keeps the home offsets). The input word has the Appendix B
    layout (``iomap``).
    """

    name: str

    def open(self) -> None:
        """Bring the hardware to the safe state (DACs 0, amplifiers off, brakes holding)."""

    def read(self) -> tuple[list[int], int]:
        """Latch and read the six encoder counters and the 32 digital inputs."""

    def write_dacs(self, codes: Sequence[int]) -> None:
        """Write six DAC codes."""

    def set_amplifiers(self, enabled: Sequence[bool]) -> None:
        """Enable/disable the six amplifiers."""

    def set_brakes(self, hold: bool) -> None:
        """``True``: all six brakes hold (D0 high); ``False``: release them."""

    def index_seen(self, axis: int) -> bool:
        """Whether the encoder index pulse of ``axis`` passed since the last call."""

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` of machine time pass (the simulator integrates; hardware: no-op)."""

    def close(self) -> None:
        """Return to the safe state and release the hardware."""


def make_backend(name: str, *, servo=None, initial_mm=None, faults=(), port=None,
                 base=None, homed=True):
    """Build backend ``name`` (``"sim"`` or ``"stg"``)."""
    from ...errors import UsageError

    if name == "sim":
        from .sim import SimBackend

        return SimBackend(servo=servo, initial_mm=initial_mm, faults=faults, homed=homed)
    if name == "stg":
        if faults:
            raise UsageError("--fault is for the simulator only")
        from .stg import StgBackend

        return StgBackend(port=port, base=base)
    raise UsageError(f"unknown backend {name!r} (sim or stg)")
