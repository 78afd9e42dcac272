"""The compiled physics: hover equilibrium, eq. (1) and (2) written out by hand, RK4's order,
energy (gyroscopic and Euler terms do no work, drag dissipates) and closed-form solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quad_ftc_gym import dynamics as D
from quad_ftc_gym.params import PAPER_UNCERTAINTY, QuadParams

NOMINAL = QuadParams()
PLANT = NOMINAL.perturbed(PAPER_UNCERTAINTY)
ZERO4 = np.zeros(4)

finite = st.floats(-3.0, 3.0, allow_nan=False)
rates = st.tuples(finite, finite, finite).map(np.array)


def state(z=0.0, phi=0.0, theta=0.0, psi=0.0, vz=0.0, vphi=0.0, vtheta=0.0, vpsi=0.0) -> np.ndarray:
    return np.array([z, phi, theta, psi, vz, vphi, vtheta, vpsi], dtype=float)


# ---------------------------------------------------------------------------------------------
# Hover
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("params", [NOMINAL, PLANT], ids=["nominal", "plant"])
def test_hover_input_gives_zero_accelerations(params):
    u = np.array([params.m * params.g, 0.0, 0.0, 0.0])
    acc = D.accelerations(np.zeros(8), u, ZERO4, 0.0, params.pack())
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_hover_rotor_speeds_are_equal_and_cancel_in_omega_t():
    p = NOMINAL.pack()
    w = D.inverse_mixer(np.array([NOMINAL.hover_thrust, 0.0, 0.0, 0.0]), p)
    om, omega_t = D.rotor_speeds(w)
    np.testing.assert_allclose(om, NOMINAL.hover_rotor_speed, rtol=1e-14)
    assert omega_t == pytest.approx(0.0, abs=1e-9)


def test_hover_is_a_fixed_point_of_rk4():
    p = NOMINAL.pack()
    x = np.zeros(8)
    u = np.array([NOMINAL.hover_thrust, 0.0, 0.0, 0.0])
    for _ in range(1000):
        x = D.rk4_step(x, 1e-3, u, ZERO4, 0.0, p)
    np.testing.assert_allclose(x, 0.0, atol=1e-12)


def test_gravity_pulls_down_without_thrust():
    acc = D.accelerations(np.zeros(8), ZERO4, ZERO4, 0.0, NOMINAL.pack())
    np.testing.assert_allclose(acc, [-NOMINAL.g, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------------------------------
# Mixer, eq. (2)
# ---------------------------------------------------------------------------------------------
def mixer_by_hand(w: np.ndarray, q: QuadParams) -> np.ndarray:
    """Eq. (2) of the paper with w_i = Omega_i^2 (signed)."""
    w1, w2, w3, w4 = w
    return np.array(
        [
            q.bT * (w1 + w2 + w3 + w4),
            q.bT * q.l * (w4 - w2),
            q.bT * q.l * (w1 - w3),
            q.cD * (-w1 + w2 - w3 + w4),
        ]
    )


@pytest.mark.parametrize("seed", range(5))
def test_mixer_matches_eq_2(seed):
    rng = np.random.default_rng(seed)
    w = rng.uniform(-1.5e6, 1.5e6, 4)
    np.testing.assert_allclose(D.mixer(w, PLANT.pack()), mixer_by_hand(w, PLANT), rtol=1e-12, atol=1e-9)


def test_mixer_single_rotor_directions():
    """Rotor 4 rolls positive, rotor 1 pitches positive, rotors 2 and 4 yaw positive."""
    p = NOMINAL.pack()
    t = 1e5
    for k, signs in enumerate([(1, 0, 1, -1), (1, -1, 0, 1), (1, 0, -1, -1), (1, 1, 0, 1)]):
        w = np.zeros(4)
        w[k] = t
        u = D.mixer(w, p)
        np.testing.assert_array_equal(np.sign(u), signs)


@given(st.integers(0, 2**32 - 1))
def test_mixer_round_trips(seed):
    rng = np.random.default_rng(seed)
    p = PLANT.pack()
    w = rng.uniform(-1.5e6, 1.5e6, 4)
    u = np.array([rng.uniform(-120, 120), rng.uniform(-12, 12), rng.uniform(-12, 12), rng.uniform(-120, 120)])
    np.testing.assert_allclose(D.inverse_mixer(D.mixer(w, p), p), w, rtol=1e-10, atol=1e-6)
    np.testing.assert_allclose(D.mixer(D.inverse_mixer(u, p), p), u, rtol=1e-10, atol=1e-12)


def test_rotor_speeds_are_signed_square_roots():
    om, omega_t = D.rotor_speeds(np.array([4.0e4, -9.0e4, 1.6e5, -2.5e5]))
    np.testing.assert_allclose(om, [200.0, -300.0, 400.0, -500.0])
    assert omega_t == pytest.approx(-200.0 - 300.0 - 400.0 - 500.0)


# ---------------------------------------------------------------------------------------------
# Equations of motion, eq. (1)
# ---------------------------------------------------------------------------------------------
def accelerations_by_hand(x, u, d, omega_t, q: QuadParams) -> np.ndarray:
    _, phi, theta, _, vz, p, qq, r = x
    return np.array(
        [
            u[0] * math.cos(phi) * math.cos(theta) / q.m - q.g - q.kt * vz / q.m + d[0],
            (qq * r * (q.Iy - q.Iz) - q.Ir * qq * omega_t - q.kr * p + u[1]) / q.Ix + d[1],
            (p * r * (q.Iz - q.Ix) + q.Ir * p * omega_t - q.kr * qq + u[2]) / q.Iy + d[2],
            (p * qq * (q.Ix - q.Iy) - q.kr * r + u[3]) / q.Iz + d[3],
        ]
    )


@pytest.mark.parametrize("seed", range(5))
def test_accelerations_match_eq_1(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, 8)
    u = rng.uniform(-20, 20, 4)
    d = rng.uniform(-3, 3, 4)
    omega_t = float(rng.uniform(-500, 500))
    np.testing.assert_allclose(
        D.accelerations(x, u, d, omega_t, PLANT.pack()), accelerations_by_hand(x, u, d, omega_t, PLANT), rtol=1e-12
    )


def test_thrust_projects_through_the_tilt():
    phi, theta = math.pi / 3, math.pi / 4
    u = np.array([10.0, 0.0, 0.0, 0.0])
    acc = D.accelerations(state(phi=phi, theta=theta), u, ZERO4, 0.0, NOMINAL.pack())
    assert acc[0] == pytest.approx(10.0 * 0.5 * math.sqrt(0.5) / NOMINAL.m - NOMINAL.g)


# ---------------------------------------------------------------------------------------------
# Energy: with drag off and no torque, 0.5 * sum I_i rate_i^2 is conserved
# ---------------------------------------------------------------------------------------------
def rotational_power(x, params: QuadParams, omega_t: float, u: np.ndarray | None = None) -> float:
    """d/dt of 0.5 (Ix p^2 + Iy q^2 + Iz r^2) = sum_i I_i rate_i accel_i."""
    u = np.array([30.0, 0.0, 0.0, 0.0]) if u is None else u
    acc = D.accelerations(x, u, ZERO4, omega_t, params.pack())
    return float(np.dot(params.inertia * x[5:8], acc[1:4]))


@given(
    rates=rates,
    angles=st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2)),
    omega_t=st.floats(-3000.0, 3000.0),
    inertia=st.tuples(st.floats(0.5, 3.0), st.floats(0.5, 3.0), st.floats(0.5, 3.0)),
)
def test_gyroscopic_and_euler_terms_do_no_work(rates, angles, omega_t, inertia):
    params = QuadParams(Ix=inertia[0], Iy=inertia[1], Iz=inertia[2], kt=0.0, kr=0.0)
    x = state(phi=angles[0], theta=angles[1], vphi=rates[0], vtheta=rates[1], vpsi=rates[2])
    power = rotational_power(x, params, omega_t)
    # Each term is bounded by |I rate accel| ~ (sum |rate|)^3 * max I, plus the gyroscopic term.
    scale = 1.0 + float(np.sum(np.abs(rates))) ** 3 * max(inertia) + params.Ir * abs(omega_t) * float(np.sum(rates**2))
    assert abs(power) <= 1e-13 * scale


def test_energy_is_conserved_along_an_rk4_trajectory():
    params = QuadParams(kt=0.0, kr=0.0, Ix=1.0, Iy=1.5, Iz=2.5)
    p = params.pack()
    x = state(vphi=1.0, vtheta=-0.7, vpsi=0.4)
    u = np.array([params.hover_thrust, 0.0, 0.0, 0.0])

    def energy(y):
        return 0.5 * float(np.dot(params.inertia, y[5:8] ** 2))

    e0 = energy(x)
    for _ in range(2000):
        x = D.rk4_step(x, 1e-3, u, ZERO4, 300.0, p)
    assert energy(x) == pytest.approx(e0, rel=1e-9)
    # The motion really is coupled (the rates moved), so conservation is not trivial.
    assert abs(x[5] - 1.0) > 0.05


@given(rates=rates.filter(lambda r: float(np.sum(r**2)) > 1e-6), omega_t=st.floats(-3000.0, 3000.0))
def test_rotational_drag_dissipates(rates, omega_t):
    x = state(vphi=rates[0], vtheta=rates[1], vpsi=rates[2])
    power = rotational_power(x, NOMINAL, omega_t)
    assert power < 0.0
    # Exactly the drag power -kr |rate|^2 (the other terms cancel).
    assert power == pytest.approx(-NOMINAL.kr * float(np.sum(rates**2)), rel=1e-6, abs=1e-12)


def test_translational_drag_opposes_velocity():
    u = np.array([NOMINAL.hover_thrust, 0.0, 0.0, 0.0])
    up = D.accelerations(state(vz=2.0), u, ZERO4, 0.0, NOMINAL.pack())[0]
    down = D.accelerations(state(vz=-2.0), u, ZERO4, 0.0, NOMINAL.pack())[0]
    assert up == pytest.approx(-NOMINAL.kt * 2.0 / NOMINAL.m)
    assert down == pytest.approx(NOMINAL.kt * 2.0 / NOMINAL.m)


# ---------------------------------------------------------------------------------------------
# RK4
# ---------------------------------------------------------------------------------------------
X_RK = state(z=0.1, phi=0.3, theta=-0.2, psi=0.4, vz=0.5, vphi=1.0, vtheta=-0.8, vpsi=0.6)
U_RK = np.array([25.0, 0.5, -0.3, 0.2])
D_RK = np.array([0.1, 0.2, -0.1, 0.3])


def integrate(x, h, t_final, u=U_RK, d=D_RK, omega_t=50.0, params=PLANT):
    p = params.pack()
    n = round(t_final / h)
    assert n * h == pytest.approx(t_final)
    for _ in range(n):
        x = D.rk4_step(x, h, u, d, omega_t, p)
    return x


def test_rk4_is_fourth_order():
    t_final = 1.0
    reference = integrate(X_RK, 1e-4, t_final)
    errors = [float(np.max(np.abs(integrate(X_RK, h, t_final) - reference))) for h in (0.1, 0.05, 0.025)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (errors, ratios)


def test_rk4_matches_the_closed_form_of_the_z_channel():
    """Level, no rotation: zddot = a - c zdot, solved exactly."""
    q = PLANT
    u = np.array([30.0, 0.0, 0.0, 0.0])
    d = np.array([0.4, 0.0, 0.0, 0.0])
    c = q.kt / q.m
    a = u[0] / q.m - q.g + d[0]
    v0, t = -1.0, 2.0
    v_inf = a / c
    v = v_inf + (v0 - v_inf) * math.exp(-c * t)
    z = v_inf * t + (v0 - v_inf) * (1.0 - math.exp(-c * t)) / c
    x = integrate(state(vz=v0), 1e-3, t, u=u, d=d, omega_t=0.0)
    np.testing.assert_allclose(x[[0, 4]], [z, v], rtol=1e-10)
    np.testing.assert_array_equal(x[[1, 2, 3, 5, 6, 7]], 0.0)


def test_rk4_matches_the_closed_form_of_a_single_axis_spin():
    """Roll alone with constant torque: phiddot = (u2 - kr phidot) / Ix, solved exactly."""
    q = PLANT
    u = np.array([q.hover_thrust, 1.5, 0.0, 0.0])
    c = q.kr / q.Ix
    a = u[1] / q.Ix
    t = 1.0
    v_inf = a / c
    v = v_inf * (1.0 - math.exp(-c * t))
    phi = v_inf * t - v_inf * (1.0 - math.exp(-c * t)) / c
    x = integrate(np.zeros(8), 1e-3, t, u=u, d=ZERO4, omega_t=0.0)
    np.testing.assert_allclose(x[[1, 5]], [phi, v], rtol=1e-10)
    np.testing.assert_allclose(x[[2, 3, 6, 7]], 0.0, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# The batch kernel: serial and parallel builds are the same code
# ---------------------------------------------------------------------------------------------
def test_observe_reports_state_reference_and_errors():
    x = np.array([state(z=1.0, phi=0.2, vz=0.5, vpsi=-0.1)])
    ref_off = np.array([[0.5, 0.0, 0.0, 0.1]])
    ref_sin = np.zeros((1, 4, 1, 3))
    ref_sin[0, 1, 0] = (0.1, 2.0, 0.0)  # phi_d = 0.1 sin(2 t)
    ref_step = np.zeros((1, 4, 1, 3))
    ref_step[..., 1] = 1.0
    obs = np.zeros((1, D.OBS_DIM), dtype=np.float32)
    ebuf = np.zeros((1, D.EBUF_DIM))  # errors and the kernel's own columns (Omega_t at E_OMEGA_T)
    t = 0.3
    cfg = np.zeros((1, D.CFG_DIM))  # C_SENSE 0: the true state
    D.observe(x, np.array([t]), ref_off, ref_sin, ref_step, np.array([7.0]), obs, ebuf, np.zeros((1, 7)),
              np.zeros(1, np.uint64), cfg)  # fmt: skip
    r = np.array([0.5, 0.1 * math.sin(2 * t), 0.0, 0.1])
    rd = np.array([0.0, 0.2 * math.cos(2 * t), 0.0, 0.0])
    rdd = np.array([0.0, -0.4 * math.sin(2 * t), 0.0, 0.0])
    o = obs[0]
    np.testing.assert_allclose(o[D.O_Q : D.O_Q + 4], x[0, :4], rtol=1e-7)
    np.testing.assert_allclose(o[D.O_R : D.O_R + 4], r, rtol=1e-6)
    np.testing.assert_allclose(o[D.O_RD : D.O_RD + 4], rd, rtol=1e-6)
    np.testing.assert_allclose(o[D.O_RDD : D.O_RDD + 4], rdd, rtol=1e-6)
    np.testing.assert_allclose(ebuf[0, :4], x[0, :4] - r, rtol=1e-14)
    np.testing.assert_allclose(ebuf[0, 4:8], x[0, 4:] - rd, rtol=1e-14)
    assert o[D.O_OMEGA_T] == 7.0 and ebuf[0, D.E_OMEGA_T] == 7.0
    assert o[D.O_T] == pytest.approx(t)


def test_the_observation_layout_is_contiguous_and_its_fields_mean_what_they_say():
    from quad_ftc_gym.envs import QuadAttitudeFaultEnv

    starts = [f.start for f in D.OBS_LAYOUT]
    assert starts == [0, *np.cumsum([f.size for f in D.OBS_LAYOUT])[:-1]]
    assert D.OBS_DIM == sum(f.size for f in D.OBS_LAYOUT) == 30
    assert (D.OBS["e"].start, D.OBS["edot"].start, D.OBS["rddot"].start, D.OBS["t"].start) == (
        D.O_E,
        D.O_ED,
        D.O_RDD,
        D.O_T,
    )
    env = QuadAttitudeFaultEnv("paper-tracking")
    env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([0.1, 0.05, -0.05, 0.02], dtype=np.float32))
    o = obs.astype(np.float64)
    field = {f.name: o[f.slice] for f in D.OBS_LAYOUT}
    np.testing.assert_allclose(field["e"], field["q"] - field["r"], atol=1e-6)
    np.testing.assert_allclose(field["edot"], field["qdot"] - field["rdot"], atol=1e-5)
    np.testing.assert_allclose(field["q"], env.state[:4], rtol=1e-6)
    assert field["t"][0] == np.float32(info["t"])
    om = info["rotor_speed"]
    assert field["omega_t"][0] == pytest.approx(-om[0] + om[1] - om[2] + om[3], rel=1e-6)


def test_the_flat_step_entry_takes_the_bundles_fields_in_order():
    """``step_batch`` is the one flat entry (per step, from Python); its parameters are the
    bundles' fields in the documented order, so ``SimBatch`` (which passes the bundles' fields)
    and ``dynamics.advance`` (which unpacks them) cannot disagree with it silently."""
    import inspect

    params = list(inspect.signature(D._step_batch).parameters)
    expected = [*D.SimState._fields, "actions", "active", *D.Episode._fields, "dt", "nsub", *D.StepOut._fields]
    assert params == expected
    src = inspect.getsource(D._advance)
    unpacked = [f"st.{f}" for f in D.SimState._fields] + ["actions", "active"]
    unpacked += [f"ep.{f}" for f in D.Episode._fields] + ["dt", "nsub"] + [f"out.{f}" for f in D.StepOut._fields]
    assert " ".join(src.split()).count(", ".join(unpacked)) == 1  # one body, two copies (serial, parallel)
