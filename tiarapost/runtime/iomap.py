"""The reworked digital IO map of thesis Appendix B (skips the faulty bits A0 A1 B1 C1, §4.6.3).

The 32 input bits are read as one word ``A | B<<8 | C<<16 | D<<24`` (ports of the STG-II);
Table B.1 gives the mask of each signal in that word, Table B.3 the same bits by port.
Limit switches pull their line LOW when active (§4.4.2); lines are pulled up to +5 V, so an
open line reads high (§4.6.2). Amplifier fault lines are taken as active HIGH (the B30A40 fault
output is high on fault), so a broken fault wire reads as a fault — fail-safe. Outputs
(Table B.2): A2..A7 enable amplifiers 0..5 (high = enabled); D0 drives the brake controller of
all six brakes: HIGH (or floating, pulled up) = brakes HOLD, LOW = brakes released. This is the
polarity of §4.6.2 (D0 low released the brakes and dropped the platform); §4.3 words it the
other way round — see docs/runtime.md.
"""
from __future__ import annotations

#: Table B.1: input keyword -> mask in the 32-bit input word.
INPUT_MASKS = {
    "MAX_LIM_0": 0x00010000, "MIN_LIM_0": 0x80000000, "FAULT_0": 0x00040000,
    "MAX_LIM_1": 0x00080000, "MIN_LIM_1": 0x00100000, "FAULT_1": 0x00200000,
    "MAX_LIM_2": 0x00400000, "MIN_LIM_2": 0x00800000, "FAULT_2": 0x00000100,
    "MAX_LIM_3": 0x00008000, "MIN_LIM_3": 0x00000400, "FAULT_3": 0x00000800,
    "MAX_LIM_4": 0x00001000, "MIN_LIM_4": 0x00002000, "FAULT_4": 0x00004000,
    "MAX_LIM_5": 0x10000000, "MIN_LIM_5": 0x20000000, "FAULT_5": 0x40000000,
}
#: Table B.3: input bit name (port letter + bit) -> keyword.
INPUT_BITS = {
    "C0": "MAX_LIM_0", "C2": "FAULT_0", "C3": "MAX_LIM_1", "C4": "MIN_LIM_1", "C5": "FAULT_1",
    "C6": "MAX_LIM_2", "C7": "MIN_LIM_2", "B0": "FAULT_2", "B2": "MIN_LIM_3", "B3": "FAULT_3",
    "B4": "MAX_LIM_4", "B5": "MIN_LIM_4", "B6": "FAULT_4", "B7": "MAX_LIM_3",
    "D4": "MAX_LIM_5", "D5": "MIN_LIM_5", "D6": "FAULT_5", "D7": "MIN_LIM_0",
}
PORT_SHIFT = {"A": 0, "B": 8, "C": 16, "D": 24}
#: Table B.2: amplifier ``i`` enable = port A bit ``AMP_ENABLE_BITS[i]``; brakes = port D bit 0.
AMP_ENABLE_BITS = (2, 3, 4, 5, 6, 7)
BRAKE_BIT_D = 0

MAX_LIM = tuple(INPUT_MASKS[f"MAX_LIM_{i}"] for i in range(6))
MIN_LIM = tuple(INPUT_MASKS[f"MIN_LIM_{i}"] for i in range(6))
FAULT = tuple(INPUT_MASKS[f"FAULT_{i}"] for i in range(6))


def bit_mask(name: str) -> int:
    """Mask of Table B.3 bit ``name`` (e.g. ``"C3"``) in the input word."""
    return 1 << (PORT_SHIFT[name[0]] + int(name[1]))


def decode(word: int) -> tuple[list[bool], list[bool], list[bool]]:
    """Split an input word into (max_limit_active, min_limit_active, amp_fault) per axis."""
    mx = [not (word & m) for m in MAX_LIM]
    mn = [not (word & m) for m in MIN_LIM]
    ft = [bool(word & m) for m in FAULT]
    return mx, mn, ft


def encode(max_active=(False,) * 6, min_active=(False,) * 6, fault=(False,) * 6) -> int:
    """The input word the wiring produces for the given switch/fault states (pull-ups high)."""
    word = 0xFFFFFFFF
    for i in range(6):
        if max_active[i]:
            word &= ~MAX_LIM[i]
        if min_active[i]:
            word &= ~MIN_LIM[i]
        if not fault[i]:
            word &= ~FAULT[i]
    return word & 0xFFFFFFFF


def amp_port_a(enabled) -> int:
    """Port A output byte enabling the amplifiers flagged in ``enabled`` (6 bools)."""
    out = 0
    for i, on in enumerate(enabled):
        if on:
            out |= 1 << AMP_ENABLE_BITS[i]
    return out
