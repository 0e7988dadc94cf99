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
#: both counters of a pair and one ``inw`` reads one byte of each
PAIRS = ((0, 1), (2, 3), (4, 5))
LATCH_PAIR = CMD_LATCH | CMD_LATCH << 8
RESET_ADDR_PAIR = CMD_RESET_ADDR | CMD_RESET_ADDR << 8
BASES = tuple(0x200 + 0x20 * i for i in range(15, -1, -1))
DAC_ZERO = 0x1000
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

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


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
        self._prev = [0] * 8       # 24-bit raw value last read
        self._ext = [0] * 8        # extended (unwrapped) count
        self.port_d = 0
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
        self._prev = [0] * 8
        self._ext = [0] * 8
        self._cycle_io()
        self.is_open = True

    def _cycle_io(self) -> None:
        """The per-cycle register addresses, computed once (the base is known now)."""
        b = self.base
        self._pair_io = tuple((b + CNT_C[i], b + CNT_D[i], i, j) for i, j in PAIRS)
        # PORT_C (82C55 #1, low byte lane) and PORT_D (#2's port C, high lane) are one word
        self._in_ports = (b + PORT_A, b + PORT_B, b + PORT_C)
        self._dac_addr = tuple(b + DAC_0 + 2 * axis for axis in range(N_AXES))
        self._counts = [0] * N_AXES

    # --- Backend protocol -----------------------------------------------------------------
    def read(self):
        """Latch and read the six counters (pairwise: 15 port accesses), then ports A, B and
        the word C|D (3 accesses)."""
        p = self.port
        outw, inw, inb = p.outw, p.inw, p.inb
        prev, ext, counts = self._prev, self._ext, self._counts
        for c, d, i, j in self._pair_io:
            outw(LATCH_PAIR, c)
            outw(RESET_ADDR_PAIR, c)
            w0, w1, w2 = inw(d), inw(d), inw(d)
            raw = (w0 & 0xFF) | ((w1 & 0xFF) << 8) | ((w2 & 0xFF) << 16)
            counts[i] = ext[i] = ext[i] + ((raw - prev[i] + 0x800000) & 0xFFFFFF) - 0x800000
            prev[i] = raw
            raw = (w0 >> 8) | (w1 & 0xFF00) | ((w2 & 0xFF00) << 8)
            counts[j] = ext[j] = ext[j] + ((raw - prev[j] + 0x800000) & 0xFFFFFF) - 0x800000
            prev[j] = raw
        a, b_, cd = self._in_ports
        return list(counts), inb(a) | (inb(b_) << 8) | (inw(cd) << 16)   # C | D << 8

    def write_dacs(self, codes) -> None:
        outw = self.port.outw
        for addr, c in zip(self._dac_addr, codes):
            r = DAC_ZERO - int(c)
            outw(0 if r < 0 else (0x1FFF if r > 0x1FFF else r), addr)

    def set_amplifiers(self, enabled) -> None:
        self.port.outb(iomap.amp_port_a(enabled), self.base + PORT_A)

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
