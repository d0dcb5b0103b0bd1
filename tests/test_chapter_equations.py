"""The equations bgc derives from the chapter's bond graphs equal the chapter's own.

Each check is ``sympy.simplify(chapter - derived) == 0`` (or the same after substituting a mode
value), with the states of the bond graph (momenta p, displacements q) related to the chapter's
variables by their constitutive laws.  Typos of the chapter (listed in CASES.md) are corrected and
said so where they matter.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy

from bgc import ode
from bgc.expr import pulse, pwm, step, symbol
from bgc.pipeline import compile_file

ROOT = Path(__file__).resolve().parents[1]
t = symbol("t")


def S(*names: str):
    symbols = [symbol(n) for n in names]
    return symbols[0] if len(symbols) == 1 else symbols


@pytest.fixture(scope="module")
def systems():
    cache: dict[str, ode.OdeSystem] = {}

    def get(name: str) -> ode.OdeSystem:
        if name not in cache:
            cache[name] = compile_file(str(ROOT / "models" / f"{name}.bg"))
        return cache[name]

    return get


def unheld(system: ode.OdeSystem) -> dict:
    """Every held side at 0, where the generated code evaluates the discontinuous function itself:
    the equations as derived, before ``sign(v)`` and the like were held on their branch."""
    return {m.symbol: 0 for m in system.modes if m.branch}


def substituted(system: ode.OdeSystem) -> dict:
    full: dict = {}
    for item in system.steps:
        assert isinstance(item, ode.Assignment)
        if item.kind is not ode.AssignKind.INPUT:
            full[item.target] = item.rhs.xreplace(full)
    constants = {c.target: c.rhs for c in system.constants}
    return {k: v.xreplace(constants).xreplace(unheld(system)) for k, v in full.items()}


def rates(system: ode.OdeSystem) -> dict[str, sympy.Expr]:
    full = substituted(system)
    constants = {c.target: c.rhs for c in system.constants}
    return {s.name: d.rhs.xreplace(full).xreplace(constants).xreplace(unheld(system))
            for s, d in zip(system.states, system.derivatives, strict=True)}


def zero(expr) -> bool:
    return sympy.simplify(expr) == 0


def test_buck_converter_state_equations_12_47(systems):
    system = systems("buck_converter")
    d = rates(system)
    E, R_on, L, C, R, T, alpha = S("E", "R_on", "L", "C", "R", "T", "alpha")
    i_L, u_C = S("inductor.p") / L, S("capacitor.q") / C
    m = pwm(t, T, alpha)
    assert zero(d["inductor.p"] / L - (m * E - R_on * i_L - u_C) / L)  # 12.47a
    assert zero(d["capacitor.q"] / C - (i_L - u_C / R) / C)  # 12.47b


def test_shunt_motor_12_14(systems):
    system = systems("shunt_motor")
    d = rates(system)
    E, R_f, R_a, R_m, K, L_a, J_m, M_load, t_step = S("E", "R_f", "R_a", "R_m", "K", "L_a", "J_m", "M_load", "t_step")
    i_a, omega = S("armature_L.p") / L_a, S("flywheel.p") / J_m
    psi = K * E / R_f
    assert zero(d["armature_L.p"] / L_a - (E - psi * omega - R_a * i_a) / L_a)  # 12.14g
    assert zero(d["flywheel.p"] / J_m - (psi * i_a - R_m * omega + M_load * step(t - t_step)) / J_m)  # 12.14h


def test_three_tank_12_72(systems):
    system = systems("three_tank")
    d = rates(system)
    A_T, A_V, rho, g = S("A_T", "A_V", "rho", "g")
    C = A_T / (rho * g)  # C1 = C2 = C3 = A/(rho g), p = rho g h
    p1, p2, p3 = (S(f"T{i}.store.q") / C for i in (1, 2, 3))

    def Q(valve, dp):  # Bernoulli orifice: Q = c_d A sign(dp) sqrt(2 |dp| / rho), c_d = 1 in the chapter
        return S(f"{valve}.c_d") * A_V * sympy.sign(dp) * sympy.sqrt(2 / rho * sympy.Abs(dp))

    Q_s = d["T1.store.q"] + Q("V12", p1 - p2)  # the supply, whatever drives it
    assert zero(Q_s.xreplace({S("scenario"): 0}) - S("Q_s0") * step(t))  # uncontrolled step of Q_s
    assert zero(Q_s.xreplace({S("scenario"): 1}) - S("pump_lag.y"))  # controlled: the lag's output
    assert zero(d["T2.store.q"] / C - (Q("V12", p1 - p2) - Q("V23", p2 - p3)) / C)  # 12.72b
    p0 = S("p0")  # the environment pressure, 0 in the chapter
    assert zero(d["T3.store.q"] / C - (Q("V23", p2 - p3) - Q("V30", p3 - p0)) / C)  # 12.72c (C3, not C1: typo)


def test_heated_tank_12_86_and_12_88(systems):
    system = systems("heated_tank")
    d = rates(system)
    rho, c_p, A, k2, T_i, Q_dot, g = S("rho", "c_p", "A", "k2", "T_i", "Q_dot", "g")
    m, H = S("fluid.q"), S("heat.q")
    C_h = A / g  # CASES.md: the chapter prints A/rho; p = rho g h with m = rho A h gives A/g
    p = m / C_h
    m_i = S("mdot_i0") + (S("mdot_i1") - S("mdot_i0")) * step(t - S("t_step"))
    m_o = k2 * sympy.sqrt(p)
    T = H / (c_p * m)
    assert zero(d["fluid.q"] / C_h - (m_i - m_o) / C_h)  # 12.86, as dp/dt
    assert zero(d["heat.q"] - (c_p * m_i * T_i - c_p * m_o * T + Q_dot))  # 12.88 (before dividing by C_therm)


def test_unbalanced_rotor_12_7_12_12_12_13(systems):
    system = systems("unbalanced_rotor")
    d = rates(system)
    m1, m2, k, b, r, J, e, L_a, R_a, k_T, E, g = S("m1", "m2", "k", "b", "r", "J", "e", "L_a", "R_a", "k_T", "E", "g")
    phi = S("phi")
    dphi, y1, dy1, i_a = S("rotor.p") / J, S("spring.q"), S("bed.p") / m1, S("armature_L.p") / L_a
    ddphi, ddy1 = d["rotor.p"] / J, d["bed.p"] / m1
    M_m = k_T * i_a  # 12.13a
    # 12.7 with the centripetal term phi'^2 (CASES.md: the OCR dropped the dot)
    assert zero((m1 + m2) * ddy1 + b * dy1 + k * y1
                - m2 * e * (dphi**2 * sympy.cos(phi) + ddphi * sympy.sin(phi)) + (m1 + m2) * g)
    assert zero(M_m - ((J + m2 * e**2) * ddphi + r * dphi - m2 * e * (ddy1 + g) * sympy.sin(phi)))  # 12.12
    assert zero(E - (L_a * d["armature_L.p"] / L_a + R_a * i_a + k_T * dphi))  # 12.13b


def test_quarter_vehicle_12_42_and_constraint_force_12_43(systems):
    system = systems("quarter_vehicle")
    d = rates(system)
    full = substituted(system)
    m_w, r_w, k_w, r_c, k_c, F_s, m_c = S("m_w", "r_w", "k_w", "r_c", "k_c", "F_s", "m_c")
    b = S("b")
    v1, v2 = S("wheel.p") / m_w, S("chassis.p") / m_c
    tyre, strut = S("tyre_k.q"), S("strut_k.q")  # u - x1 and x1 - x2
    road = [item.rhs for item in system.steps if item.origin.element == "road"][0]  # u'
    assert zero(road - S("u1") / (S("t1") - S("t0")) * pulse(t, S("t0"), S("t1")))
    lam = full[S("stick.e")]
    slip = F_s * sympy.sign(v1 - v2)
    common = r_c * (v1 - v2) + k_c * strut
    wheel = r_w * (road - v1) + k_w * tyre - common
    # slip mode (b = 0): 12.42 with F_slip = F_s sign(v1 - v2) (eq. 12.44)
    assert zero(d["wheel.p"].xreplace({b: 0}) - (wheel - slip))
    assert zero(d["chassis.p"].xreplace({b: 0}) - (common + slip))
    # stick mode (b = 1): the constraint force holds the strut, 12.42 with lambda
    assert zero(d["wheel.p"].xreplace({b: 1}) - (wheel - lam))
    assert zero(d["chassis.p"].xreplace({b: 1}) - (common + lam))
    # 12.43, with r_w m_c/(m_w + m_c) in the last term (CASES.md: the chapter prints r_c)
    mu = m_c / (m_w + m_c)
    expected = -k_c * strut - r_c * (v1 - v2) + k_w * mu * tyre - r_w * mu * (v1 - road)
    assert zero(lam - expected)


def test_clutch_12_35_and_12_39_12_40(systems):
    system = systems("clutch")
    d = rates(system)
    full = substituted(system)
    M1, M2, J1, J2, b = S("M1", "M2", "J1", "J2", "b")
    M_R = S("k") * S("F_c")
    # slip (b = 1): 12.35, each disk with the friction moment
    p1, p2 = (s.name for s in system.states)
    assert zero(d[p1].xreplace({b: 1}) - (M1 - M_R))
    assert zero(d[p2].xreplace({b: 1}) - (M_R - M2))
    # stuck (b = 0): 12.39 with the moment of 12.40, and the constraint w1 = w2 kept
    M = full[S("stick.e")]
    assert zero(M - (J2 / (J1 + J2) * M1 + J1 / (J1 + J2) * M2))
    assert zero(d[p1].xreplace({b: 0}) - (M1 - M))
    assert zero(d[p2].xreplace({b: 0}) - (M - M2))


def test_inverted_pendulum_12_3_and_12_4(systems):
    system = systems("inverted_pendulum")
    d = rates(system)
    M, m, l, b, g, J, F = S("M", "m", "l", "b", "g", "J", "F")
    J = {c.target: c.rhs for c in system.constants}.get(J, J)  # J = m (2 l)^2 / 12 (CASES.md: inferred)
    phi, dphi, dx1 = S("phi"), S("af_phi.f"), S("af_x1.f")
    ddphi, ddx1 = d["af_phi.f"], d["af_x1.f"]
    assert zero((J + m * l**2) * ddphi - m * l * ddx1 * sympy.sin(phi) + m * g * l * sympy.cos(phi))  # 12.3
    assert zero(F - b * dx1 - ((M + m) * ddx1 - m * l * ddphi * sympy.sin(phi)
                               - m * l * dphi**2 * sympy.cos(phi)))  # 12.4


def test_manipulator_12_64_and_12_67(systems):
    system = systems("manipulator")
    d = rates(system)
    J_y1, J_x2, J_y2, J_z2, m2, l2, R1, R2, tau1, tau2, g = S(
        "J_y1", "J_x2", "J_y2", "J_z2", "m2", "l2", "R1", "R2", "tau1", "tau2", "g")
    th2 = S("theta2")
    w1, w2 = S("af_theta1.f"), S("af_theta2.f")
    a1, a2 = d["af_theta1.f"], d["af_theta2.f"]
    s, c = sympy.sin(th2), sympy.cos(th2)
    assert zero(tau2 - (R2 * w2 + J_z2 * a2 - (J_x2 - J_y2) * s * c * w1**2 + m2 * g * l2 * c))  # 12.64
    assert zero(tau1 - (R1 * w1 + (J_y1 + J_x2 * s**2 + J_y2 * c**2) * a1
                        + 2 * (J_x2 - J_y2) * s * c * w1 * w2))  # 12.67
