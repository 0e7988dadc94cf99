"""STG-II driver against the card emulator: init sequence, §4.6 hazards, Appendix B IO map."""
import pytest

from tiarapost.errors import RuntimeFault
from tiarapost.runtime import iomap
from tiarapost.runtime.backends import stg
from tiarapost.runtime.backends.card_emulator import GARBAGE, CardEmulator
from tiarapost.runtime.backends.stg import StgBackend

BASE = 0x300


def opened():
    card = CardEmulator(BASE)
    drv = StgBackend(port=card)
    drv.open()
    return card, drv


def test_board_detection_scans_and_finds_base():
    card = CardEmulator(0x280)
    assert StgBackend(port=card).find_base() == 0x280


def test_no_card_is_a_clean_error():
    class Empty:
        def inb(self, addr):
            return 0xFF

    with pytest.raises(RuntimeFault, match="no STG-II card"):
        StgBackend(port=Empty()).open()


def test_dev_port_absent_is_a_clean_error(tmp_path):
    drv = StgBackend(port=stg.DevPort(str(tmp_path / "no-port")))
    with pytest.raises(RuntimeFault, match="cannot open"):
        drv.open()


def test_init_never_releases_brakes_on_any_write():
    card, _ = opened()
    assert card.writes, "the init sequence wrote nothing"
    for i, (addr, value, hold) in enumerate(card.writes):
        assert hold, f"write {i} ({hex(addr)} <- {hex(value)}) released the brakes"
    assert card.brakes_hold()


def test_naive_init_drops_the_brakes_the_emulator_models_4_6_2():
    """The original sequence (D all output for CNTRL0, then D re-set) releases D0."""
    card = CardEmulator(BASE)
    card.outb(0x80 | 0x02, BASE + stg.D_DIR)        # port D all output, latch 0
    assert not card.brakes_hold()
    card.outb(stg.CNTRL0_IRQ5, BASE + stg.CNTRL0)
    card.outb(stg.D_HI_IN_LO_OUT, BASE + stg.D_DIR)
    assert card.cntrl0 == 0                           # cleared, never restored


def test_init_restores_cntrl0_cleared_by_d_dir():
    card, _ = opened()
    assert card.cntrl0 == stg.CNTRL0_IRQ5
    assert card.is_input["D"] == 0xF0                 # upper input, lower output
    assert card.is_input["A"] == 0 and card.is_input["B"] == 0xFF and card.is_input["C"] == 0xFF


def test_init_leaves_amplifiers_off_and_dacs_at_zero_volts():
    card, _ = opened()
    assert card.amp_enabled() == [False] * 6
    assert all(card.dac_volts(ch) == 0.0 for ch in range(8))


def test_counters_are_wrong_until_initialised_4_6_1():
    card = CardEmulator(BASE)
    card.position = [1000] * 8
    drv = StgBackend(port=card, base=BASE)           # reading without open(): garbage
    counts, _ = drv.read()
    assert counts[0] != 1000 and counts[0] % 0x1000000 == (GARBAGE + 250) % 0x1000000
    drv.open()
    card.position = [1000 + 37 * i for i in range(8)]
    counts, _ = drv.read()
    assert counts == [37 * i for i in range(6)]


def test_counter_24bit_wrap_is_unwrapped():
    card, drv = opened()
    # between two reads an axis moves far less than 2**23 counts (≈ 20 m)
    for target in range(0, 3 * 0x1000000, 0x300000):
        card.position = [target] * 8
        assert drv.read()[0][0] == target
    for target in range(3 * 0x1000000, -0x1800000, -0x300000):
        card.position = [target] * 8
        assert drv.read()[0][0] == target


def test_dac_write_codes_to_volts():
    card, drv = opened()
    lsb = 20.0 / 8192
    drv.write_dacs([0, 1, -1, 4095, -4095, 100])
    assert [card.dac_volts(i) for i in range(6)] == pytest.approx(
        [0, lsb, -lsb, 4095 * lsb, -4095 * lsb, 100 * lsb])


def test_dac_codes_out_of_range_or_not_integers_are_clamped_and_converted():
    card, drv = opened()
    drv.write_dacs([5000, -5000, 1.6, -3.9, 4096, -4096])
    assert card.dac[:6] == [0, 0x1FFF, 0x1000 - 1, 0x1000 + 3, 0, 0x1FFF]


def test_open_inputs_read_high_which_reads_as_faults_not_limits():
    card, drv = opened()
    _, word = drv.read()
    mx, mn, ft = iomap.decode(word)
    assert not any(mx) and not any(mn)      # limit lines open → high → not active
    assert all(ft)                           # fault lines open → high → FAULT (fail-safe)


@pytest.mark.parametrize("key", sorted(iomap.INPUT_MASKS))
def test_table_b1_every_input_mask(key):
    card, drv = opened()
    healthy = iomap.encode()
    kind, axis = key.rsplit("_", 1)[0], int(key[-1])
    word = healthy & ~iomap.INPUT_MASKS[key] if kind != "FAULT" else \
        healthy | iomap.INPUT_MASKS[key]
    card.set_input_word(word)
    _, got = drv.read()
    mx, mn, ft = iomap.decode(got)
    expect = {"MAX_LIM": mx, "MIN_LIM": mn, "FAULT": ft}
    for name, flags in expect.items():
        assert flags == [name == kind and i == axis for i in range(6)], (key, name)


@pytest.mark.parametrize("bit,key", sorted(iomap.INPUT_BITS.items()))
def test_table_b3_every_input_bit(bit, key):
    assert iomap.bit_mask(bit) == iomap.INPUT_MASKS[key]
    card, drv = opened()
    port, n = bit[0], int(bit[1])
    word = iomap.encode() ^ iomap.bit_mask(bit)
    card.set_input_word(word)
    assert (card.pin(port) >> n) & 1 == (word >> (iomap.PORT_SHIFT[port] + n)) & 1
    _, got = drv.read()
    assert got & iomap.bit_mask(bit) == word & iomap.bit_mask(bit)


def test_table_b3_skips_the_faulty_bits():
    used = set(iomap.INPUT_BITS)
    assert not used & {"A0", "A1", "B1", "C1"}


@pytest.mark.parametrize("axis", range(6))
def test_table_b2_amplifier_enable_bits(axis):
    card, drv = opened()
    en = [i == axis for i in range(6)]
    drv.set_amplifiers(en)
    assert card.amp_enabled() == en
    assert card.pin("A") == 1 << (axis + 2)          # A2..A7; A0, A1 unused


def test_table_b2_brake_bit_d0():
    card, drv = opened()
    drv.set_brakes(False)
    assert not card.brakes_hold() and card.pin("D") & 0x0F == 0
    drv.set_brakes(True)
    assert card.brakes_hold() and card.pin("D") & 0x0F == 1


def test_close_returns_to_safe_state():
    card, drv = opened()
    drv.set_amplifiers([True] * 6)
    drv.set_brakes(False)
    drv.write_dacs([500] * 6)
    drv.close()
    assert card.brakes_hold() and card.amp_enabled() == [False] * 6
    assert all(card.dac_volts(i) == 0.0 for i in range(6))


def test_servo_core_over_the_driver_arms_holds_and_inhibits(servo):
    """The whole cycle through the register-level driver: arm → brakes released after hold →
    a limit input → inhibit (brakes on, DACs 0 V, amplifiers off) on the card's pins."""
    from tiarapost.runtime.servo import ServoCore

    card, drv = opened()
    card.set_input_word(iomap.encode())                # healthy wiring
    core = ServoCore(drv, servo)
    assert core.arm() is None
    assert not card.brakes_hold() and card.amp_enabled() == [True] * 6
    card.position[2] = 50                              # the axis is pushed 50 counts
    core.cycle([0.0] * 6)
    assert card.dac_volts(2) < 0                       # the PID pushes back
    card.set_input_word(iomap.encode(max_active=[False, False, False, False, True, False]))
    stops = [core.cycle([0.0] * 6) for _ in range(3)]
    assert stops[-1] == "limit" and stops[:2] == [None, None]     # 3-cycle debounce
    assert card.brakes_hold() and card.amp_enabled() == [False] * 6
    assert all(card.dac_volts(i) == 0.0 for i in range(6))


class ByAccess:
    """The emulator seen through the four basic port methods only (no block operations, no
    register plan): what the driver falls back to, access by access."""

    def __init__(self, card):
        self.card = card
        self.inb, self.outb, self.inw, self.outw = card.inb, card.outb, card.inw, card.outw


def test_fast_paths_match_access_by_access(servo):
    """The emulator's one-pass read plan and DAC block have exactly the effects of the same
    accesses one by one: values read, write record, latches, byte pointers, DACs."""
    from tiarapost.runtime.servo import ServoCore

    cards = [CardEmulator(BASE), CardEmulator(BASE)]
    drvs = [StgBackend(port=cards[0]), StgBackend(port=ByAccess(cards[1]))]
    for d in drvs:
        d.open()
    for k in range(40):
        for c in cards:
            c.position = [1000 * k - 37 * ch * k ** 2 for ch in range(8)]
            c.set_input_word(iomap.encode(max_active=[k % 7 == ch for ch in range(6)]))
        got = [d.read() for d in drvs]
        assert got[0] == got[1]
        for d in drvs:
            d.write_dacs([k * 50 - 1000 + ch for ch in range(6)])
        assert cards[0]._latched == cards[1]._latched and cards[0]._ptr == cards[1]._ptr
        assert cards[0].dac == cards[1].dac
    assert cards[0].writes == cards[1].writes
    assert cards[0]._fused_plan is drvs[0]._read_plan      # the one-pass path ran
    # and the whole servo cycle through both
    cores = [ServoCore(d, servo, homed=False) for d in drvs]
    for c in cards:
        c.set_input_word(iomap.encode())
    assert [core.arm() for core in cores] == [None, None]
    assert cards[0].writes == cards[1].writes


def test_latch_command_also_rewinds_the_byte_pointer():
    """LS7166 master control 0x03 = latch (bit 1) + reset the byte pointer (bit 0): one command
    per read, as hal_stg.c's stg_counter_read does; a half-read counter reads right after it."""
    card, _ = opened()
    card.position[0] = 0x123456
    card.outb(stg.CMD_LATCH, BASE + stg.CNT_C[0])
    assert card.inb(BASE + stg.CNT_D[0]) == 0x56          # the pointer is now at byte 1
    card.position[0] = 0x654321
    card.outb(stg.CMD_LATCH, BASE + stg.CNT_C[0])
    got = [card.inb(BASE + stg.CNT_D[0]) for _ in range(3)]
    assert got == [0x21, 0x43, 0x65]


class Counting:
    def __init__(self, card):
        self.card, self.log = card, []

    def __getattr__(self, name):
        fn = getattr(self.card, name)
        if name not in ("inb", "outb", "inw", "outw"):
            raise AttributeError(name)

        def call(*a):
            self.log.append((name, *a))
            return fn(*a)
        return call


def test_cycle_register_plan():
    """Per cycle 20 accesses: per counter pair the latch word 0x0303 (no separate
    reset-pointer command) and three data words; port B; the word C|D; six DAC words. Port A
    (outputs only) is not read: the word's low byte is the amplifier latch."""
    card = CardEmulator(BASE)
    port = Counting(card)
    drv = StgBackend(port=port)
    drv.open()
    drv.set_amplifiers([True, False, True, False, False, True])
    port.log.clear()
    _, word = drv.read()
    drv.write_dacs([0] * 6)
    expect = []
    for i in (0, 2, 4):
        expect += [("outw", stg.LATCH_PAIR, BASE + stg.CNT_C[i])] + \
            [("inw", BASE + stg.CNT_D[i])] * 3
    expect += [("inb", BASE + stg.PORT_B), ("inw", BASE + stg.PORT_C)]
    expect += [("outw", stg.DAC_ZERO, BASE + stg.DAC_0 + 2 * ch) for ch in range(6)]
    assert port.log == expect
    assert word & 0xFF == card.pin("A") == iomap.amp_port_a([True, False, True, False, False,
                                                            True])


def test_dev_port_block_operations_are_its_word_operations(tmp_path):
    """DevPort's block write is the bytes its word writes make (one pwrite instead of six);
    its repeated read and register plan are its single accesses."""
    a, b = tmp_path / "a", tmp_path / "b"
    for f in (a, b):
        f.write_bytes(bytes(range(256)) * 8)
    pa, pb = stg.DevPort(str(a)), stg.DevPort(str(b))
    words = [0x1000, 0x0FFF, 0x1001, 0x1FFF, 0, 0x0ABC]
    pa.outw_block(0x10, words)
    for k, w in enumerate(words):
        pb.outw(w, 0x10 + 2 * k)
    assert a.read_bytes() == b.read_bytes()
    assert pa.insw(0x40, 3) == (pa.inw(0x40),) * 3
    plan = ((stg.OUTW, 0x20, 0x0303), (stg.INSW, 0x40, 2), (stg.INB, 0x41, 0),
            (stg.INW, 0x42, 0))
    assert pa.transfer(plan) == [pa.inw(0x40)] * 2 + [pa.inb(0x41), pa.inw(0x42)]
    assert pa.inw(0x20) == 0x0303
    pa.close()
    pb.close()


def test_an_emulator_without_record_behaves_the_same_and_keeps_nothing():
    """``record=False`` (the CLI's ``--stg-port emulate``) changes nothing but the record:
    same reads, latches and DACs, and ``writes`` stays empty however long it runs."""
    cards = [CardEmulator(BASE), CardEmulator(BASE, record=False)]
    drvs = [StgBackend(port=c) for c in cards]
    for d in drvs:
        d.open()
    for k in range(40):
        for c in cards:
            c.position = [1000 * k - 37 * ch * k ** 2 for ch in range(8)]
        assert drvs[0].read() == drvs[1].read()
        for d in drvs:
            d.write_dacs([k * 50 - 1000 + ch for ch in range(6)])
        assert cards[0].dac == cards[1].dac and cards[0]._latched == cards[1]._latched
    assert cards[0].writes and cards[1].writes == []
