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

* The LS7166 master-control command decoded by bit: bit 0 resets the byte pointer, bit 1
  latches the count, bit 2 resets the counter, bit 5 is the master reset — so the cycle's one
  latch command 0x03 also rewinds the byte pointer.

``writes`` records every write as ``(addr, value, brakes_hold_after)``; tests use it to prove
the init sequence never releases the brakes. It is kept packed as one list of integers, one
per write (address | value << 16 | hold << 32), a block write as a header and its words: a
list of tuples that grew every cycle made Python's garbage collector run every ~40 cycles, in
the loop (integers are not tracked by it), and a typed array converts every integer appended
(extending one by six words cost ≈ 0.7 µs on the benchmark machine, a list ≈ 0.06 µs). A word
access is the two byte accesses at ``addr`` and ``addr + 1``, low byte first, except a DAC
register, which is one word (recorded as one write). The optional operations of the port
protocol (``stg``) — ``insw`` (one register read ``n`` times), ``outw_block`` (consecutive word
registers) and ``transfer`` (a register plan) — behave exactly as the accesses they stand for
(a test compares them with the four basic methods), with fast paths for the cycle's: the
driver's read plan in one pass, a just-latched counter pair read three times, the six DACs.
The pins the input registers read are recomputed when a write or :meth:`set_input_word`
changes them, not on every read.
"""
from __future__ import annotations

from collections import deque

from .stg import (ABC_DIR, BRDTST, CMD_LATCH, CMD_QUAD_X4, CNT_C, CNT_D, CNTRL0, D_DIR, DAC_0,
                  DAC_ZERO, IDL, IDLEN, INB, INSW, INW, LATCH_PAIR, N_AXES, OUTW, PORT_A,
                  PORT_B, PORT_C, PORT_D, run_plan)

_SIGNATURE_READS = (0xA0, 0x10, 0xC0, 0x30, 0xD0, 0x50, 0xE0, 0x70)  # bits 2,4,5,6 → 0x74
GARBAGE = 0x5A3C71
_PORTS = {PORT_A: "A", PORT_B: "B", PORT_C: "C", PORT_D: "D"}
#: LS7166 master control register (bits 7-6 = 00): the bits act one by one
MCR_RADR, MCR_LATCH, MCR_RESET_CNT, MCR_MASTER_RESET = 0x01, 0x02, 0x04, 0x20
_N_DAC = 8


class CardEmulator:
    """Port-I/O object emulating one STG-II at ``base`` (with ``machine`` behind it, or none);
    ``record=False`` keeps no write record (≈ 136 B a cycle: 230 MB over 500 s of play)."""

    def __init__(self, base: int = 0x300, machine=None, record: bool = True):
        self.base = base
        self.latch = {"A": 0, "B": 0, "C": 0, "D": 0}
        self.is_input = {"A": 0xFF, "B": 0xFF, "C": 0xFF, "D": 0xFF}   # power-on: all inputs
        self.pins_in = {"A": 0xFF, "B": 0xFF, "C": 0xFF, "D": 0xFF}    # external drive (pulled up)
        self.cntrl0 = 0
        self.d_dir_written = False
        self.dac = [DAC_ZERO] * _N_DAC
        self.position = [0] * 8          # true quadrature counts of the encoders
        self._zero = [0] * 8
        self._ready = [False] * 8
        self._mode_x4 = [False] * 8
        self._latched = [0] * 8
        self._ptr = [0] * 8
        self._sig = 0
        self.index_enable = 0
        self.index_latch = 0
        # the write record (see ``writes``): absolute address | value << 16 | hold << 32
        # (record=False, the CLI's ``--stg-port emulate``: a sink whose append and extend are
        # C no-ops, so a long emulated run holds no record; ``writes`` is then empty)
        self._w: list[int] = [] if record else deque(maxlen=0)
        # the cycle's latch word of each counter pair, recorded: [hold] → two byte writes
        self._latch_rec = {base + a: tuple((base + a | CMD_LATCH << 16 | h << 32,
                                            base + a + 1 | CMD_LATCH << 16 | h << 32)
                                           for h in (0, 1))
                           for ch, a in enumerate(CNT_C) if ch % 2 == 0}
        # absolute address → counter channel (data / control; a word reaches ch and ch + 1)
        self._cnt_d = {base + a: ch for ch, a in enumerate(CNT_D)}
        self._cnt_c = {base + a: ch for ch, a in enumerate(CNT_C)}
        self._cnt_d_pair = {base + a: ch for ch, a in enumerate(CNT_D) if ch % 2 == 0}
        self._cnt_c_pair = {base + a: ch for ch, a in enumerate(CNT_C) if ch % 2 == 0}
        self._ports = {base + a: p for a, p in _PORTS.items()}
        self._dac_base = base + DAC_0
        self._port_c = base + PORT_C
        self._port_b = base + PORT_B
        self._fused_plan, self._fused_pairs = None, ()
        self._read = {}     # absolute address → what an input-register read returns now
        self.machine = machine
        self._pins_changed()
        if machine is not None:
            self._sense()

    @property
    def writes(self) -> list[tuple[int, int, bool]]:
        """Every write: (address offset from the base, value, brakes hold after it)."""
        out, w, k, base = [], self._w, 0, self.base
        while k < len(w):
            e = w[k]
            addr, value, hold = e & 0xFFFF, (e >> 16) & 0xFFFF, bool(e >> 32 & 1)
            k += 1
            if e >> 33:                        # a block: ``value`` words follow
                out.extend((addr - base + 2 * i, w[k + i] & 0xFFFF, hold)
                           for i in range(value))
                k += value
            else:
                out.append((addr - base, value, hold))
        return out

    def _record(self, addr: int, value: int) -> None:
        self._w.append((addr & 0xFFFF) | value << 16 | self._hold << 32)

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

    def _pins_changed(self) -> None:
        """A latch, a direction or an input drive changed: the pin levels the port registers
        read, and the brake pin (for the write record)."""
        r = self._read
        for a, p in self._ports.items():
            r[a] = self.pin(p)
        self._cd = r[self._port_c] | (r[self.base + PORT_D] << 8)
        self._hold = bool(r[self.base + PORT_D] & 1)

    def amp_enabled(self) -> list[bool]:
        a = self.pin("A")
        return [bool(a & (1 << b)) for b in (2, 3, 4, 5, 6, 7)]

    def dac_volts(self, ch: int) -> float:
        """The output of DAC ``ch``: its register's low 13 bits (``dac`` holds the words as
        written)."""
        return (DAC_ZERO - (self.dac[ch] & 0x1FFF)) * 20.0 / 8192

    def set_input_word(self, word: int) -> None:
        """Drive the input pins from an Appendix-B word (A | B<<8 | C<<16 | D<<24)."""
        for i, p in enumerate("ABCD"):
            self.pins_in[p] = (word >> (8 * i)) & 0xFF
        self._pins_changed()

    # --- port I/O -------------------------------------------------------------------------
    def inb(self, addr: int) -> int:
        v = self._read.get(addr)
        if v is not None:                      # port A, B, C, D
            return v
        ch = self._cnt_d.get(addr)
        if ch is not None:
            ptr = self._ptr[ch]
            self._ptr[ch] = (ptr + 1) % 3
            return (self._latched[ch] >> (8 * ptr)) & 0xFF
        a = addr - self.base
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
        ch = self._cnt_c.get(addr)
        if ch is not None:
            self._counter_cmd(ch, value)
        elif a in _PORTS:
            self.latch[_PORTS[a]] = value
            self._pins_changed()
        elif a == ABC_DIR and value & 0x80:
            self.is_input["A"] = 0xFF if value & 0x10 else 0
            self.is_input["B"] = 0xFF if value & 0x02 else 0
            self.is_input["C"] = (0xF0 if value & 0x08 else 0) | (0x0F if value & 0x01 else 0)
            self._pins_changed()
        elif a == D_DIR and value & 0x80:
            self.is_input["D"] = (0xF0 if value & 0x08 else 0) | (0x0F if value & 0x01 else 0)
            self.cntrl0 = 0                    # §4.6.2
            self.d_dir_written = True
            self._pins_changed()
        elif a == CNTRL0:
            if self.d_dir_written:
                self.cntrl0 = value
        elif a == IDLEN:
            self.index_enable = value
            self.index_latch &= value          # disarming clears the latch
        self._record(addr, value)

    def inw(self, addr: int) -> int:
        if addr == self._port_c:               # C | D << 8, the cycle's input word
            return self._cd
        ch = self._cnt_d_pair.get(addr)
        if ch is None:
            return self.inb(addr) | (self.inb(addr + 1) << 8)
        ptr, latched = self._ptr, self._latched   # both counters' byte pointers advance
        p0, p1 = ptr[ch], ptr[ch + 1]
        ptr[ch], ptr[ch + 1] = (p0 + 1) % 3, (p1 + 1) % 3
        return ((latched[ch] >> (8 * p0)) & 0xFF) | (((latched[ch + 1] >> (8 * p1)) & 0xFF) << 8)

    def insw(self, addr: int, n: int) -> tuple[int, ...]:
        """``n`` word reads of one register, as ``n`` :meth:`inw` calls."""
        ch = self._cnt_d_pair.get(addr)
        if n == 3 and ch is not None and not (self._ptr[ch] or self._ptr[ch + 1]):
            # a just-latched pair read through: three bytes each, the pointers back at 0
            lo, hi = self._latched[ch], self._latched[ch + 1]
            return ((lo & 0xFF) | ((hi & 0xFF) << 8), ((lo >> 8) & 0xFF) | (hi & 0xFF00),
                    (lo >> 16) | ((hi >> 8) & 0xFF00))
        return tuple([self.inw(addr) for _ in range(n)])

    def outw(self, value: int, addr: int) -> None:
        ch = self._cnt_c_pair.get(addr)
        if ch is not None:
            lo, hi = value & 0xFF, (value >> 8) & 0xFF   # two counter commands: D0 unchanged
            if value == LATCH_PAIR:        # the cycle's command, inline: latch, pointers to 0
                pos, zero, ready, lat = self.position, self._zero, self._ready, self._latched
                k = ch + 1
                lat[ch] = (pos[ch] - zero[ch] if ready[ch] else GARBAGE + pos[ch] // 4) \
                    & 0xFFFFFF
                lat[k] = (pos[k] - zero[k] if ready[k] else GARBAGE + pos[k] // 4) & 0xFFFFFF
                ptr = self._ptr
                ptr[ch] = ptr[k] = 0
                self._w.extend(self._latch_rec[addr][self._hold])
                return
            else:
                self._counter_cmd(ch, lo)
                self._counter_cmd(ch + 1, hi)
                self._record(addr, lo)
                self._record(addr + 1, hi)
            return
        a = addr - self._dac_base
        if 0 <= a < 2 * _N_DAC and not a & 1:
            self.dac[a >> 1] = value & 0xFFFF
            self._record(addr, value & 0xFFFF)
            return
        self.outb(value & 0xFF, addr)
        self.outb((value >> 8) & 0xFF, addr + 1)

    def outw_block(self, addr: int, words) -> None:
        """Words to consecutive word registers from ``addr``, as that many :meth:`outw`."""
        n = len(words)
        if addr == self._dac_base and n <= _N_DAC:
            self.dac[:n] = words                # the converter takes the low 13 bits
            w = self._w
            w.append(addr | n << 16 | self._hold << 32 | 1 << 33)
            w.extend(words)
            return
        for k in range(n):
            self.outw(words[k], addr + 2 * k)

    def transfer(self, plan) -> list[int]:
        """A register plan (``stg.run_plan``: access by access). The driver's read plan —
        per counter pair the latch word and three data words, then port B and the word C|D
        — runs in one pass with the same effects (a test compares it with ``run_plan``)."""
        if plan is not self._fused_plan:
            pairs = self._cycle_pairs(plan)
            if pairs is None:
                return run_plan(self, plan)
            self._fused_plan, self._fused_pairs = plan, pairs
        pos, zero, ready, lat, ptr = (self.position, self._zero, self._ready, self._latched,
                                      self._ptr)
        rec, hold = self._w, self._hold
        out = []
        for ch, k, recs in self._fused_pairs:
            lo = (pos[ch] - zero[ch] if ready[ch] else GARBAGE + pos[ch] // 4) & 0xFFFFFF
            hi = (pos[k] - zero[k] if ready[k] else GARBAGE + pos[k] // 4) & 0xFFFFFF
            lat[ch], lat[k] = lo, hi
            ptr[ch] = ptr[k] = 0               # three reads later back at 0
            rec.extend(recs[hold])
            out += ((lo & 0xFF) | ((hi & 0xFF) << 8), ((lo >> 8) & 0xFF) | (hi & 0xFF00),
                    (lo >> 16) | ((hi >> 8) & 0xFF00))
        out.append(self._read[self._port_b])
        out.append(self._cd)
        return out

    def _cycle_pairs(self, plan):
        """``((channel, channel + 1, its latch-word records), …)`` if ``plan`` is the
        driver's read plan, else None."""
        plan = tuple(plan)
        if len(plan) < 2 or plan[-2:] != ((INB, self._port_b, 0), (INW, self._port_c, 0)):
            return None
        pairs, body = [], plan[:-2]
        if len(body) % 2:
            return None
        for (op1, c, v), (op2, d, n) in zip(body[0::2], body[1::2]):
            ch = self._cnt_c_pair.get(c)
            if (op1, v, op2, n) != (OUTW, LATCH_PAIR, INSW, 3) or ch is None \
                    or self._cnt_d_pair.get(d) != ch:
                return None
            pairs.append((ch, ch + 1, self._latch_rec[c]))
        return tuple(pairs)

    def _latch(self, ch: int) -> None:
        if self._ready[ch]:
            v = self.position[ch] - self._zero[ch]
        else:   # power-on state: ×1 counting from a garbage value (§4.6.1)
            v = GARBAGE + self.position[ch] // 4
        self._latched[ch] = v & 0xFFFFFF

    def _counter_cmd(self, ch: int, cmd: int) -> None:
        if cmd & 0xC0 == 0:                    # master control register
            if cmd & MCR_MASTER_RESET:
                self._mode_x4[ch] = False
                self._ready[ch] = False
            if cmd & MCR_RESET_CNT:
                self._zero[ch] = self.position[ch]
                self._ready[ch] = self._mode_x4[ch]
            if cmd & MCR_LATCH:
                self._latch(ch)
            if cmd & MCR_RADR:
                self._ptr[ch] = 0
        elif cmd == CMD_QUAD_X4:
            self._mode_x4[ch] = True
