"""An emulated STG-II card (port-I/O object) with the behaviour the thesis ran into.

Modelled (thesis wording in brackets):

* Two 82C55s. A port configured as input reads its pin; an unconnected pin is pulled up and
  reads high ["inputs will default to high if a line is broken", §4.6.2]. An output port
  drives its latch and reads back what was last written; writing to a port while it is an
  input only sets the latch ["reading will return … whatever you last wrote"].
* Writing ``D_DIR`` clears ``CNTRL0`` ["the direction of port D can be reset later, but CNTRL0
  will be cleared"]; ``CNTRL0`` writes are ignored until ``D_DIR`` has been written once
  ["works only after port D has been set … by D_DIR"].
* The brake line is pin D0: high (also when floating) = brakes hold, low = released.
* Encoder counters read garbage until master reset + ×4 quadrature mode + counter reset
  [§4.6.1 "the encoder counts were incorrect … the card was not initialized"].
* BRDTST returns the board's serial signature nibbles.
* DAC registers: volts = (0x1000 − register) × 20 V / 8192.
* The index-pulse latch (``IDLEN`` arms per axis, ``IDL`` reads the latched bits; the
  register model of ``stg.py``).
* Optionally the machine behind the card: ``machine`` is a :class:`~.sim.SimBackend` whose six
  axes are driven by the card's DAC pins, amplifier-enable pins (A2–A7) and brake pin (D0);
  :meth:`CardEmulator.advance` integrates them and feeds back the encoder counts, the limit
  and fault input pins (Appendix B wiring) and the index pulses. So the driver — init,
  homing on switch + index, play — runs end to end against the emulator.

``writes`` records every write as ``(addr, value, brakes_hold_after)``; tests use it to prove
the init sequence never releases the brakes (kept as flat integers: a list of tuples that grows
by 18 a cycle made Python's garbage collector run every ~40 cycles, in the loop). A word
access is the two byte accesses at ``addr`` and ``addr + 1``, low byte first (the counter pairs
and the DACs are read and written by word).
"""
from __future__ import annotations

from array import array

from .stg import (ABC_DIR, BRDTST, CMD_LATCH, CMD_MASTER_RESET, CMD_QUAD_X4, CMD_RESET_ADDR,
                  CMD_RESET_CNT, CNT_C, CNT_D, CNTRL0, D_DIR, DAC_0, DAC_ZERO, IDL, IDLEN,
                  N_AXES, PORT_A, PORT_B, PORT_C, PORT_D)

_SIGNATURE_READS = (0xA0, 0x10, 0xC0, 0x30, 0xD0, 0x50, 0xE0, 0x70)  # bits 2,4,5,6 → 0x74
GARBAGE = 0x5A3C71
_PORTS = {PORT_A: "A", PORT_B: "B", PORT_C: "C", PORT_D: "D"}
_CNT_D_CH = {a: ch for ch, a in enumerate(CNT_D)}
_CNT_C_CH = {a: ch for ch, a in enumerate(CNT_C)}
#: a word access at an even counter address reaches counter ch (low byte) and ch + 1 (high)
_CNT_D_PAIR = {a: ch for ch, a in enumerate(CNT_D) if ch % 2 == 0}
_CNT_C_PAIR = {a: ch for ch, a in enumerate(CNT_C) if ch % 2 == 0}


class CardEmulator:
    """Port-I/O object emulating one STG-II at ``base`` (with ``machine`` behind it, or none)."""

    def __init__(self, base: int = 0x300, machine=None):
        self.base = base
        self.latch = {"A": 0, "B": 0, "C": 0, "D": 0}
        self.is_input = {"A": 0xFF, "B": 0xFF, "C": 0xFF, "D": 0xFF}   # power-on: all inputs
        self.pins_in = {"A": 0xFF, "B": 0xFF, "C": 0xFF, "D": 0xFF}    # external drive (pulled up)
        self.cntrl0 = 0
        self.d_dir_written = False
        self.dac = [DAC_ZERO] * 8
        self.position = [0] * 8          # true quadrature counts of the encoders
        self._zero = [0] * 8
        self._ready = [False] * 8
        self._mode_x4 = [False] * 8
        self._latched = [0] * 8
        self._ptr = [0] * 8
        self._sig = 0
        self.index_enable = 0
        self.index_latch = 0
        self._writes = array("q")   # addr, value, hold, addr, value, hold, ...
        self.machine = machine
        self._hold = True   # brakes_hold(), kept current by every write that can change it
        if machine is not None:
            self._sense()

    @property
    def writes(self) -> list[tuple[int, int, bool]]:
        w = self._writes
        return list(zip(w[0::3], w[1::3], map(bool, w[2::3])))

    # --- the machine behind the card ------------------------------------------------------
    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` pass for the attached machine: drive it from the output pins, then
        sense its encoders, switches, faults and index pulses."""
        m = self.machine
        if m is None:
            return
        m.volts = [self.dac_volts(ch) for ch in range(N_AXES)]
        m.enabled = self.amp_enabled()
        m.brake_hold = self.brakes_hold()
        m.advance(dt_s)
        self._sense()
        for i in range(N_AXES):
            if m.index_seen(i) and self.index_enable & (1 << i):
                self.index_latch |= 1 << i

    def _sense(self) -> None:
        counts, word = self.machine.read()
        self.position[:N_AXES] = counts
        self.set_input_word(word)

    # --- world side ---------------------------------------------------------------------
    def pin(self, port: str) -> int:
        """Pin levels of ``port`` (outputs drive their latch, inputs read their drive)."""
        d = self.is_input[port]
        return (self.pins_in[port] & d) | (self.latch[port] & ~d & 0xFF)

    def brakes_hold(self) -> bool:
        return bool(self.pin("D") & 1)

    def _d_changed(self) -> None:
        self._hold = self.brakes_hold()

    def amp_enabled(self) -> list[bool]:
        a = self.pin("A")
        return [bool(a & (1 << b)) for b in (2, 3, 4, 5, 6, 7)]

    def dac_volts(self, ch: int) -> float:
        return (DAC_ZERO - self.dac[ch]) * 20.0 / 8192

    def set_input_word(self, word: int) -> None:
        """Drive the input pins from an Appendix-B word (A | B<<8 | C<<16 | D<<24)."""
        for i, p in enumerate("ABCD"):
            self.pins_in[p] = (word >> (8 * i)) & 0xFF
        self._d_changed()

    # --- port I/O -------------------------------------------------------------------------
    def inb(self, addr: int) -> int:
        a = addr - self.base
        if a in _CNT_D_CH:
            ch = _CNT_D_CH[a]
            ptr = self._ptr[ch]
            self._ptr[ch] = (ptr + 1) % 3
            return (self._latched[ch] >> (8 * ptr)) & 0xFF
        if a in _PORTS:
            return self.pin(_PORTS[a])
        if a == CNTRL0:
            return self.cntrl0
        if a == IDL:
            return self.index_latch
        if a == BRDTST:
            v = _SIGNATURE_READS[self._sig % 8]
            self._sig += 1
            return v
        return 0xFF

    def outb(self, value: int, addr: int) -> None:
        a = addr - self.base
        value &= 0xFF
        if a in _CNT_C_CH:
            self._counter_cmd(_CNT_C_CH[a], value)
        elif a in _PORTS:
            self.latch[_PORTS[a]] = value
            self._d_changed()
        elif a == ABC_DIR and value & 0x80:
            self.is_input["A"] = 0xFF if value & 0x10 else 0
            self.is_input["B"] = 0xFF if value & 0x02 else 0
            self.is_input["C"] = (0xF0 if value & 0x08 else 0) | (0x0F if value & 0x01 else 0)
        elif a == D_DIR and value & 0x80:
            self.is_input["D"] = (0xF0 if value & 0x08 else 0) | (0x0F if value & 0x01 else 0)
            self.cntrl0 = 0                    # §4.6.2
            self.d_dir_written = True
            self._d_changed()
        elif a == CNTRL0:
            if self.d_dir_written:
                self.cntrl0 = value
        elif a == IDLEN:
            self.index_enable = value
            self.index_latch &= value          # disarming clears the latch
        self._writes.extend((a, value, self._hold))

    def inw(self, addr: int) -> int:
        a = addr - self.base
        ch = _CNT_D_PAIR.get(a)
        if ch is None:
            return self.inb(addr) | (self.inb(addr + 1) << 8)
        ptr, latched = self._ptr, self._latched   # both counters' byte pointers advance
        p0, p1 = ptr[ch], ptr[ch + 1]
        ptr[ch], ptr[ch + 1] = (p0 + 1) % 3, (p1 + 1) % 3
        return ((latched[ch] >> (8 * p0)) & 0xFF) | (((latched[ch + 1] >> (8 * p1)) & 0xFF) << 8)

    def outw(self, value: int, addr: int) -> None:
        a = addr - self.base
        if DAC_0 <= a < DAC_0 + 16 and (a - DAC_0) % 2 == 0:
            self.dac[(a - DAC_0) // 2] = value & 0x1FFF
            self._writes.extend((a, value & 0xFFFF, self._hold))
            return
        ch = _CNT_C_PAIR.get(a)
        if ch is None:
            self.outb(value & 0xFF, addr)
            self.outb((value >> 8) & 0xFF, addr + 1)
            return
        lo, hi = value & 0xFF, (value >> 8) & 0xFF   # two counter commands: D0 unchanged
        if lo == hi == CMD_RESET_ADDR:   # the cycle's second command, inline
            self._ptr[ch] = self._ptr[ch + 1] = 0
        else:
            self._counter_cmd(ch, lo)
            self._counter_cmd(ch + 1, hi)
        self._writes.extend((a, lo, self._hold, a + 1, hi, self._hold))

    def _counter_cmd(self, ch: int, cmd: int) -> None:
        if cmd == CMD_LATCH:   # the two commands of every cycle first
            if self._ready[ch]:
                v = self.position[ch] - self._zero[ch]
            else:   # power-on state: ×1 counting from a garbage value (§4.6.1)
                v = GARBAGE + self.position[ch] // 4
            self._latched[ch] = v & 0xFFFFFF
        elif cmd == CMD_RESET_ADDR:
            self._ptr[ch] = 0
        elif cmd == CMD_MASTER_RESET:
            self._mode_x4[ch] = False
            self._ready[ch] = False
        elif cmd == CMD_QUAD_X4:
            self._mode_x4[ch] = True
        elif cmd == CMD_RESET_CNT:
            self._zero[ch] = self.position[ch]
            self._ready[ch] = self._mode_x4[ch]
