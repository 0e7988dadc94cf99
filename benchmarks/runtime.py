"""Runtime benchmarks: loop-body cost per cycle and virtual-time simulation speed.

    python benchmarks/runtime.py [--cycles N]

Prints, for the 0.3 ms servo period:

* loop-body cost, p50/p99 µs: ``ServoCore.cycle`` from just before ``backend.read()`` to just
  after ``backend.write_dacs()`` — read counters + inputs, the safety chain (E-stop, amplifier
  faults, debounced limits, soft limits, following error), eq (4.1), DAC quantisation, write.
  Not in it: logging (decimated, after the write), the deadline accounting and wait, and the
  simulated world's time step (``backend.advance``). Backends: a null backend (the body
  alone), the simulator (its read/write hand over values the world synthesised in advance(),
  as reading latched card registers does), and the STG-II driver over the card emulator
  (pure-Python port I/O: an upper bound; real ISA I/O is ~1 µs per access);
* the STG-II driver over a null port (every access a no-op, counted): the driver's own Python
  work, the port accesses per cycle, and from them the estimate of the real port I/O
  (``ISA_ACCESS_US`` per access on the bus; through ``/dev/port`` one system call each, its
  cost measured here as a 2-byte ``pread`` of ``/dev/zero``);
* the simulator's physics per cycle (``advance``: six plants + sensor synthesis), separately;
* the PID update alone: plain Python floats vs small numpy arrays (the baseline), ratio;
* virtual-time simulation speed as × real time (the whole run: plant + loop).

Target: p99 ≤ 30 µs (a tenth of the period).
"""
from __future__ import annotations

import argparse
import gc
import os
import time

import numpy as np

from tiarapost.machine import load_machine_config
from tiarapost.runtime.backends.card_emulator import CardEmulator
from tiarapost.runtime.backends.sim import SimBackend
from tiarapost.runtime.backends.stg import StgBackend
from tiarapost.runtime.config import RuntimeConfig
from tiarapost.runtime.loopcost import LoopCosts
from tiarapost.runtime.pid import PID
from tiarapost.runtime.servo import ServoCore
from tiarapost.runtime import iomap

TARGET_P99_US = 30.0
#: one ISA bus cycle of an 8/16-bit I/O access, the usual figure (the card has no faster path)
ISA_ACCESS_US = 1.0


class NullPort:
    """Port I/O that does nothing: reads 0 (counters) but the input ports (healthy wiring);
    counts the accesses (bus cycles of 8 or 16 bits), the bytes moved (``/dev/port`` moves one
    byte per bus cycle), the calls on the port object and the system calls ``DevPort`` makes
    for them (``insw``: one per word; ``outw_block``: one for the block)."""

    def __init__(self, base=0x300):
        self.base = base
        self.accesses = self.bytes = self.calls = self.syscalls = 0
        self.word = iomap.encode()
        self._in = {base + 0x400 + 2 * k: (self.word >> (8 * k)) & 0xFF for k in range(3)}
        self._in[base + 0x405] = self.word >> 24
        self._cd = (self.word >> 16) & 0xFFFF

    def _count(self, accesses, nbytes, syscalls=1):
        self.accesses += accesses
        self.bytes += nbytes
        self.calls += 1
        self.syscalls += syscalls

    def inb(self, addr):
        self._count(1, 1)
        return self._in.get(addr, 0)

    def inw(self, addr):
        self._count(1, 2)
        return self._cd if addr - self.base == 0x404 else 0   # C | D << 8

    def insw(self, addr, n):
        self._count(n, 2 * n, n)
        return (0,) * n

    def outb(self, value, addr):
        self._count(1, 1)

    def outw(self, value, addr):
        self._count(1, 2)

    def outw_block(self, addr, words):
        self._count(len(words), 2 * len(words))


def syscall_us(n=20000):
    """p50 of a 2-byte pread on /dev/zero: the system call under each /dev/port access."""
    import os

    fd = os.open("/dev/zero", os.O_RDONLY)
    ts = []
    try:
        for _ in range(n):
            t = time.perf_counter_ns()
            os.pread(fd, 2, 0x300)
            ts.append(time.perf_counter_ns() - t)
    finally:
        os.close(fd)
    return float(np.percentile(ts, 50)) * 1e-3


class NullBackend:
    name = "null"

    def __init__(self):
        self.counts = [40960] * 6
        self.word = iomap.encode()

    def open(self): pass
    def read(self): return self.counts, self.word
    def write_dacs(self, codes): pass
    def set_amplifiers(self, e): pass
    def set_brakes(self, h): pass
    def index_seen(self, a): return False
    def advance(self, dt): pass
    def close(self): pass


class SimSensingInRead(SimBackend):
    """Baseline: the simulator as it was, synthesising counts and inputs inside read()."""

    def read(self):
        self._sense()
        return self._counts, self._word


def body_cost(backend, servo, n):
    """Loop-body p50/p99 (µs) and the backend's advance() p50/p99 (µs) over n cycles."""
    core = ServoCore(backend, servo, RuntimeConfig(following_error_limit_mm=1e6))
    counts, _ = backend.read()
    sp = [float(c) for c in counts]
    adv_ns = []
    advance = backend.advance

    def timed_advance(dt):
        t = time.perf_counter_ns()
        advance(dt)
        adv_ns.append(time.perf_counter_ns() - t)
    backend.advance = timed_advance
    collections = sum(g["collections"] for g in gc.get_stats())
    for k in range(n):
        if k == n // 10:                  # the first tenth warms up: not counted
            core.costs = LoopCosts()
        if core.cycle(sp):
            raise SystemExit(f"stopped: {core.stopped_by}")
    body_cost.gc_runs = sum(g["collections"] for g in gc.get_stats()) - collections
    c50, c99 = core.costs.percentiles_us((50, 99))
    a = np.asarray(adv_ns[n // 10:], float) * 1e-3
    return (c50, c99, float(np.percentile(a, 50)), float(np.percentile(a, 99)))


def pid_compare(servo, n):
    kp, kd, ki = (list(map(float, g)) for g in (servo.Kp, servo.Kd, servo.Ki))
    pid = PID(kp, kd, ki, [1e4] * 6, [0.0] * 6, [0.0] * 6)
    sp, act, z, out = [100.0] * 6, [90.0] * 6, [0.0] * 6, [0.0] * 6
    t = time.perf_counter()
    for _ in range(n):
        pid.update(sp, act, z, z, out)
    py = (time.perf_counter() - t) / n * 1e6
    Kp, Kd, Ki = np.asarray(kp), np.asarray(kd), np.asarray(ki)
    ie, ep = np.zeros(6), np.zeros(6)
    spa, acta = np.asarray(sp), np.asarray(act)
    t = time.perf_counter()
    for _ in range(n):
        e = spa - acta
        ie = np.clip(ie + e, -1e4, 1e4)
        u = Kp * e + Ki * ie + Kd * (e - ep)
        ep = e
        u.tolist()
    npy = (time.perf_counter() - t) / n * 1e6
    return py, npy


def sim_speed(servo, seconds):
    from tiarapost.runtime import run_stream
    from tiarapost.samples import SampleChunk

    T = servo.sample_period_s
    n = int(seconds / T)
    t = np.arange(n) * T
    pos = 100 + 5 * (1 - np.cos(2 * np.pi * t / seconds))[:, None] * np.ones(6)
    vel = np.gradient(pos, T, axis=0)
    z, zi = np.zeros((n, 6)), np.zeros(n, np.int32)
    chunks = [SampleChunk(k, pos[k:k + 1000], vel[k:k + 1000], z[k:k + 1000], z[k:k + 1000],
                          zi[k:k + 1000], zi[k:k + 1000], z[k:k + 1000, :3], z[k:k + 1000, :3])
              for k in range(0, n, 1000)]
    b = SimBackend(servo=servo, initial_mm=[100.0] * 6)
    t0 = time.perf_counter()
    r = run_stream(chunks, b, servo)
    wall = time.perf_counter() - t0
    virtual = (r.cycles + 2 * RuntimeConfig().brake_release_delay_s / T + 167) * T
    return virtual / wall, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=30000)
    ap.add_argument("--sim-seconds", type=float, default=5.0)
    a = ap.parse_args()
    servo = load_machine_config().servo
    print(f"servo period {servo.sample_period_s * 1e6:.0f} µs; target p99 ≤ {TARGET_P99_US} µs; "
          "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    for name, b in (("null backend (loop body alone)", NullBackend()),
                    ("sim backend", SimBackend(servo=servo, initial_mm=[100.0] * 6)),
                    ("sim, sensing in read() (baseline)",
                     SimSensingInRead(servo=servo, initial_mm=[100.0] * 6)),
                    ("stg driver over card emulator", None)):
        if b is None:
            card = CardEmulator(0x300)
            card.set_input_word(iomap.encode())   # healthy wiring: no limits, no faults
            b = StgBackend(port=card)
            b.open()
        p50, p99, a50, a99 = body_cost(b, servo, a.cycles)
        ok = "OK" if p99 <= TARGET_P99_US else "over target"
        print(f"loop body, {name:36s} p50 {p50:6.1f} µs  p99 {p99:6.1f} µs  ({ok}; "
              f"{body_cost.gc_runs} gc runs)")
        if name == "sim backend":
            print(f"  (not in the body) sim physics, advance() per cycle: p50 {a50:6.1f} µs  "
                  f"p99 {a99:6.1f} µs")
    port = NullPort()
    drv = StgBackend(port=port, base=port.base)
    drv._cycle_io()
    p50, p99, _, _ = body_cost(drv, servo, a.cycles)
    before = port.accesses, port.bytes, port.calls, port.syscalls
    drv.read()
    drv.write_dacs([0] * 6)
    n_io, n_bytes, n_calls, n_sys = (x - y for x, y in zip(
        (port.accesses, port.bytes, port.calls, port.syscalls), before))
    sc = syscall_us()
    print(f"loop body, {'stg driver over a null port':36s} p50 {p50:6.1f} µs  p99 {p99:6.1f} µs  "
          f"(the driver's own Python work)")
    dev_port_us = n_bytes * ISA_ACCESS_US + n_sys * sc
    print(f"  port I/O per cycle: {n_io} accesses, {n_bytes} bytes, {n_calls} port-method calls "
          f"(the plan run access by access, as DevPort runs it). On the card: in/out "
          f"instructions (ioperm) {n_io} × {ISA_ACCESS_US:.0f} µs = "
          f"{n_io * ISA_ACCESS_US:.0f} µs; through /dev/port (a bus cycle per byte + "
          f"{n_sys} system calls, {sc:.2f} µs each) {dev_port_us:.0f} µs → loop body p50 ≈ "
          f"{p50 + n_io * ISA_ACCESS_US:.0f} µs / {p50 + dev_port_us:.0f} µs")
    py, npy = pid_compare(servo, a.cycles)
    print(f"PID update, 6 axes: plain Python {py:.2f} µs, numpy (baseline) {npy:.2f} µs "
          f"→ plain Python is {npy / py:.1f}× faster")
    speed, r = sim_speed(servo, a.sim_seconds)
    print(f"virtual-time simulation: {speed:.1f}× real time ({a.sim_seconds} s program, "
          f"completed={r.completed}, max FE {max(r.max_following_error_counts):.0f} counts)")


if __name__ == "__main__":
    main()
