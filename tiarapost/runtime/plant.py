"""The simulated axis: amplifier + DC motor + 20 mm ball screw + carriage (thesis §4.3, §4.8).

Model of one axis, in slide coordinates (mm from home, positive away from the home switch,
taken as the direction gravity pulls the carriages, §4.8):

* DAC volts ``u`` → servo amplifier in velocity mode: commanded speed ``K_v·u`` (mm/s per V),
  closed by the amplifier's own PI velocity loop (bandwidth ``f_v``, damping 0.7) into motor
  force ``F_m`` (current × Kt × 2π/lead), clipped to ``±F_max`` (the current limit). Staying at
  the limit longer than ``fault_after_s`` raises the amplifier's fault output.
* Carriage + screw + rotor inertia reflected to the slide: ``m`` (kg).
* Coulomb friction ``F_c`` (N) with stiction at rest; viscous friction inside the velocity loop.
* Gravity share of the platform load ``F_g`` (N); axes 2 and 3 carry most (§4.8).
* Brake: spring-set; engages ``brake_delay_s`` after the hold command and then holds with a
  clearance (lost motion) of ``brake_clearance_mm`` (§4.8: ≈1 mm with the pneumatic
  compensator, ≈10 mm without).
* Limit switches a few mm beyond both ends of the stroke; an encoder index pulse every
  revolution (home = the first index after leaving the home switch, §4.7.1).

With a stiff velocity loop the position loop of eq (4.1) sees an integrator ``K_v·cpm``: the
10–90 % rise time is ≈ 2.2 / (Kp·K_v·cpm), and the overshoot is set by how far the integral
term (limited to ``Ki·eI`` volts) must unwind: ≈ Ki·eI / Kp counts. :func:`identify` solves for
``K_v`` and the integration limit per axis from the Table 4.1 rise times and overshoots;
``IDENTIFIED`` holds the result and ``tests/runtime/test_plant.py`` checks the match.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.81
#: The thesis does not give the square-wave amplitude used for Table 4.1; we use 2048 counts (5 mm).
STEP_COUNTS = 2048
#: Table 4.1 oracle: (rise time s, overshoot counts) per axis.
TABLE_4_1 = ((0.162, 8), (0.125, 9), (0.167, 6), (0.16, 5), (0.153, 6), (0.15, 3))
#: Rise time is measured 10 % → 90 % of the step.
RISE_FROM, RISE_TO = 0.1, 0.9


@dataclass(frozen=True)
class AxisParams:
    """Physical parameters of one simulated axis (units in the names)."""

    Kv_mm_s_per_V: float         # amplifier velocity command per DAC volt
    velocity_bw_hz: float = 50.0  # amplifier velocity-loop bandwidth
    mass_kg: float = 35.0        # carriage + leg share + J_rotor+screw·(2π/lead)²
    coulomb_N: float = 20.0
    gravity_N: float = 0.0
    force_max_N: float = 4000.0  # current limit × Kt × 2π/lead
    fault_after_s: float = 0.2
    brake_delay_s: float = 0.010
    brake_clearance_mm: float = 1.0
    min_switch_mm: float = -3.0  # home (−) limit switch active at x < this
    max_switch_over_mm: float = 3.0  # (+) limit switch active at x > stroke + this
    index_pitch_mm: float = 20.0  # one encoder index per screw revolution


#: Platform + spindle weight left after the pneumatic compensator (§4.8), shared by the axes;
#: axes 2 and 3 carry most of it.
PLATFORM_MASS_KG = 60.0
GRAVITY_SHARE = (0.08, 0.08, 0.32, 0.32, 0.10, 0.10)

#: identify() result: (K_v mm/s per V, integration limit V) per axis.
IDENTIFIED = (
    (20.3387, 0.01463), (12.6679, 0.03819), (15.7839, 0.01800),
    (16.5543, 0.01302), (26.7313, 0.01536), (58.4922, 0.00540),
)


def default_axes() -> tuple[AxisParams, ...]:
    """The six identified axes."""
    return tuple(AxisParams(Kv_mm_s_per_V=kv, gravity_N=GRAVITY_SHARE[i] * PLATFORM_MASS_KG * G_M_S2)
                 for i, (kv, _) in enumerate(IDENTIFIED))


def integration_limits_V() -> tuple[float, ...]:
    return tuple(lim for _, lim in IDENTIFIED)


class AxisState:
    """Mutable state of one simulated axis."""

    __slots__ = ("x", "v", "vi", "brake_cmd_t", "brake_anchor", "at_limit_s", "fault", "jammed")

    def __init__(self, x_mm: float = 0.0):
        self.x = x_mm
        self.v = 0.0
        self.vi = 0.0            # amplifier velocity-loop integral (N)
        self.brake_cmd_t = 0.0   # how long the hold command has been applied (s)
        self.brake_anchor = x_mm
        self.at_limit_s = 0.0
        self.fault = False
        self.jammed = False


def step_axis(p: AxisParams, s: AxisState, u_V: float, enabled: bool, brake_hold: bool,
              dt: float) -> None:
    """Advance one axis by ``dt`` s with amplifier input ``u_V`` (semi-implicit Euler)."""
    w = 2.0 * math.pi * p.velocity_bw_hz
    kf = 1.4 * w * p.mass_kg * 1e-3       # N per mm/s
    ki = w * w * p.mass_kg * 1e-3         # N per mm
    v = s.v
    if enabled and not s.fault:
        ev = p.Kv_mm_s_per_V * u_V - v
        fm = kf * ev + s.vi
        if fm > p.force_max_N or fm < -p.force_max_N:
            fm = p.force_max_N if fm > 0.0 else -p.force_max_N
            s.at_limit_s += dt
            if s.at_limit_s > p.fault_after_s:
                s.fault = True
        else:
            s.vi += ki * ev * dt          # no integration while clipped (anti-windup)
            s.at_limit_s = 0.0
    else:
        fm = 0.0
        s.vi = 0.0
        s.at_limit_s = 0.0
    if s.jammed:
        s.v = 0.0
        return
    drive = fm + p.gravity_N
    if v == 0.0:
        if -p.coulomb_N <= drive <= p.coulomb_N:
            _brake(p, s, s.x, brake_hold, dt)
            return  # stiction holds
        fc = p.coulomb_N if drive > 0.0 else -p.coulomb_N
    else:
        fc = p.coulomb_N if v > 0.0 else -p.coulomb_N
    v_new = v + dt * (drive - fc) / p.mass_kg * 1e3
    if v != 0.0 and (v > 0.0) != (v_new > 0.0):
        v_new = 0.0  # friction brought it to rest; stiction decides the next step
    s.v = v_new
    _brake(p, s, s.x + dt * v_new, brake_hold, dt)


def _brake(p: AxisParams, s: AxisState, x_new: float, hold: bool, dt: float) -> None:
    """Apply the spring brake (engages after a delay, then holds within its clearance)."""
    if hold:
        s.brake_cmd_t += dt
        if s.brake_cmd_t >= p.brake_delay_s:
            if s.brake_cmd_t - dt < p.brake_delay_s:
                s.brake_anchor = s.x
            lo = s.brake_anchor - p.brake_clearance_mm
            hi = s.brake_anchor + p.brake_clearance_mm
            if x_new > hi or x_new < lo:
                x_new = hi if x_new > hi else lo
                s.v = 0.0
                s.vi = 0.0
    else:
        s.brake_cmd_t = 0.0
    s.x = x_new


def dac_volts(u_V: float, bits: int = 13, span_V: float = 10.0) -> float:
    """Quantise a command to the ``bits``-bit ±``span_V`` DAC (returns the output volts)."""
    lsb = 2.0 * span_V / (1 << bits)
    half = 1 << (bits - 1)
    code = int(round(u_V / lsb))
    code = -half if code < -half else (half - 1 if code > half - 1 else code)
    return code * lsb


def step_response(p: AxisParams, Kp: float, Kd: float, Ki: float, eI: float, *,
                  period_s: float = 3e-4, counts_per_mm: float = 409.6,
                  step_counts: int = STEP_COUNTS, settle_s: float = 0.3, run_s: float = 0.5):
    """Closed-loop step response of one axis under eq (4.1), DAC and encoder quantised.

    The axis first holds its position for ``settle_s`` (as in the preceding half of the tuning
    square wave, so the integral carries the gravity load), then the setpoint steps by
    ``step_counts``. Returns ``(rise_s, overshoot_counts, final_error_counts, trace)``,
    ``trace`` the measured counts after the step (list).
    """
    s = AxisState(100.0)
    x0c = int(s.x * counts_per_mm)
    ie = 0.0
    ep = 0.0
    trace = []
    n_settle = int(round(settle_s / period_s))
    for k in range(n_settle + int(round(run_s / period_s))):
        sp = x0c + (step_counts if k >= n_settle else 0)
        act = int(s.x * counts_per_mm // 1)
        e = sp - act
        ie = max(-eI, min(eI, ie + e))
        u = Kp * e + Ki * ie + Kd * (e - ep)
        ep = e
        step_axis(p, s, dac_volts(u), True, False, period_s)
        if k >= n_settle:
            trace.append(act - x0c)
    lo, hi = RISE_FROM * step_counts, RISE_TO * step_counts
    t_lo = next((i for i, c in enumerate(trace) if c >= lo), len(trace))
    t_hi = next((i for i, c in enumerate(trace) if c >= hi), len(trace))
    rise = (t_hi - t_lo) * period_s
    over = max(trace) - step_counts
    return rise, over, trace[-1] - step_counts, trace


def identify(servo, iterations: int = 8, run_s: float = 1.0):
    """Solve per axis for (K_v, integration limit V) so the step response of eq (4.1) with
    the ``servo`` gains has the Table 4.1 rise time and overshoot.

    Fixed-point iteration on the two near-independent relations of the model docstring
    (rise ∝ 1/K_v, overshoot ∝ limit). Returns ``[(Kv, limit_V, rise_s, overshoot, ess)]``.
    """
    out = []
    for i in range(6):
        rise_t, over_t = TABLE_4_1[i]
        kp, kd, ki = float(servo.Kp[i]), float(servo.Kd[i]), float(servo.Ki[i])
        kv = 2.2 / (rise_t * kp * servo.counts_per_mm)
        lim = over_t * kp
        best = None
        for _ in range(iterations):
            p = AxisParams(Kv_mm_s_per_V=kv, gravity_N=GRAVITY_SHARE[i] * PLATFORM_MASS_KG * G_M_S2)
            r, o, e, _ = step_response(p, kp, kd, ki, lim / ki, run_s=run_s)
            score = abs(r - rise_t) / rise_t + abs(o - over_t) / over_t
            if best is None or score < best[0]:
                best = (score, kv, lim, r, o, e)
            kv *= r / rise_t
            lim *= over_t / max(o, 0.5)
        out.append(best[1:])
    return out
