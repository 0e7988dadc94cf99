"""Servo-To-Go STG-II register-level driver (thesis §4.3, §4.6, Appendix B).

Register map (offsets from the card base, I/O space; the Model 2 layout)::

    CNTn_D / CNTn_C  0x00..0x0F  8 × 24-bit quadrature counters, data/control bytes
                     (pairs: CNT0_D 0x00, CNT1_D 0x01, CNT0_C 0x02, CNT1_C 0x03, CNT2_D 0x04 …)
    DAC_n            0x10 + 2n   13-bit DAC, word; code 0x1000 = 0 V, written as 0x1000 − c
    PORT_A 0x400, PORT_B 0x402, PORT_C 0x404, ABC_DIR 0x406   82C55 #1 (A, B, C, mode word)
    CNTRL0 0x401, BRDTST 0x403, PORT_D 0x405, D_DIR 0x407     82C55 #2 (its A, B, C, mode)
    IDL 0x408 (read), IDLEN 0x409 (write)                     index-pulse latch (see below)

Index-pulse latch. The thesis names no register for it; the STG-II routes each encoder's
index pulse to a latch (the sample code calls it through the interrupt controller). We model
it as: ``IDLEN`` bit n = 1 arms the latch of axis n, 0 disarms and clears it; ``IDL`` bit n
reads 1 once an index pulse of axis n passed while armed. :meth:`StgBackend.index_seen`
reads the bit and re-arms (clear, then arm). The offsets are our assumption, one pair of
constants to change against the card's manual.

Direction (mode) words: bit 7 = 1, and a 1 bit makes the port an input — #1: bit4 A,
bit3 C-upper, bit1 B, bit0 C-lower; #2: bit4 CNTRL0, bit3 D-upper, bit1 BRDTST, bit0 D-lower.

Init sequence (:data:`INIT_STEPS`, §4.6.1–4.6.2): board detection (BRDTST serial signature),
then port D all INPUT (D0 floats high → brakes hold), D latch ← brakes-hold, CNTRL0 set and
saved, port D ← upper input / lower output (this clears CNTRL0 on the card; D0 drives the
latched 1 → still holding), CNTRL0 restored and verified, port A latch ← 0 (amplifiers off),
ABC_DIR ← A output, B/C input, DACs ← 0 V, counters: master reset, input/output control,
×4 quadrature, reset to 0. ``tests/runtime/test_stg.py`` checks D0 after every write.

The port-I/O object (``inb(addr)``, ``outb(value, addr)``, ``inw``, ``outw``) is injected;
:class:`DevPort` is the real one over ``/dev/port`` (opened lazily, needs root/CAP_SYS_RAWIO).
Three operations are optional (the driver falls back to the four above): ``insw(addr, n)``,
``n`` word reads of one register (x86 ``rep insw``; a counter pair's three byte lanes),
``outw_block(addr, words)``, words to consecutive word registers (the DACs; through
``/dev/port`` one system call for the same byte cycles), and ``transfer(plan)``, a register
plan — a tuple of ``(op, addr, arg)`` accesses, built once at open — executed in order,
returning the values read (:func:`run_plan` is the reference, access by access).

Per cycle (:meth:`StgBackend.read`, :meth:`StgBackend.write_dacs`): 20 port accesses — per
counter pair one latch command word and three data words, port B, the word C|D, six DAC
words — in two calls on the port object (the read plan, the DAC block). Port A (amplifier
enables, outputs only; Appendix B puts no input there) is not read back: the word's low byte
is the driver's latch, which is what an 82C55 output port reads back.
"""
from __future__ import annotations

import os

from ...errors import RuntimeFault
from .. import iomap

CNT_D = (0x00, 0x01, 0x04, 0x05, 0x08, 0x09, 0x0C, 0x0D)
CNT_C = (0x02, 0x03, 0x06, 0x07, 0x0A, 0x0B, 0x0E, 0x0F)
DAC_0 = 0x10
PORT_A, PORT_B, PORT_C, ABC_DIR = 0x400, 0x402, 0x404, 0x406
CNTRL0, BRDTST, PORT_D, D_DIR = 0x401, 0x403, 0x405, 0x407
IDL, IDLEN = 0x408, 0x409
#: mode words (bit set = input)
ABC_A_OUT_BC_IN = 0x80 | 0x08 | 0x02 | 0x01
D_ALL_IN = 0x80 | 0x08 | 0x02 | 0x01
D_HI_IN_LO_OUT = 0x80 | 0x08 | 0x02
#: CNTRL0: interrupt request select (IRQ 5) with the calibration bit high, as STG code does
CNTRL0_IRQ5 = 0x88 | 0x04
#: LS7166 counter commands
CMD_MASTER_RESET, CMD_INPUT_CTRL, CMD_OUTPUT_CTRL, CMD_QUAD_X4 = 0x20, 0x68, 0x80, 0xC3
CMD_RESET_CNT, CMD_LATCH, CMD_RESET_ADDR = 0x04, 0x03, 0x01
BRDTST_SIGNATURE = 0x74
#: the per-cycle counter read by word access, two counters per access (as the STG sample code
#: does): CNTn_D/CNTn+1_D and CNTn_C/CNTn+1_C sit at adjacent addresses, so one ``outw`` commands
#: both counters of a pair and one ``inw`` reads one byte of each. The LS7166 master-control
#: command 0x03 is two bits: bit 1 latches the counter into the output latch, bit 0 (RADR)
#: resets the byte pointer — so one command per cycle, as LinuxCNC's ``hal_stg.c``
#: (``stg_counter_read``: ``outb(0x03, CTRL)``, then three data reads) and the STG sample code's
#: latch word 0x0303 do; the separate reset-pointer command (0x01) is not needed after it.
PAIRS = ((0, 1), (2, 3), (4, 5))
LATCH_PAIR = CMD_LATCH | CMD_LATCH << 8
RESET_ADDR_PAIR = CMD_RESET_ADDR | CMD_RESET_ADDR << 8
DAC_MAX_REG = 0x1FFF
#: register-plan operations: ``(OUTW, addr, word)``, ``(INSW, addr, n)``, ``(INB, addr, 0)``,
#: ``(INW, addr, 0)``
OUTW, INSW, INB, INW = "outw", "insw", "inb", "inw"
#: the 24-bit counter: its modulus mask and half range (for the unwrap)
WRAP, HALF = 0xFFFFFF, 0x800000
BASES = tuple(0x200 + 0x20 * i for i in range(15, -1, -1))
DAC_ZERO = 0x1000
#: DAC code → register word (``0x1000 − code``) for every code the 13-bit register holds
_DAC_WORD = {DAC_ZERO - r: r for r in range(DAC_MAX_REG + 1)}
N_AXES = 6


class DevPort:
    """x86 port I/O through ``/dev/port`` (opened on first use)."""

    def __init__(self, path: str = "/dev/port"):
        self.path = path
        self._fd = None

    def _open(self) -> int:
        if self._fd is None:
            try:
                self._fd = os.open(self.path, os.O_RDWR | os.O_SYNC)
            except OSError as exc:
                raise RuntimeFault(f"stg backend: cannot open {self.path} ({exc.strerror}); "
                                   "it needs root (CAP_SYS_RAWIO) on the machine with the "
                                   "STG-II card") from None
        return self._fd

    def inb(self, addr: int) -> int:
        b = os.pread(self._open(), 1, addr)
        if len(b) != 1:
            raise RuntimeFault(f"stg backend: {self.path} is not a port-I/O device (short read "
                               f"at {addr:#x})")
        return b[0]

    def outb(self, value: int, addr: int) -> None:
        os.pwrite(self._open(), bytes([value & 0xFF]), addr)

    def inw(self, addr: int) -> int:
        b = os.pread(self._open(), 2, addr)   # /dev/port: two byte reads, one system call
        if len(b) != 2:
            raise RuntimeFault(f"stg backend: {self.path} is not a port-I/O device (short read "
                               f"at {addr:#x})")
        return b[0] | (b[1] << 8)

    def outw(self, value: int, addr: int) -> None:
        os.pwrite(self._open(), bytes([value & 0xFF, (value >> 8) & 0xFF]), addr)

    def insw(self, addr: int, n: int) -> tuple[int, ...]:
        """``n`` word reads of one register (``/dev/port`` has no repeat: ``n`` calls)."""
        return tuple([self.inw(addr) for _ in range(n)])

    def transfer(self, plan) -> list[int]:
        """A register plan, access by access (one system call each)."""
        return run_plan(self, plan)

    def outw_block(self, addr: int, words) -> None:
        """Words to consecutive word registers from ``addr``: one ``pwrite`` — the kernel
        writes the bytes one port at a time, low byte first, exactly as :meth:`outw` does
        word by word."""
        data = bytearray(2 * len(words))
        for k, w in enumerate(words):
            data[2 * k] = w & 0xFF
            data[2 * k + 1] = (w >> 8) & 0xFF
        os.pwrite(self._open(), data, addr)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def run_plan(port, plan) -> list[int]:
    """Execute a register plan on ``port`` access by access; the values read, in order."""
    out: list[int] = []
    insw = getattr(port, "insw", None)
    for op, addr, arg in plan:
        if op == OUTW:
            port.outw(arg, addr)
        elif op == INSW:
            out.extend(insw(addr, arg) if insw is not None
                       else [port.inw(addr) for _ in range(arg)])
        elif op == INB:
            out.append(port.inb(addr))
        elif op == INW:
            out.append(port.inw(addr))
        else:
            raise ValueError(f"register plan: unknown operation {op!r}")
    return out


def board_present(port, base: int) -> bool:
    """BRDTST check: 8 reads; high nibbles with bit 3 set name the bits of the signature."""
    seq = 0
    for _ in range(8):
        nib = port.inb(base + BRDTST) >> 4
        if nib & 8:
            seq |= 1 << (nib & 7)
    return seq == BRDTST_SIGNATURE


class StgBackend:
    """The STG-II card behind the :class:`Backend` protocol."""

    name = "stg"

    def __init__(self, port=None, base: int | None = None):
        self.port = port if port is not None else DevPort()
        self.base = base
        self._ext = [0] * N_AXES   # extended (unwrapped) counts; ≡ the 24-bit raw value
        self.port_d = 0
        self.port_a = 0            # the amplifier-enable latch last written
        self.is_open = False
        self._index_armed = 0
        # the card emulator lets its simulated axes move; on hardware time passes by itself
        self._port_advance = getattr(self.port, "advance", None)
        if base is not None:
            self._cycle_io()

    # --- init ---------------------------------------------------------------------------
    def find_base(self) -> int:
        for b in ((self.base,) if self.base is not None else BASES):
            if board_present(self.port, b):
                return b
        raise RuntimeFault("stg backend: no STG-II card found (BRDTST signature absent at "
                           + (hex(self.base) if self.base is not None else "0x200–0x3E0") + ")")

    def open(self) -> None:
        """Detect the card and run the safe init sequence (brakes never released)."""
        self.base = self.find_base()
        p, b = self.port, self.base
        p.outb(D_ALL_IN, b + D_DIR)              # D all input: D0 pulled up = brakes hold
        self.port_d = 1 << iomap.BRAKE_BIT_D      # latch: brakes hold, D1..D3 low
        p.outb(self.port_d, b + PORT_D)
        p.outb(CNTRL0_IRQ5, b + CNTRL0)
        saved = p.inb(b + CNTRL0)                 # save CNTRL0 (§4.6.2)
        p.outb(D_HI_IN_LO_OUT, b + D_DIR)        # clears CNTRL0 on the card
        p.outb(saved, b + CNTRL0)                # restore it
        if p.inb(b + CNTRL0) != saved:
            raise RuntimeFault("stg backend: CNTRL0 did not restore after setting D_DIR")
        self.port_a = 0
        p.outb(0, b + PORT_A)                    # amplifiers disabled in the latch first
        p.outb(ABC_A_OUT_BC_IN, b + ABC_DIR)
        p.outb(0, b + IDLEN)                     # index latches disarmed and cleared
        self._index_armed = 0
        for axis in range(8):
            p.outw(DAC_ZERO, b + DAC_0 + 2 * axis)
        for c in CNT_C:                          # counters wrong until initialised (§4.6.1)
            for cmd in (CMD_MASTER_RESET, CMD_INPUT_CTRL, CMD_OUTPUT_CTRL, CMD_QUAD_X4,
                        CMD_RESET_CNT):
                p.outb(cmd, b + c)
        self._ext = [0] * N_AXES
        self._cycle_io()
        self.is_open = True

    def _cycle_io(self) -> None:
        """The per-cycle register plan, computed once (the base is known now): addresses,
        the port methods (block operations where the port object has them), buffers."""
        b, p = self.base, self.port
        # per pair: latch both counters (and rewind their byte pointers), three data words;
        # then port B and the word PORT_C (82C55 #1, low lane) | PORT_D (#2's port C, high)
        self._read_plan = tuple(
            op for i, _j in PAIRS
            for op in ((OUTW, b + CNT_C[i], LATCH_PAIR), (INSW, b + CNT_D[i], 3))) + (
            (INB, b + PORT_B, 0), (INW, b + PORT_C, 0))
        self._dac_addr = tuple(b + DAC_0 + 2 * axis for axis in range(N_AXES))
        self._dac_base = b + DAC_0
        transfer = getattr(p, "transfer", None)
        self._transfer = transfer if transfer is not None else self._transfer_by_access
        block = getattr(p, "outw_block", None)
        self._outw_block = block if block is not None else self._outw_block_by_word

    def _transfer_by_access(self, plan) -> list[int]:
        return run_plan(self.port, plan)

    def _outw_block_by_word(self, addr: int, words) -> None:
        outw = self.port.outw
        for k, w in enumerate(words):
            outw(w, addr + 2 * k)

    # --- Backend protocol -----------------------------------------------------------------
    def read(self):
        """Latch and read the six counters (per pair: one latch word, three data words —
        12 accesses), then port B and the word C|D; port A is the driver's own latch.

        Each 24-bit count is unwrapped to the value nearest the last one (the counters wrap;
        between two reads an axis moves far less than 2²³ counts). The three pairs are
        written out (a loop over them cost ≈ 1 µs more a cycle): in each pair's words the
        low byte lane is counter 2k, the high lane counter 2k + 1."""
        a0, a1, a2, b0, b1, b2, c0, c1, c2, port_b, port_cd = self._transfer(self._read_plan)
        x = self._ext
        e = x[0]
        x[0] = e + (((a0 & 0xFF | (a1 & 0xFF) << 8 | (a2 & 0xFF) << 16) - e + HALF) & WRAP) - HALF
        e = x[1]
        x[1] = e + (((a0 >> 8 | a1 & 0xFF00 | (a2 & 0xFF00) << 8) - e + HALF) & WRAP) - HALF
        e = x[2]
        x[2] = e + (((b0 & 0xFF | (b1 & 0xFF) << 8 | (b2 & 0xFF) << 16) - e + HALF) & WRAP) - HALF
        e = x[3]
        x[3] = e + (((b0 >> 8 | b1 & 0xFF00 | (b2 & 0xFF00) << 8) - e + HALF) & WRAP) - HALF
        e = x[4]
        x[4] = e + (((c0 & 0xFF | (c1 & 0xFF) << 8 | (c2 & 0xFF) << 16) - e + HALF) & WRAP) - HALF
        e = x[5]
        x[5] = e + (((c0 >> 8 | c1 & 0xFF00 | (c2 & 0xFF00) << 8) - e + HALF) & WRAP) - HALF
        return x[:], self.port_a | port_b << 8 | port_cd << 16

    def write_dacs(self, codes) -> None:
        """Six DAC words, ``0x1000 − code`` clamped to the register's 13 bits, in one block.

        The words come from a table of every code the register holds (one look-up each, and
        the same int objects every cycle); anything else — a code out of range, not an
        integer — takes the converting, clamping path."""
        try:
            words = [_DAC_WORD[c] for c in codes]
        except (KeyError, TypeError):
            words = [r if 0 <= (r := DAC_ZERO - int(c)) <= DAC_MAX_REG
                     else (0 if r < 0 else DAC_MAX_REG) for c in codes]
        self._outw_block(self._dac_base, words)

    def set_amplifiers(self, enabled) -> None:
        self.port_a = iomap.amp_port_a(enabled)
        self.port.outb(self.port_a, self.base + PORT_A)

    def set_brakes(self, hold: bool) -> None:
        bit = 1 << iomap.BRAKE_BIT_D
        self.port_d = (self.port_d | bit) if hold else (self.port_d & ~bit)
        self.port.outb(self.port_d & 0x0F, self.base + PORT_D)

    def index_seen(self, axis: int) -> bool:
        """Read the index latch of ``axis``; clear and re-arm it (armed on the first call)."""
        p, b, bit = self.port, self.base, 1 << axis
        seen = bool(self._index_armed & bit) and bool(p.inb(b + IDL) & bit)
        if seen or not self._index_armed & bit:
            p.outb(self._index_armed & ~bit, b + IDLEN)   # clear
            self._index_armed |= bit
            p.outb(self._index_armed, b + IDLEN)          # re-arm
        return seen

    def advance(self, dt_s: float) -> None:
        if self._port_advance is not None:
            self._port_advance(dt_s)

    def close(self) -> None:
        if self.is_open:
            self.set_brakes(True)
            self.write_dacs([0] * N_AXES)
            self.set_amplifiers([False] * N_AXES)
            self.is_open = False
        close = getattr(self.port, "close", None)
        if close:
            close()
