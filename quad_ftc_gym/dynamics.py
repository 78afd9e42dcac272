"""The physics, written once: mixer, equations of motion (1), fault model (4), RK4 and the env step.

Everything here is compiled with numba and works on plain float64 arrays, so the single env, the
vector env, the controllers' nominal model and the fast evaluation paths all call the same code.
Conventions (channel order (z, phi, theta, psi), units, signs) are in ``docs/conventions.md``.

State ``x`` (8,): ``[z, phi, theta, psi, zdot, phidot, thetadot, psidot]`` [m, rad, m/s, rad/s].
Virtual inputs ``u`` (4,): ``[u1, u2, u3, u4]`` = total thrust [N], roll, pitch, yaw torque [N m].
Signed squared rotor speeds ``w`` (4,): ``w_i = Omega_i |Omega_i|`` [rad^2/s^2]; thrust is
``bT w_i``, so the mixer (2) is linear in ``w`` and reversible rotors need no special case.

Equations of motion (paper eq. (1), with the gyroscopic signs corrected, see docs/conventions.md)::

    zddot     = u1 cos(phi) cos(theta) / m - g - kt zdot / m                 + d1
    phiddot   = (thetadot psidot (Iy - Iz) - Ir thetadot Omega_t - kr phidot + u2) / Ix + d2
    thetaddot = (phidot psidot (Iz - Ix)   + Ir phidot Omega_t   - kr thetadot + u3) / Iy + d3
    psiddot   = (phidot thetadot (Ix - Iy)                       - kr psidot + u4) / Iz + d4

with ``Omega_t = -Omega_1 + Omega_2 - Omega_3 + Omega_4`` and the faulty inputs of eq. (4),
``u_f = sigma * u + xi`` per virtual channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import prange

from quad_ftc_gym._borrow import borrowed
from quad_ftc_gym._cache import kernel, specialize
from quad_ftc_gym.sensors import S_ALT, S_ATT, S_CLIMB, S_DRIFT_A, S_DRIFT_B, S_GYRO, S_HOLD, S_WALK, _normal

__all__ = [
    "mixer",
    "inverse_mixer",
    "rotor_speeds",
    "accelerations",
    "control_affine",
    "rk4_step",
    "exogenous",
    "observe",
    "step_batch",
    "step_batch_parallel",
    "advance",
    "advance_parallel",
    "Episode",
    "SimState",
    "StepOut",
    "eval_signal",
    "OBS_DIM",
    "OBS_LAYOUT",
    "ObsField",
    "INFO_DIM",
    "INFO_TRUTH_DIM",
    "CFG_DIM",
    "EV_DIM",
    "REASONS",
]

# Indices into the packed parameter vector (QuadParams.pack).
P_M, P_L, P_IX, P_IY, P_IZ, P_KT, P_KR, P_G, P_BT, P_CD, P_IR = range(11)

# Indices into the per-env config vector (built by quad_ftc_gym.batch).
C_CENTER = 0  # 4 entries: action-map centre [N, N m]
C_HALF = 4  # 4 entries: action-map half range [N, N m]
C_WMIN = 8  # lower bound of w [rad^2/s^2]
C_WMAX = 9  # upper bound of w [rad^2/s^2]
C_LIMITED = 10  # 1.0: digital actuators (clip action and rotor speeds); 0.0: ideal
C_ATT_LIMIT = 11  # |phi|, |theta| above this terminates [rad]
C_Z_FLOOR = 12  # z below this terminates (ground) [m]
C_RATE_LIMIT = 13  # any |rate| above this terminates [rad/s or m/s]
C_W_TRACK = 14  # 4 entries: tracking weights per channel
C_W_RATE = 18  # rate weight
C_W_EFFORT = 19  # effort weight
C_DELAY = 20  # command delay: the action applied is the one commanded this many control periods earlier
C_ROTOR_TAU = 21  # rotor time constant [s]; 0: no rotor dynamics (the commanded speeds act at once)
C_ROTOR_SLEW = 22  # rotor acceleration limit [rad/s^2] (inf: none); used only with C_ROTOR_TAU > 0
C_SENSE = 23  # 1.0: the observation is measured (``sensors.SensorModel``); 0.0: it is the true state
C_SENSOR = 24  # 8 entries: the sensor model's per-sample numbers (``sensors.S_*``)
C_W_FAIL = 32  # failure weight: reward per control step left in the horizon when a failure ends the episode
CFG_DIM = 33

# Columns of a fault-event row.
EV_TARGET, EV_T_ON, EV_T_OFF, EV_S_OFF, EV_S_AMP, EV_S_OMEGA, EV_S_PHASE, EV_XI = range(8)
EV_DIM = 8


@dataclass(frozen=True)
class ObsField:
    """One field of the observation: ``size`` entries from ``start`` (channels z, phi, theta, psi
    for the 4-entry fields), in ``unit``."""

    name: str
    start: int
    size: int
    unit: str
    description: str

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


def _layout(*fields: tuple[str, int, str, str]) -> tuple[ObsField, ...]:
    out, start = [], 0
    for name, size, unit, description in fields:
        out.append(ObsField(name, start, size, unit, description))
        start += size
    return tuple(out)


#: The observation (float32), defined once: every index below and the laws' offsets derive from
#: it (the env docstring's table and docs/conventions.md describe the same fields in words).
OBS_LAYOUT = _layout(
    ("q", 4, "m, rad", "altitude and attitude (z, phi, theta, psi)"),
    ("qdot", 4, "m/s, rad/s", "their rates"),
    ("r", 4, "m, rad", "reference"),
    ("rdot", 4, "m/s, rad/s", "reference rate"),
    ("rddot", 4, "m/s^2, rad/s^2", "reference acceleration"),
    ("e", 4, "m, rad", "tracking error q - r"),
    ("edot", 4, "m/s, rad/s", "its rate qdot - rdot"),
    ("omega_t", 1, "rad/s", "net rotor speed -Omega_1 + Omega_2 - Omega_3 + Omega_4"),
    ("t", 1, "s", "time of the observation"),
)
OBS = {f.name: f for f in OBS_LAYOUT}
O_Q, O_QD, O_R, O_RD, O_RDD, O_E, O_ED, O_OMEGA_T, O_T = (f.start for f in OBS_LAYOUT)
OBS_DIM = sum(f.size for f in OBS_LAYOUT)

# Info layout (float64, values at the start of the step, held by it).
# I_T is the step's start time; I_T_OBS the time of the observation it returns (its end, or the
# start of the failed substep when the integration blew up).
I_SIGMA, I_XI, I_ROTOR_SIGMA, I_DIST, I_UCMD, I_UAPP, I_ROTOR_SPEED, I_SAT, I_T, I_T_OBS = (
    0,
    4,
    8,
    12,
    16,
    20,
    24,
    28,
    29,
    30,
)
INFO_DIM = 31
# A batch that measures (a ``SensorModel``) has 16 more info columns, the truth at the observation's
# time, for the envs' ``info``: the true state and the true tracking error (e, edot).
I_STATE, I_ERROR = 31, 39
INFO_TRUTH_DIM = 47

# Per-env scratch ``ebuf``: tracking errors (e, edot) of the last observation, then the
# disturbance at the end of the last step (time, 4 values), reused at the next step's start, then
# the last observation's Omega_t (a step reads no observation: the vector env's are new arrays).
E_DCACHE_T = 8
E_OMEGA_T = 13
EBUF_DIM = 14

# Termination reasons returned by the kernel (index into REASONS).
R_NONE, R_NONFINITE, R_ATTITUDE, R_GROUND, R_RATE, R_BAD_ACTION = 0, 1, 2, 3, 4, 5
#: The largest state or rotor speed a step keeps: beyond it the float32 observation would be inf,
#: so the step ends the episode as "non_finite_state" with the last state within it.
OBS_MAX = float(np.finfo(np.float32).max)
REASONS = ("", "non_finite_state", "attitude_limit", "ground", "rate_limit", "non_finite_action")


# ---------------------------------------------------------------------------------------------
# Scalar core. Everything hot works on floats and 4-tuples so numba keeps it in registers; the
# array functions further down are thin wrappers for tests, controllers and users.
# ---------------------------------------------------------------------------------------------
@kernel(inline="always")
def _mix(w0, w1, w2, w3, p):
    bt = p[P_BT]
    bl = bt * p[P_L]
    cd = p[P_CD]
    return (bt * (w0 + w1 + w2 + w3), bl * (w3 - w1), bl * (w0 - w2), cd * (-w0 + w1 - w2 + w3))


@kernel(inline="always")
def _unmix(u0, u1, u2, u3, p):
    s = u0 / p[P_BT]
    a = u3 / p[P_CD]
    r = u1 / (p[P_BT] * p[P_L])
    q = u2 / (p[P_BT] * p[P_L])
    return (0.25 * (s - a) + 0.5 * q, 0.25 * (s + a) - 0.5 * r, 0.25 * (s - a) - 0.5 * q, 0.25 * (s + a) + 0.5 * r)


@kernel(inline="always")
def _affine(phi, theta, vz, vp, vt, vs, omega_t, p):
    """The control-affine form of eq. (3): ``qddot = f(x) + b(x) u``; returns (f, b) as 4-tuples."""
    ix = p[P_IX]
    iy = p[P_IY]
    iz = p[P_IZ]
    ir = p[P_IR]
    kr = p[P_KR]
    m = p[P_M]
    f = (
        -p[P_G] - p[P_KT] * vz / m,
        (vt * vs * (iy - iz) - ir * vt * omega_t - kr * vp) / ix,
        (vp * vs * (iz - ix) + ir * vp * omega_t - kr * vt) / iy,
        (vp * vt * (ix - iy) - kr * vs) / iz,
    )
    b = (math.cos(phi) * math.cos(theta) / m, 1.0 / ix, 1.0 / iy, 1.0 / iz)
    return f, b


@kernel(inline="always")
def _accel(phi, theta, vz, vp, vt, vs, u, d, omega_t, p):
    f, b = _affine(phi, theta, vz, vp, vt, vs, omega_t, p)
    return (
        f[0] + b[0] * u[0] + d[0],
        f[1] + b[1] * u[1] + d[1],
        f[2] + b[2] * u[2] + d[2],
        f[3] + b[3] * u[3] + d[3],
    )


@kernel(inline="always")
def _sum_sines(off, sines, i, ch, t):
    v = off[i, ch]
    for k in range(sines.shape[2]):
        amp = sines[i, ch, k, 0]
        if amp != 0.0:
            v += amp * math.sin(sines[i, ch, k, 1] * t + sines[i, ch, k, 2])
    return v


@kernel(inline="always")
def _sigma(events, i, e, t):
    s = events[i, e, EV_S_OFF]
    amp = events[i, e, EV_S_AMP]
    if amp != 0.0:
        s += amp * math.sin(events[i, e, EV_S_OMEGA] * t + events[i, e, EV_S_PHASE])
    return s


@kernel(inline="always")
def _faults(events, i, t, t_act):
    """(sigma, xi, rotor sigma) at ``t``: three 4-tuples, healthy outside every window.

    Whether an event is active is decided at ``t_act``: the integrator passes the midpoint of its
    substep, so a window edge on the step grid switches between substeps, never inside one (a
    switch inside an RK4 step would cost the method its order).
    """
    s0 = s1 = s2 = s3 = 1.0
    x0 = x1 = x2 = x3 = 0.0
    r0 = r1 = r2 = r3 = 1.0
    for e in range(events.shape[1]):
        if events[i, e, EV_T_ON] <= t_act < events[i, e, EV_T_OFF]:
            tgt = int(events[i, e, EV_TARGET])
            s = _sigma(events, i, e, t)
            xi = events[i, e, EV_XI]
            if tgt == 0:
                s0, x0 = s, xi
            elif tgt == 1:
                s1, x1 = s, xi
            elif tgt == 2:
                s2, x2 = s, xi
            elif tgt == 3:
                s3, x3 = s, xi
            elif tgt == 4:
                r0 = s
            elif tgt == 5:
                r1 = s
            elif tgt == 6:
                r2 = s
            else:
                r3 = s
    return (s0, s1, s2, s3), (x0, x1, x2, x3), (r0, r1, r2, r3)


@kernel(inline="always")
def _any_fault(events, i, t_act):
    """Whether any of env ``i``'s fault windows is active at ``t_act``."""
    for e in range(events.shape[1]):  # noqa: SIM110 (a loop numba compiles to a loop)
        if events[i, e, EV_T_ON] <= t_act < events[i, e, EV_T_OFF]:
            return True
    return False


#: What :func:`_faults` returns outside every window.
_HEALTHY = ((1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0))

#: The same lookup as a called function, for the rotor-dynamics path: inlining its four call sites
#: there too doubled the env kernels' compile time; the algebraic path keeps it inlined (its speed).
_faults_called = kernel()(specialize(_faults.py_func, "_faults_called"))


@kernel(inline="always")
def _inputs(w, events, i, t, t_act, p):
    """Faulty inputs reaching the airframe at time ``t`` (windows decided at ``t_act``).

    ``u_act = M (sigma_rotor * w)`` (per-rotor loss of effectiveness), then eq. (4) on each virtual
    channel: ``u_f = sigma * u_act + xi``. Returns (u_f, sigma, xi, sigma_rotor).
    """
    sig, xi, sr = _faults(events, i, t, t_act)
    return _faulty(w, (sig, xi, sr), p), sig, xi, sr


@kernel(inline="always")
def _faulty(w, f, p):
    """Eq. (4) on the mixer: ``u_f = sigma * M (sigma_rotor * w) + xi`` for signed squared rotor
    speeds ``w`` under the faults ``f = (sigma, xi, rotor sigma)`` of :func:`_faults`."""
    sig, xi, sr = f
    ua = _mix(sr[0] * w[0], sr[1] * w[1], sr[2] * w[2], sr[3] * w[3], p)
    return (
        sig[0] * ua[0] + xi[0],
        sig[1] * ua[1] + xi[1],
        sig[2] * ua[2] + xi[2],
        sig[3] * ua[3] + xi[3],
    )


@kernel(inline="always")
def _disturbance(dist_off, dist_sin, i, t):
    """External disturbance (4-tuple) at time ``t``."""
    return (
        _sum_sines(dist_off, dist_sin, i, 0, t),
        _sum_sines(dist_off, dist_sin, i, 1, t),
        _sum_sines(dist_off, dist_sin, i, 2, t),
        _sum_sines(dist_off, dist_sin, i, 3, t),
    )


@kernel(inline="always")
def _stage(x, v, a, h):
    """The RK4 stage state ``x + h k`` for the derivative ``k`` of the last stage: its rates ``v``
    (zdot, phidot, thetadot, psidot) and accelerations ``a``. Returns the six entries the
    accelerations depend on: (phi, theta, zdot, phidot, thetadot, psidot)."""
    return x[1] + h * v[1], x[2] + h * v[2], x[4] + h * a[0], x[5] + h * a[1], x[6] + h * a[2], x[7] + h * a[3]


@kernel(inline="always")
def _rk4_sum(x, v2, v3, v4, a1, a2, a3, a4, h):
    """The RK4 update of the 8-tuple ``x`` from its four stages' rates (stage 1's are ``x``'s own)
    and accelerations."""
    h6 = h / 6.0
    return (
        x[0] + h6 * (x[4] + 2.0 * v2[0] + 2.0 * v3[0] + v4[0]),
        x[1] + h6 * (x[5] + 2.0 * v2[1] + 2.0 * v3[1] + v4[1]),
        x[2] + h6 * (x[6] + 2.0 * v2[2] + 2.0 * v3[2] + v4[2]),
        x[3] + h6 * (x[7] + 2.0 * v2[3] + 2.0 * v3[3] + v4[3]),
        x[4] + h6 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
        x[5] + h6 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
        x[6] + h6 * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2]),
        x[7] + h6 * (a1[3] + 2.0 * a2[3] + 2.0 * a3[3] + a4[3]),
    )


@kernel(inline="always")
def _rk4(x, h, u0, d0, um, dm, u1, d1, omega_t, p):
    """One classical RK4 step of eq. (1); ``x`` is an 8-tuple, inputs held (zero-order hold).

    The exogenous inputs are given at the step start (``u0``, ``d0``), midpoint and end.
    """
    hh = 0.5 * h
    a1 = _accel(x[1], x[2], x[4], x[5], x[6], x[7], u0, d0, omega_t, p)
    ph2, th2, vz2, vp2, vt2, vs2 = _stage(x, (x[4], x[5], x[6], x[7]), a1, hh)
    a2 = _accel(ph2, th2, vz2, vp2, vt2, vs2, um, dm, omega_t, p)
    ph3, th3, vz3, vp3, vt3, vs3 = _stage(x, (vz2, vp2, vt2, vs2), a2, hh)
    a3 = _accel(ph3, th3, vz3, vp3, vt3, vs3, um, dm, omega_t, p)
    ph4, th4, vz4, vp4, vt4, vs4 = _stage(x, (vz3, vp3, vt3, vs3), a3, h)
    a4 = _accel(ph4, th4, vz4, vp4, vt4, vs4, u1, d1, omega_t, p)
    return _rk4_sum(x, (vz2, vp2, vt2, vs2), (vz3, vp3, vt3, vs3), (vz4, vp4, vt4, vs4), a1, a2, a3, a4, h)


@kernel(inline="always")
def _airframe_inputs(om, f, p):
    """The inputs reaching the airframe from rotor speeds ``om`` (4-tuple, rad/s) under the faults
    ``f = (sigma, xi, rotor sigma)`` of :func:`_faults`: eq. (4) on ``M (sigma_rotor * w)``, and
    ``Omega_t``. Returns (u_f, Omega_t)."""
    w = (om[0] * abs(om[0]), om[1] * abs(om[1]), om[2] * abs(om[2]), om[3] * abs(om[3]))
    return _faulty(w, f, p), -om[0] + om[1] - om[2] + om[3]


@kernel(inline="always")
def _speeds(w):
    """Signed rotor speeds ``sgn(w_i) sqrt(|w_i|)`` (4-tuple) [rad/s] of the signed squared
    speeds ``w`` and their ``Omega_t = -Omega_1 + Omega_2 - Omega_3 + Omega_4``."""
    om = (
        math.copysign(math.sqrt(abs(w[0])), w[0]),
        math.copysign(math.sqrt(abs(w[1])), w[1]),
        math.copysign(math.sqrt(abs(w[2])), w[2]),
        math.copysign(math.sqrt(abs(w[3])), w[3]),
    )
    return om, -om[0] + om[1] - om[2] + om[3]


@kernel(inline="always")
def _rotor_rate(om, omc, tau, slew):
    """First-order rotor dynamics ``tau dOmega/dt = Omega_cmd - Omega``, each rotor's
    acceleration limited to ``slew`` [rad/s^2]."""
    return (
        min(slew, max(-slew, (omc[0] - om[0]) / tau)),
        min(slew, max(-slew, (omc[1] - om[1]) / tau)),
        min(slew, max(-slew, (omc[2] - om[2]) / tau)),
        min(slew, max(-slew, (omc[3] - om[3]) / tau)),
    )


@kernel()
def _rk4_rotors(x, om, h, f0, d0, fm, dm, f1, d1, omc, tau, slew, p):
    """One RK4 step of eq. (1) with the rotor speeds ``om`` as four more states (the commanded
    speeds ``omc`` held): 12 states, the inputs and ``Omega_t`` of each stage from its own rotor
    speeds. The faults ``f*`` and disturbances ``d*`` are given at the step's start, midpoint and
    end. Returns (x, om) as 8- and 4-tuples."""
    hh = 0.5 * h
    u, ot = _airframe_inputs(om, f0, p)
    a1 = _accel(x[1], x[2], x[4], x[5], x[6], x[7], u, d0, ot, p)
    r1 = _rotor_rate(om, omc, tau, slew)
    om2 = (om[0] + hh * r1[0], om[1] + hh * r1[1], om[2] + hh * r1[2], om[3] + hh * r1[3])
    ph2, th2, vz2, vp2, vt2, vs2 = _stage(x, (x[4], x[5], x[6], x[7]), a1, hh)
    u, ot = _airframe_inputs(om2, fm, p)
    a2 = _accel(ph2, th2, vz2, vp2, vt2, vs2, u, dm, ot, p)
    r2 = _rotor_rate(om2, omc, tau, slew)
    om3 = (om[0] + hh * r2[0], om[1] + hh * r2[1], om[2] + hh * r2[2], om[3] + hh * r2[3])
    ph3, th3, vz3, vp3, vt3, vs3 = _stage(x, (vz2, vp2, vt2, vs2), a2, hh)
    u, ot = _airframe_inputs(om3, fm, p)
    a3 = _accel(ph3, th3, vz3, vp3, vt3, vs3, u, dm, ot, p)
    r3 = _rotor_rate(om3, omc, tau, slew)
    om4 = (om[0] + h * r3[0], om[1] + h * r3[1], om[2] + h * r3[2], om[3] + h * r3[3])
    ph4, th4, vz4, vp4, vt4, vs4 = _stage(x, (vz3, vp3, vt3, vs3), a3, h)
    u, ot = _airframe_inputs(om4, f1, p)
    a4 = _accel(ph4, th4, vz4, vp4, vt4, vs4, u, d1, ot, p)
    r4 = _rotor_rate(om4, omc, tau, slew)
    h6 = h / 6.0
    xn = _rk4_sum(x, (vz2, vp2, vt2, vs2), (vz3, vp3, vt3, vs3), (vz4, vp4, vt4, vs4), a1, a2, a3, a4, h)
    omn = (
        om[0] + h6 * (r1[0] + 2.0 * r2[0] + 2.0 * r3[0] + r4[0]),
        om[1] + h6 * (r1[1] + 2.0 * r2[1] + 2.0 * r3[1] + r4[1]),
        om[2] + h6 * (r1[2] + 2.0 * r2[2] + 2.0 * r3[2] + r4[2]),
        om[3] + h6 * (r1[3] + 2.0 * r2[3] + 2.0 * r3[3] + r4[3]),
    )
    return xn, omn


@kernel(inline="always")
def _signal3(off, sines, steps, i, ch, t):
    """Value and first two derivatives of ``offset + sum sines + sum quintic steps`` at ``t``."""
    v = off[i, ch]
    dv = 0.0
    ddv = 0.0
    for k in range(sines.shape[2]):
        amp = sines[i, ch, k, 0]
        if amp != 0.0:
            om = sines[i, ch, k, 1]
            arg = om * t + sines[i, ch, k, 2]
            s = math.sin(arg)
            v += amp * s
            dv += amp * om * math.cos(arg)
            ddv -= amp * om * om * s
    for k in range(steps.shape[2]):
        hgt = steps[i, ch, k, 2]
        if hgt != 0.0:
            dur = steps[i, ch, k, 1]
            tau = (t - steps[i, ch, k, 0]) / dur
            if tau >= 1.0:
                v += hgt
            elif tau > 0.0:
                t2 = tau * tau
                v += hgt * t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
                dv += hgt * 30.0 * t2 * (1.0 - 2.0 * tau + t2) / dur
                ddv += hgt * 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (dur * dur)
    return v, dv, ddv


# ---------------------------------------------------------------------------------------------
# Array API (tests, controllers, users). Single-env arrays get a leading batch axis of one.
# ---------------------------------------------------------------------------------------------
@kernel(inline="always")
def _ptuple(p):
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10])


@kernel(inline="always")
def _affine_obs(obs, i, p):
    """``(f, b)`` of eq. (3) for observation row ``i`` (its attitude, rates and Omega_t) and packed
    parameters ``p`` (an array): the nominal model every controller builds its law on."""
    return _affine(
        float(obs[i, O_Q + 1]), float(obs[i, O_Q + 2]), float(obs[i, O_QD]), float(obs[i, O_QD + 1]),
        float(obs[i, O_QD + 2]), float(obs[i, O_QD + 3]), float(obs[i, O_OMEGA_T]), _ptuple(p),
    )  # fmt: skip


@kernel()
def mixer(w, p):
    """Virtual inputs from signed squared rotor speeds, eq. (2): ``u = M w``.

    Parameters
    ----------
    w : (4,) float64 array
        Signed squared rotor speeds ``Omega_i |Omega_i|`` [rad^2/s^2].
    p : (11,) float64 array
        Packed :class:`~quad_ftc_gym.params.QuadParams`.

    Returns
    -------
    u : (4,) float64 array
        Thrust [N], roll, pitch and yaw torque [N m].
    """
    return np.array(_mix(w[0], w[1], w[2], w[3], _ptuple(p)))


@kernel()
def inverse_mixer(u, p):
    """Signed squared rotor speeds that produce ``u``: ``w = M^-1 u`` (closed form of eq. (2))."""
    return np.array(_unmix(u[0], u[1], u[2], u[3], _ptuple(p)))


@kernel()
def rotor_speeds(w):
    """Signed rotor speeds ``sgn(w_i) sqrt(|w_i|)`` [rad/s] and ``Omega_t`` [rad/s]."""
    om, omega_t = _speeds((w[0], w[1], w[2], w[3]))
    return np.array(om), omega_t


@kernel()
def accelerations(x, u, d, omega_t, p):
    """Second derivatives of (z, phi, theta, psi), eq. (1) with corrected gyroscopic signs.

    Parameters
    ----------
    x : (8,) float64 array
        State ``[z, phi, theta, psi, zdot, phidot, thetadot, psidot]``.
    u : (4,) float64 array
        Inputs *as applied to the airframe* (after saturation and faults) [N, N m].
    d : (4,) float64 array
        External disturbances, accelerations [m/s^2, rad/s^2].
    omega_t : float
        Net rotor speed ``-Omega_1 + Omega_2 - Omega_3 + Omega_4`` [rad/s].
    p : (11,) float64 array
        Packed plant parameters.

    Returns
    -------
    (4,) float64 array of accelerations [m/s^2, rad/s^2].
    """
    ut = (u[0], u[1], u[2], u[3])
    dt = (d[0], d[1], d[2], d[3])
    return np.array(_accel(x[1], x[2], x[4], x[5], x[6], x[7], ut, dt, omega_t, _ptuple(p)))


@kernel()
def control_affine(x, omega_t, p):
    """``f(x)`` (4,) and ``b(x)`` (4,) of eq. (3), ``qddot = f + b u + d``: the nominal model a
    controller builds from the parameters ``p`` it is given (eq. (1), corrected gyroscopic signs)."""
    f, b = _affine(x[1], x[2], x[4], x[5], x[6], x[7], omega_t, _ptuple(p))
    return np.array(f), np.array(b)


@kernel()
def rk4_step(x, h, u, d, omega_t, p):
    """One RK4 step of eq. (1) from state ``x`` (8,) with inputs ``u`` and disturbance ``d`` held.

    The reference integrator for tests: the env kernel uses the same ``_rk4`` with time-varying
    faults and disturbances evaluated at the stage times.
    """
    ut = (u[0], u[1], u[2], u[3])
    dt = (d[0], d[1], d[2], d[3])
    xt = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7])
    return np.array(_rk4(xt, h, ut, dt, ut, dt, ut, dt, omega_t, _ptuple(p)))


@kernel()
def eval_signal(offset, sines, steps, t):
    """(value, first, second derivative) (4, 3) of a packed 4-channel signal at ``t``.

    ``offset`` (4,), ``sines`` (4, K, 3), ``steps`` (4, J, 3): see ``quad_ftc_gym.signals``.
    """
    out = np.empty((4, 3))
    off = offset.reshape((1, 4))
    sn = sines.reshape((1,) + sines.shape)
    st = steps.reshape((1,) + steps.shape)
    for ch in range(4):
        v, dv, ddv = _signal3(off, sn, st, 0, ch, t)
        out[ch, 0] = v
        out[ch, 1] = dv
        out[ch, 2] = ddv
    return out


@kernel()
def exogenous(w, events, dist_off, dist_sin, t, p):
    """Faulty inputs ``u_f`` (4,) and disturbance ``d`` (4,) at ``t`` for squared speeds ``w``.

    ``events`` (E, 8), ``dist_off`` (4,), ``dist_sin`` (4, K, 3) as packed by ``faults`` and
    ``disturbances``.
    """
    wt = (w[0], w[1], w[2], w[3])
    ev = events.reshape((1,) + events.shape)
    off = dist_off.reshape((1, 4))
    sn = dist_sin.reshape((1,) + dist_sin.shape)
    uf, _, _, _ = _inputs(wt, ev, 0, t, t, _ptuple(p))
    return np.array(uf), np.array(_disturbance(off, sn, 0, t))


# ---------------------------------------------------------------------------------------------
# One env step for a batch of envs
# ---------------------------------------------------------------------------------------------
@kernel(inline="always")
def _observe(x, i, t, ref_off, ref_sin, ref_step, omega_t, obs, e, measured, dm):
    """Env ``i``'s observation at ``t``; the true tracking errors into ``e``. ``measured``: the
    observation's state is the true one plus the measurement errors ``dm`` (8-tuple)."""
    for k in range(4):
        r, rd, rdd = _signal3(ref_off, ref_sin, ref_step, i, k, t)
        ek = x[i, k] - r
        edk = x[i, 4 + k] - rd
        e[i, k] = ek
        e[i, 4 + k] = edk
        obs[i, O_R + k] = r
        obs[i, O_RD + k] = rd
        obs[i, O_RDD + k] = rdd
        if measured:
            q = x[i, k] + dm[k]
            qd = x[i, 4 + k] + dm[4 + k]
            obs[i, O_Q + k] = q
            obs[i, O_QD + k] = qd
            obs[i, O_E + k] = q - r
            obs[i, O_ED + k] = qd - rd
        else:  # not x + 0.0: that turns a -0.0 into 0.0, and the digital observation keeps its bits
            obs[i, O_Q + k] = x[i, k]
            obs[i, O_QD + k] = x[i, 4 + k]
            obs[i, O_E + k] = ek
            obs[i, O_ED + k] = edk
    obs[i, O_OMEGA_T] = omega_t
    obs[i, O_T] = t
    e[i, E_OMEGA_T] = omega_t


@kernel()
def _measure(x, i, step, sens, rng, cfg):
    """Env ``i``'s measurement errors (8-tuple, state order) for the observation after ``step``
    control periods; advances its sensor states ``sens`` (bias (3), attitude error (3), held
    altitude sample) and its generator ``rng``. A fixed order of draws per observation."""
    c = C_SENSOR
    s = rng[i]
    if step % int(cfg[i, c + S_HOLD]) == 0:  # a new barometer sample, held until the next
        n, s = _normal(s)
        sens[i, 6] = x[i, 0] + cfg[i, c + S_ALT] * n
    n, s = _normal(s)
    dvz = cfg[i, c + S_CLIMB] * n
    # attitude estimate: a Gauss-Markov error (exact over one period) plus white noise
    n0, s = _normal(s)
    n1, s = _normal(s)
    n2, s = _normal(s)
    a, b = cfg[i, c + S_DRIFT_A], cfg[i, c + S_DRIFT_B]
    sens[i, 3] = a * sens[i, 3] + b * n0
    sens[i, 4] = a * sens[i, 4] + b * n1
    sens[i, 5] = a * sens[i, 5] + b * n2
    n0, s = _normal(s)
    n1, s = _normal(s)
    n2, s = _normal(s)
    att = cfg[i, c + S_ATT]
    da = (sens[i, 3] + att * n0, sens[i, 4] + att * n1, sens[i, 5] + att * n2)
    # gyro: the bias, white noise; then the bias walks on
    n0, s = _normal(s)
    n1, s = _normal(s)
    n2, s = _normal(s)
    gy = cfg[i, c + S_GYRO]
    dr = (sens[i, 0] + gy * n0, sens[i, 1] + gy * n1, sens[i, 2] + gy * n2)
    n0, s = _normal(s)
    n1, s = _normal(s)
    n2, s = _normal(s)
    walk = cfg[i, c + S_WALK]
    sens[i, 0] += walk * n0
    sens[i, 1] += walk * n1
    sens[i, 2] += walk * n2
    rng[i] = s
    return (sens[i, 6] - x[i, 0], da[0], da[1], da[2], dvz, dr[0], dr[1], dr[2])


_NO_ERROR = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@kernel(inline="always")
def _observe_env(x, i, t, step, ref_off, ref_sin, ref_step, omega_t, obs, e, sens, rng, cfg):
    """Env ``i``'s observation after ``step`` periods: measured if its config says so."""
    measured = cfg[i, C_SENSE] != 0.0
    dm = _measure(x, i, step, sens, rng, cfg) if measured else _NO_ERROR
    _observe(x, i, t, ref_off, ref_sin, ref_step, omega_t, obs, e, measured, dm)  # one inlined copy


@kernel()
def observe(x, t, ref_off, ref_sin, ref_step, omega_t, obs, ebuf, sens, rng, cfg):
    """Observations (N, 30) of a batch at times ``t`` (N,), with no step taken yet (reset uses it;
    a step does the same). Measured where ``cfg`` says so (advancing ``sens``, ``rng``).

    ``ebuf`` (N, 14): its first 8 columns receive the true tracking errors (e, edot), ``E_OMEGA_T``
    the observation's Omega_t.
    """
    for i in range(x.shape[0]):
        _observe_env(x, i, t[i], 0, ref_off, ref_sin, ref_step, omega_t[i], obs, ebuf, sens, rng, cfg)


class Episode(NamedTuple):
    """What a reset fixes, per env along axis 0 (packed by ``quad_ftc_gym.batch``)."""

    plant: np.ndarray  # (N, 11) packed plant parameters
    cfg: np.ndarray  # (N, 20) actuators, limits, reward weights (``C_*``)
    events: np.ndarray  # (N, E, 8) fault events (``EV_*``)
    dist_off: np.ndarray  # (N, 4) disturbance offsets
    dist_sin: np.ndarray  # (N, 4, K, 3) disturbance sines
    ref_off: np.ndarray  # (N, 4) reference offsets
    ref_sin: np.ndarray  # (N, 4, K, 3) reference sines
    ref_step: np.ndarray  # (N, 4, J, 3) reference smooth steps
    max_steps: np.ndarray  # (N,) int64 horizon in control steps (truncation)


class SimState(NamedTuple):
    """What a step advances, per env along axis 0."""

    steps: np.ndarray  # (N,) int64 control steps taken
    x: np.ndarray  # (N, 8) true state
    ebuf: np.ndarray  # (N, 14) true (e, edot) and Omega_t of the last observation, cached disturbance (``E_*``)
    abuf: np.ndarray  # (N, K, 4) the commanded actions not yet applied (ring, ``C_DELAY`` long; K >= 1)
    rotor: np.ndarray  # (N, 4) rotor speeds [rad/s], plant states when ``C_ROTOR_TAU > 0`` (else unused)
    sens: np.ndarray  # (N, 7) sensor states: gyro bias (3), attitude-estimate error (3), held altitude sample
    rng: np.ndarray  # (N,) uint64 SplitMix64 state of each env's measurement noise (``sensors``)


class StepOut(NamedTuple):
    """What a step returns, per env along axis 0; written for the envs it steps."""

    obs: np.ndarray  # (N, 30) float32 observation
    rew: np.ndarray  # (N, 5) reward terms: tracking, rate, effort, their sum (with the termination), termination
    info: np.ndarray  # (N, 31) info row (``I_*``); (N, 47) in a batch that measures (the truth)
    reason: np.ndarray  # (N,) int8 termination reason (index into ``REASONS``)
    terminated: np.ndarray  # (N,) bool: ``reason != 0``
    truncated: np.ndarray  # (N,) bool: not terminated and the horizon ``max_steps`` reached
    saturated: np.ndarray  # (N,) bool: a rotor command was at its limit in the step (info ``I_SAT``)


@kernel()
def _step_one(
    i, steps, x, ebuf, abuf, rotor, sens, rng, actions, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin, ref_step, dt,
    nsub, obs, rew, info, reason,
):  # fmt: skip
    """One control period of env ``i`` (its termination reason in ``reason[i]``).

    The one function of the hot path that takes the bundles' fields rather than the bundles:
    passing named tuples to it cost 25-35 % per env step at one substep (measured: 2,650 vs
    1,950 us per call of 4096 envs), and inlining it instead trips numba's parfor analysis.
    """
    p = (
        plant[i, 0], plant[i, 1], plant[i, 2], plant[i, 3], plant[i, 4], plant[i, 5],
        plant[i, 6], plant[i, 7], plant[i, 8], plant[i, 9], plant[i, 10],
    )  # fmt: skip
    limited = cfg[i, C_LIMITED] != 0.0
    a0, a1, a2, a3 = actions[i, 0], actions[i, 1], actions[i, 2], actions[i, 3]  # finite: checked by the caller
    delay = int(cfg[i, C_DELAY])
    if delay > 0:  # apply the command of `delay` periods ago, keep this one for later
        slot = steps[i] % delay
        b0, b1, b2, b3 = abuf[i, slot, 0], abuf[i, slot, 1], abuf[i, slot, 2], abuf[i, slot, 3]
        abuf[i, slot, 0], abuf[i, slot, 1], abuf[i, slot, 2], abuf[i, slot, 3] = a0, a1, a2, a3
        a0, a1, a2, a3 = b0, b1, b2, b3
    if limited:
        a0 = min(1.0, max(-1.0, a0))
        a1 = min(1.0, max(-1.0, a1))
        a2 = min(1.0, max(-1.0, a2))
        a3 = min(1.0, max(-1.0, a3))
    effort = a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3
    ucmd = (
        cfg[i, C_CENTER] + cfg[i, C_HALF] * a0,
        cfg[i, C_CENTER + 1] + cfg[i, C_HALF + 1] * a1,
        cfg[i, C_CENTER + 2] + cfg[i, C_HALF + 2] * a2,
        cfg[i, C_CENTER + 3] + cfg[i, C_HALF + 3] * a3,
    )
    w = _unmix(ucmd[0], ucmd[1], ucmd[2], ucmd[3], p)
    sat = 0.0
    if limited:
        lo = cfg[i, C_WMIN]
        hi = cfg[i, C_WMAX]
        wc = (min(hi, max(lo, w[0])), min(hi, max(lo, w[1])), min(hi, max(lo, w[2])), min(hi, max(lo, w[3])))
        if wc[0] != w[0] or wc[1] != w[1] or wc[2] != w[2] or wc[3] != w[3]:
            sat = 1.0
        w = wc
    (om0, om1, om2, om3), omega_t = _speeds(w)
    # An action so large that the inputs or its effort overflow (ideal actuators apply any finite
    # action): nothing finite can be integrated, so the episode ends here with the state as it was.
    inputs_finite = (
        math.isfinite(omega_t)
        and math.isfinite(ucmd[0] + ucmd[1] + ucmd[2] + ucmd[3])
        and math.isfinite(cfg[i, C_W_EFFORT] * effort)
    )
    if not inputs_finite:
        effort = 0.0  # not applied; the reward's failure term stands for it

    xs = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7])
    t_start = steps[i] * dt
    h = dt / nsub
    tau = cfg[i, C_ROTOR_TAU]
    omc = (om0, om1, om2, om3)  # the commanded speeds (within the limits)
    if tau > 0.0:  # the rotors are states: the airframe gets what their speeds give
        omr = (rotor[i, 0], rotor[i, 1], rotor[i, 2], rotor[i, 3])
        sig, xi, sr = _faults_called(events, i, t_start, t_start + 0.5 * h)
        u0, _ = _airframe_inputs(omr, (sig, xi, sr), p)
    else:
        omr = omc
        u0, sig, xi, sr = _inputs(w, events, i, t_start, t_start + 0.5 * h, p)
    f0 = (sig, xi, sr)
    if ebuf[i, E_DCACHE_T] == t_start:  # the last step ended here (same float): reuse its value
        d0 = (ebuf[i, E_DCACHE_T + 1], ebuf[i, E_DCACHE_T + 2], ebuf[i, E_DCACHE_T + 3], ebuf[i, E_DCACHE_T + 4])
    else:
        d0 = _disturbance(dist_off, dist_sin, i, t_start)
    # What the step applied, reported at its start.
    for k in range(4):
        info[i, I_SIGMA + k] = sig[k]
        info[i, I_XI + k] = xi[k]
        info[i, I_ROTOR_SIGMA + k] = sr[k]
        info[i, I_DIST + k] = d0[k]
        info[i, I_UCMD + k] = ucmd[k]
        info[i, I_UAPP + k] = u0[k]
    for k in range(4):
        info[i, I_ROTOR_SPEED + k] = omr[k]
    info[i, I_SAT] = sat
    info[i, I_T] = t_start

    r = R_NONE if inputs_finite else R_NONFINITE
    t_end = t_start + dt if inputs_finite else t_start
    slew = cfg[i, C_ROTOR_SLEW]
    for j in range(nsub if inputs_finite else 0):
        t0 = t_start + j * h
        t1 = t0 + h if j + 1 < nsub else (steps[i] + 1) * dt  # the next step's t_start, bit for bit
        tm = t0 + 0.5 * h
        dm = _disturbance(dist_off, dist_sin, i, tm)
        d1 = _disturbance(dist_off, dist_sin, i, t1)
        faulty = _any_fault(events, i, tm)  # the windows of the whole substep are decided at tm
        if tau > 0.0:
            if not faulty:
                f0 = fm = f1 = _HEALTHY
            else:
                if j > 0:
                    f0 = _faults_called(events, i, t0, tm)
                fm = _faults_called(events, i, tm, tm)
                f1 = _faults_called(events, i, t1, tm)
            xn, omn = _rk4_rotors(xs, omr, h, f0, d0, fm, dm, f1, d1, omc, tau, slew, p)
        else:
            if not faulty:  # healthy: the inputs are the same at every stage (the same numbers)
                if j > 0:
                    u0 = _faulty(w, _HEALTHY, p)
                um = u1 = u0
            else:
                if j > 0:
                    u0, _, _, _ = _inputs(w, events, i, t0, tm, p)
                um, _, _, _ = _inputs(w, events, i, tm, tm, p)
                u1, _, _, _ = _inputs(w, events, i, t1, tm, p)
            xn = _rk4(xs, h, u0, d0, um, dm, u1, d1, omega_t, p)
            omn = omr
        finite = True  # and small enough for the float32 observation (not NaN: the test is false)
        for k in range(8):
            if not abs(xn[k]) <= OBS_MAX:
                finite = False
        for k in range(4):
            if not abs(omn[k]) <= OBS_MAX:
                finite = False
        if not finite:
            # Keep the last finite state: observations are never NaN or inf.
            r = R_NONFINITE
            t_end = t0
            break
        xs = xn
        omr = omn
        d0 = d1
        if j + 1 == nsub:
            ebuf[i, E_DCACHE_T] = t1
            for k in range(4):
                ebuf[i, E_DCACHE_T + 1 + k] = d1[k]

    for k in range(8):
        x[i, k] = xs[k]
    if tau > 0.0:
        for k in range(4):
            rotor[i, k] = omr[k]
        omega_t = -omr[0] + omr[1] - omr[2] + omr[3]
    if r == R_NONFINITE:  # the step was not taken to its end: the last observation's (a finite one)
        omega_t = ebuf[i, E_OMEGA_T]
    if r == R_NONE:
        if abs(xs[1]) > cfg[i, C_ATT_LIMIT] or abs(xs[2]) > cfg[i, C_ATT_LIMIT]:
            r = R_ATTITUDE
        elif xs[0] < cfg[i, C_Z_FLOOR]:
            r = R_GROUND
        else:
            for k in range(4, 8):
                if abs(xs[k]) > cfg[i, C_RATE_LIMIT]:
                    r = R_RATE
    reason[i] = r
    steps[i] += 1
    info[i, I_T_OBS] = t_end

    _observe_env(x, i, t_end, steps[i], ref_off, ref_sin, ref_step, omega_t, obs, ebuf, sens, rng, cfg)
    if info.shape[1] > I_STATE:  # a batch that measures: the truth beside its observations
        for k in range(8):
            info[i, I_STATE + k] = x[i, k]
            info[i, I_ERROR + k] = ebuf[i, k]
    track = 0.0
    rate = 0.0
    for k in range(4):
        track += cfg[i, C_W_TRACK + k] * abs(ebuf[i, k])
        rate += ebuf[i, 4 + k] * ebuf[i, 4 + k]
    rew[i, 0] = -track
    rew[i, 1] = -cfg[i, C_W_RATE] * rate
    rew[i, 2] = -cfg[i, C_W_EFFORT] * effort
    rew[i, 3] = rew[i, 0] + rew[i, 1] + rew[i, 2]


def _step_batch(
    steps, x, ebuf, abuf, rotor, sens, rng, actions, active, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin, ref_step,
    max_steps, dt, nsub, obs, rew, info, reason, terminated, truncated, saturated,
):  # fmt: skip
    """Advance every active env of a batch by one control period ``dt`` (``nsub`` RK4 substeps).

    The flat entry (one call per step from Python): its arguments are the fields of
    :class:`SimState`, the normalised actions (N, 4) (mapped by ``cfg``), the mask ``active``
    (N,), the fields of :class:`Episode`, ``dt``, ``nsub`` and the fields of :class:`StepOut`,
    in that order (``tests/test_dynamics.py`` checks it). Arrays are updated in place; envs
    outside ``active`` are left as they are and read as neither terminated nor truncated.

    Returns the number of stepped envs whose episode ended (terminated or truncated), so a caller
    looks at the flags only when one did; or -1, having stepped nothing, if an active env's
    action is not finite (its ``reason`` is then ``R_BAD_ACTION``), so a bad batch leaves every
    env as it was. Raises ValueError, having stepped nothing, if an active env's delay is longer
    than the ring ``abuf``.
    """
    bad = False
    ring = abuf.shape[1]
    for i in range(x.shape[0]):
        if active[i]:
            if cfg[i, C_DELAY] > ring:  # SimBatch grows the ring first; anything else would read past it
                raise ValueError("step_batch: an env's command delay (cfg C_DELAY) is longer than its ring abuf")
            for k in range(4):
                if not math.isfinite(actions[i, k]):
                    reason[i] = R_BAD_ACTION
                    bad = True
        else:
            terminated[i] = False
            truncated[i] = False
    if bad:
        return -1
    # The per-env calls take the arrays without reference counts (quad_ftc_gym._borrow): counting
    # them was 40 % of the serial kernel's time.
    steps, x, ebuf, abuf, rotor, sens, rng, actions, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin, ref_step, obs, rew, info, reason = borrowed(
        (steps, x, ebuf, abuf, rotor, sens, rng, actions, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin, ref_step, obs, rew, info, reason)
    )  # fmt: skip
    ended = 0
    for i in prange(x.shape[0]):
        if active[i]:
            # int64: the parallel loop's index is unsigned, and a second signature of _step_one
            # (everything inlined) was a second compile of it, 20-30 s on a fresh cache.
            _step_one(np.int64(i), steps, x, ebuf, abuf, rotor, sens, rng, actions, plant, cfg, events, dist_off, dist_sin, ref_off, ref_sin,
                      ref_step, dt, nsub, obs, rew, info, reason)  # fmt: skip
            # How an episode ends, decided here once: a reason, or the horizon.
            terminated[i] = reason[i] != R_NONE
            truncated[i] = reason[i] == R_NONE and steps[i] >= max_steps[i]
            saturated[i] = info[i, I_SAT] != 0.0
            # A failure costs the rest of the horizon (RewardWeights.failure per step left).
            rew[i, 4] = -cfg[i, C_W_FAIL] * max(max_steps[i] - steps[i], 0) if terminated[i] else 0.0
            rew[i, 3] += rew[i, 4]
            if terminated[i] or truncated[i]:
                ended += 1
    return ended


#: Serial batch step (single env, small batches: no thread start-up cost).
step_batch = kernel()(_step_batch)
#: The same code with the env loop spread over the cores (large batches).
step_batch_parallel = kernel(parallel=True)(specialize(_step_batch, "_step_batch_parallel"))


_STEP: Any = None  # step_batch or its parallel copy: bound in each copy of _advance


def _advance(ep, st, out, actions, active, dt, nsub):
    """:func:`step_batch` (``advance``) or its parallel copy (``advance_parallel``) on bundles, for
    compiled callers (``rollout``). Two copies, not a flag: a compiled caller then links only the
    one it calls (the parallel kernel is 6 s of compile)."""
    return _STEP(
        st.steps, st.x, st.ebuf, st.abuf, st.rotor, st.sens, st.rng, actions, active, ep.plant, ep.cfg, ep.events, ep.dist_off, ep.dist_sin,
        ep.ref_off, ep.ref_sin, ep.ref_step, ep.max_steps, dt, nsub, out.obs, out.rew, out.info, out.reason,
        out.terminated, out.truncated, out.saturated,
    )  # fmt: skip


advance = kernel(inline="always")(specialize(_advance, "advance", _STEP=step_batch))
advance_parallel = kernel(inline="always")(specialize(_advance, "advance_parallel", _STEP=step_batch_parallel))
