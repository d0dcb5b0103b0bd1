"""The equation stage: derived equations equal the chapter's own and hand-derived ones.

Symbolic checks use ``sympy.simplify(expected - derived) == 0``; numeric checks compare at random
states with a relative tolerance of 1e-12 (both sides are evaluated in 30-digit arithmetic, so
the tolerance only has to absorb the final rounding to double).
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest
import sympy

from bgc import ode
from bgc.expr import step, symbol
from bgc.pipeline import compile_file
from bgc.reference import environment, evaluate

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "tests" / "models"


def S(name: str) -> sympy.Symbol:
    return symbol(name)


def unheld(system: ode.OdeSystem) -> dict:
    """Every held side at 0, where the generated code evaluates the discontinuous function itself:
    the equations as derived, before ``sign(v)`` and the like were held on their branch."""
    return {m.symbol: 0 for m in system.modes if m.branch}


def full(system: ode.OdeSystem) -> dict[sympy.Symbol, sympy.Expr]:
    """Every step target in terms of states, parameters, inputs, modes and t."""
    result: dict[sympy.Symbol, sympy.Expr] = {}
    for s in system.steps:
        assert isinstance(s, ode.Assignment)
        if s.kind is not ode.AssignKind.INPUT:
            result[s.target] = s.rhs.xreplace(result)
    return {k: v.xreplace(unheld(system)) for k, v in result.items()}


def derivative(system: ode.OdeSystem, state: str) -> sympy.Expr:
    index = [s.name for s in system.states].index(state)
    return system.derivatives[index].rhs.xreplace(full(system)).xreplace(unheld(system))


def zero(expr: sympy.Expr) -> bool:
    return sympy.simplify(expr) == 0


def test_shunt_motor_equals_chapter_12_14():
    system = compile_file(str(ROOT / "models" / "shunt_motor.bg"))
    E, R_f, R_a, R_m, K, L_a, J_m, M_load, t_step = map(
        S, ["E", "R_f", "R_a", "R_m", "K", "L_a", "J_m", "M_load", "t_step"])
    p_a, p_j = S("armature_L.p"), S("flywheel.p")
    i_a, omega = p_a / L_a, p_j / J_m
    i_f = E / R_f  # 12.14a
    psi = K * i_f  # 12.14d
    u_R, M_R, u_a, M = R_a * i_a, R_m * omega, psi * omega, psi * i_a  # 12.14b, c, e, f
    di_a = (E - u_a - u_R) / L_a  # 12.14g
    domega = (M - M_R + M_load * step(S("t") - t_step)) / J_m  # 12.14h
    assert [s.name for s in system.states] == ["armature_L.p", "flywheel.p"]
    assert zero(derivative(system, "armature_L.p") - L_a * di_a)
    assert zero(derivative(system, "flywheel.p") - J_m * domega)


def test_pendulum_lagrange_form_equals_chapter_12_3_and_12_4():
    system = compile_file(str(MODELS / "pendulum_lagrange.bg"))
    M, m, l, b, g, J, F = map(S, ["M", "m", "l", "b", "g", "J", "F"])
    phi, dphi, dx1 = S("phi"), S("s_phi.f"), S("s_x1.f")
    names = [s.name for s in system.states]
    assert names == ["phi", "x1", "s_phi.f", "s_x1.f"]
    ddphi, ddx1 = derivative(system, "s_phi.f"), derivative(system, "s_x1.f")
    eq_12_3 = (J + m * l**2) * ddphi - m * l * ddx1 * sympy.sin(phi) + m * g * l * sympy.cos(phi)
    eq_12_4 = (M + m) * ddx1 - m * l * ddphi * sympy.sin(phi) - m * l * dphi**2 * sympy.cos(phi) - (F - b * dx1)
    assert zero(eq_12_3)
    assert zero(eq_12_4)
    assert any("generalised velocity" in d for d in system.decisions)
    assert sum("derivative causality" in d for d in system.decisions) >= 4


def test_clutch_slip_mode_equals_12_35_and_stuck_moment_equals_12_40():
    system = compile_file(str(MODELS / "clutch_switched.bg"))
    M1, M2, J1, J2, F_c, k, b = map(S, ["M1", "M2", "J1", "J2", "F_c", "k", "b"])
    w1, w2 = S("disk1.p") / J1, S("disk2.p") / J2
    M_R = k * F_c * sympy.sign(w1 - w2)
    d1, d2 = derivative(system, "disk1.p"), derivative(system, "disk2.p")
    assert zero(d1.xreplace({b: 1}) - (M1 - M_R))  # 12.35a (times J1)
    assert zero(d2.xreplace({b: 1}) - (M_R - M2))  # 12.35b (times J2)
    moment = full(system)[S("stick.e")]
    assert zero(moment - (J2 / (J1 + J2) * M1 + J1 / (J1 + J2) * M2))  # 12.40
    # stuck (b = 0): both disks accelerate alike, 12.39 with the constraint kept
    assert zero(d1.xreplace({b: 0}) / J1 - d2.xreplace({b: 0}) / J2)
    assert any("index reduction" in d for d in system.decisions)


def test_residual_sinks_give_fault_signature():
    """The residual flows of the coupled faultless/faulty tanks: f1 = leak when pressures agree."""
    system = compile_file(str(MODELS / "residual_sinks.bg"))
    values = full(system)
    same = {S("tc1.q"): S("c1.q"), S("tc2.q"): S("c2.q")}
    assert zero(values[S("r1.f")].xreplace(same) - S("leak"))
    assert zero(values[S("r2.f")].xreplace(same))


def _random_state(system: ode.OdeSystem, rng: random.Random) -> list[float]:
    return [rng.uniform(-2.0, 2.0) for _ in system.states]


def test_rlc_matches_hand_derived_ode_at_random_states():
    system = compile_file(str(MODELS / "rlc.bg"))
    rng = random.Random(4)
    for _ in range(5):
        x = _random_state(system, rng)
        p = {"U": rng.uniform(1, 20), "R1": rng.uniform(0.5, 5), "L": rng.uniform(0.1, 2),
             "C": rng.uniform(1e-3, 1e-1), "R2": rng.uniform(10, 100)}
        t = rng.uniform(0.2, 1.0)  # the source is on
        derivatives, outputs = evaluate(system, t, x, p)
        p_L, q_C = x[[s.name for s in system.states].index("coil.p")], x[[s.name for s in system.states].index("cap.q")]
        i_L, u_C = p_L / p["L"], q_C / p["C"]
        expected = {"coil.p": p["U"] - p["R1"] * i_L - u_C, "cap.q": i_L - u_C / p["R2"]}
        for s, value in zip(system.states, derivatives, strict=True):
            assert value == pytest.approx(expected[s.name], rel=1e-12, abs=1e-12)
        assert outputs["u_C"] == pytest.approx(u_C, rel=1e-12)


def test_two_mass_oscillator_matches_hand_derived_ode_at_random_states():
    system = compile_file(str(MODELS / "two_mass.bg"))
    rng = random.Random(7)
    p = {"m1": 1.0, "m2": 2.0, "k1": 100.0, "k2": 50.0, "d": 3.0, "F0": 5.0}
    names = [s.name for s in system.states]
    for _ in range(5):
        x = _random_state(system, rng)
        v = dict(zip(names, x, strict=True))
        v1, v2 = v["mass1.p"] / p["m1"], v["mass2.p"] / p["m2"]
        # spring1 between the wall (fixed) and mass 1: q1 = -x1; spring2 stretched by x1 - x2
        f_spring1 = p["k1"] * v["spring1.q"]
        f_coupling = p["k2"] * v["spring2.q"] + p["d"] * (v1 - v2)
        expected = {"mass1.p": f_spring1 - f_coupling, "mass2.p": p["F0"] + f_coupling,
                    "spring1.q": -v1, "spring2.q": v1 - v2}
        derivatives, _ = evaluate(system, 0.0, x, p)
        for name, value in zip(names, derivatives, strict=True):
            assert value == pytest.approx(expected[name], rel=1e-12, abs=1e-12)


def test_jacobian_matches_differentiated_right_hand_side():
    system = compile_file(str(MODELS / "two_mass.bg"))
    rng = random.Random(1)
    x = _random_state(system, rng)
    env = environment(system, 0.0, x)
    dense = {(i, j): float(e.xreplace(env)) for i, j, e in system.jacobian}
    h = 1e-6
    for j in range(len(x)):
        plus, minus = list(x), list(x)
        plus[j] += h
        minus[j] -= h
        fp, _ = evaluate(system, 0.0, plus)
        fm, _ = evaluate(system, 0.0, minus)
        for i in range(len(x)):
            # the system is linear, so central differences are exact up to rounding
            assert dense.get((i, j), 0.0) == pytest.approx((fp[i] - fm[i]) / (2 * h), rel=1e-7, abs=1e-7)
