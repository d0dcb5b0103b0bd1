"""Hand-built OdeSystems for the code-generation tests (no test functions here).

Each builder returns the system the equations stage would produce for a small bond graph, with
readable flat names (dotted hierarchical names, bond variables, ``der(...)``) so that naming,
printing and both targets are exercised without depending on the front end.  The determinism
test imports this module in subprocesses, so it must build everything from scratch.
"""

from __future__ import annotations

import sympy

from bgc.ir import Trigger
from bgc.ode import (
    Action,
    AssignKind,
    Assignment,
    Event,
    Input,
    LinearBlock,
    Mode,
    NewtonBlock,
    OdeSystem,
    Origin,
    Parameter,
    State,
    derivative_symbol,
)

SYSTEMS = ("rlc", "rlc_numeric_jacobian", "tanks", "cart_pendulum", "newton_loop", "bouncing")
SHA = "0" * 64


def S(name: str) -> sympy.Symbol:
    return sympy.Symbol(name, real=True)


def build(name: str) -> OdeSystem:
    """The system called ``name`` (one of SYSTEMS)."""
    return globals()[name]()


# ---- helpers --------------------------------------------------------------------------------


def _state(name, unit, description, initial=0):
    return State(name, S(name), unit, description, sympy.sympify(initial))


def _param(name, value, unit=None, description=""):
    return Parameter(name, S(name), float(value), unit, description)


def _assign(target, rhs, text, kind=AssignKind.ALGEBRAIC, **extra):
    return Assignment(S(target) if isinstance(target, str) else target, sympy.sympify(rhs), Origin(text), kind, **extra)


def _der(state, rhs, text):
    return _assign(derivative_symbol(state), rhs, text, AssignKind.DERIVATIVE)


def _output(name, rhs, unit=None, description=""):
    return _assign(name, rhs, f"output {name}", AssignKind.OUTPUT, unit=unit, description=description)


def substituted(system: OdeSystem, expr: sympy.Expr) -> sympy.Expr:
    """``expr`` with every (plain assignment) step and constant substituted, in states and parameters."""
    for step in reversed(system.steps):
        expr = expr.xreplace({step.target: step.rhs})
    for const in reversed(system.constants):
        expr = expr.xreplace({const.target: const.rhs})
    return expr


def symbolic_jacobian(system: OdeSystem) -> tuple:
    """The sparse analytic Jacobian of a system whose steps are all plain assignments."""
    entries = []
    for i, d in enumerate(system.derivatives):
        rhs = substituted(system, d.rhs)
        for j, s in enumerate(system.states):
            entry = sympy.diff(rhs, s.symbol)
            # d sign(u)/dx stays unevaluated when sympy cannot prove u real (1/A may be infinite);
            # it is 2 DiracDelta(u) du/dx, zero almost everywhere like the DiracDelta bgc prints as 0
            entry = entry.replace(lambda e: isinstance(e, sympy.Derivative) and isinstance(e.expr, sympy.sign),
                                  lambda e: sympy.S.Zero)
            if entry != 0:
                entries.append((i, j, entry))
    return tuple(entries)


def _system(name, states, parameters, steps, derivatives, outputs, **rest):
    fields = dict(name=name, description=f"test system {name}", source_path=f"tests/{name}.bg", source_sha256=SHA,
                  states=tuple(states), parameters=tuple(parameters), inputs=(), modes=(), constants=(),
                  steps=tuple(steps), derivatives=tuple(derivatives), outputs=tuple(outputs), jacobian=None,
                  events=(), time_events=(), decisions=())
    fields.update(rest)
    return OdeSystem(**fields)


# ---- the systems ----------------------------------------------------------------------------


def rlc(with_jacobian: bool = True) -> OdeSystem:
    """Series RLC driven by a constant voltage V: L q'' + R q' + q / C = V."""
    q, p = S("C1.q"), S("L1.p")
    system = _system(
        "rlc",
        [_state("C1.q", "C", "q of C element 'C1'"), _state("L1.p", "V*s", "p of I element 'L1'")],
        [_param("V", 10, "V", "source voltage"), _param("R", 1, "Ohm", "resistance"),
         _param("L", 0.5, "H", "inductance"), _param("C", 0.02, "F", "capacitance")],
        [_assign("b1.e", S("V"), "Se source: e1 = V"),
         _assign("b2.f", p / S("L"), "I L1: f2 = p / L"),
         _assign("b3.e", S("C1.elastance") * q, "C C1: e3 = q / C"),
         _assign("b4.e", S("R") * S("b2.f"), "R R1: e4 = R * f4"),
         _assign("b5.e", S("b1.e") - S("b3.e") - S("b4.e"), "1-junction j1: e2 = e1 - e3 - e4")],
        [_der("C1.q", S("b2.f"), "C C1: der(q) = f3"), _der("L1.p", S("b5.e"), "I L1: der(p) = e2")],
        [_output("i", S("b2.f"), "A", "loop current"), _output("u_C", S("b3.e"), "V", "capacitor voltage"),
         _output("energy", q**2 / (2 * S("C")) + p**2 / (2 * S("L")), "J", "stored energy")],
        constants=(_assign("C1.elastance", 1 / S("C"), "C C1: elastance 1/C", AssignKind.CONSTANT, unit="1/F"),),
    )
    if with_jacobian:
        system = _replace(system, jacobian=symbolic_jacobian(system))
    return system


def rlc_numeric_jacobian() -> OdeSystem:
    """The RLC circuit without an analytic Jacobian: generated code falls back to differences."""
    return _replace(rlc(with_jacobian=False), name="rlc_numeric_jacobian")


def tanks() -> OdeSystem:
    """Two tanks in series (hierarchical names), turbulent valves: sign, sqrt, abs, Max."""
    q1, q2 = S("tank1.C1.q"), S("tank2.C1.q")
    system = _system(
        "tanks",
        [_state("tank1.C1.q", "m^3", "q of C element 'tank1.C1'", S("V0")),
         _state("tank2.C1.q", "m^3", "q of C element 'tank2.C1'",  # half the level of tank 1
                S("V0") * S("tank1.C1.k") / (2 * S("tank2.C1.k")))],
        [_param("A1", 2.0, "m^2", "area of tank 1"), _param("A2", 1.5, "m^2", "area of tank 2"),
         _param("k_v", 0.03, None, "valve coefficient"), _param("Q_in", 0.05, "m^3/s", "inflow"),
         _param("rho_g", 9810.0, "Pa/m", "rho g"), _param("V0", 1.0, "m^3", "initial volume")],
        [_assign("b1.e", S("tank1.C1.k") * q1, "C tank1.C1: e1 = q * rho_g / A1"),
         _assign("b2.e", S("tank2.C1.k") * q2, "C tank2.C1: e2 = q * rho_g / A2"),
         _assign("b3.e", S("b1.e") - S("b2.e"), "1-junction j12: e3 = e1 - e2"),
         _assign("b3.f", S("k_v") * sympy.sign(S("b3.e")) * sympy.sqrt(sympy.Abs(S("b3.e"))),
                 "R valve12: f = k_v sign(e) sqrt(|e|)"),
         _assign("b4.f", S("k_v") * sympy.sqrt(sympy.Max(S("b2.e"), 0)), "R outlet: f = k_v sqrt(max(e, 0))")],
        [_der("tank1.C1.q", S("Q_in") - S("b3.f"), "0-junction tank1.j0: der(q1) = Q_in - f3"),
         _der("tank2.C1.q", S("b3.f") - S("b4.f"), "0-junction tank2.j0: der(q2) = f3 - f4")],
        [_output("h1", q1 / S("A1"), "m", "level 1"), _output("h2", q2 / S("A2"), "m", "level 2")],
        constants=(_assign("tank1.C1.k", S("rho_g") / S("A1"), "C tank1.C1: rho_g / A1", AssignKind.CONSTANT),
                   _assign("tank2.C1.k", S("rho_g") / S("A2"), "C tank2.C1: rho_g / A2", AssignKind.CONSTANT)),
    )
    return _replace(system, jacobian=symbolic_jacobian(system))


def cart_pendulum() -> OdeSystem:
    """Cart with a pendulum: accelerations from a 2x2 configuration-dependent mass matrix."""
    x, phi, v, w = S("cart.x"), S("pend.phi"), S("cart.v"), S("pend.w")
    m1, m2, l, J, g, k, F = (S(n) for n in ("m1", "m2", "l", "J", "g", "k", "F"))
    matrix = ((m1 + m2, m2 * l * sympy.cos(phi)), (m2 * l * sympy.cos(phi), m2 * l**2 + J))
    rhs = (F - k * x + m2 * l * sympy.sin(phi) * w**2, -m2 * g * l * sympy.sin(phi))
    acc = (derivative_symbol("cart.v"), derivative_symbol("pend.w"))
    block = LinearBlock(acc, matrix, rhs, Origin("mass matrix of cart and pendulum (derivative causality)"))
    system = _system(
        "cart_pendulum",
        [_state("cart.x", "m", "cart position"), _state("pend.phi", "rad", "pendulum angle", S("phi0")),
         _state("cart.v", "m/s", "cart velocity"), _state("pend.w", "rad/s", "pendulum rate")],
        [_param("m1", 0.74, "kg"), _param("m2", 0.21, "kg"), _param("l", 0.305, "m"),
         _param("J", 0.0065, "kg*m^2"), _param("g", 9.81, "m/s^2"), _param("k", 3.0, "N/m", "spring"),
         _param("F", 0.5, "N", "force"), _param("phi0", 0.3, "rad", "initial angle")],
        [block],
        [_der("cart.x", v, "cart: der(x) = v"), _der("pend.phi", w, "pendulum: der(phi) = w"),
         _der("cart.v", acc[0], "cart: der(v) from the mass matrix"),
         _der("pend.w", acc[1], "pendulum: der(w) from the mass matrix")],
        [_output("kinetic", (m1 + m2) * v**2 / 2 + m2 * l * sympy.cos(phi) * v * w + (m2 * l**2 + J) * w**2 / 2,
                 "J")],
    )
    solution = sympy.Matrix(matrix).LUsolve(sympy.Matrix(rhs))
    full = [v, w, solution[0], solution[1]]
    states = [x, phi, v, w]
    entries = tuple((i, j, sympy.diff(full[i], states[j])) for i in range(4) for j in range(4)
                    if sympy.diff(full[i], states[j]) != 0)
    return _replace(system, jacobian=entries)


def newton_loop() -> OdeSystem:
    """An algebraic loop solved by Newton: z1 + a z2^3 = x1, z2 - tanh(b z1) = x2."""
    x1, x2, z1, z2, a, b = (S(n) for n in ("x1", "x2", "loop.z1", "loop.z2", "a", "b"))
    residuals = (z1 + a * z2**3 - x1, z2 - sympy.tanh(b * z1) - x2)
    jac = tuple(tuple(sympy.diff(r, z) for z in (z1, z2)) for r in residuals)
    block = NewtonBlock((z1, z2), residuals, jac, (x1, x2), Origin("algebraic loop between R1 and R2"))
    system = _system(
        "newton_loop",
        [_state("x1", None, "declared: der(x1)", 1), _state("x2", None, "declared: der(x2)", -0.5)],
        [_param("a", 0.4), _param("b", 1.3)],
        [block],
        [_der("x1", -z1, "der(x1) = -z1"), _der("x2", z1 - 2 * z2, "der(x2) = z1 - 2 z2")],
        [_output("z1", z1), _output("z2", z2)],
    )
    # implicit function theorem: dz/dx = (d residual / dz)^-1 because d residual / dx = -I
    dz = sympy.Matrix(jac).inv()
    full = sympy.Matrix([-dz[0, :], dz[0, :] - 2 * dz[1, :]])
    entries = tuple((i, j, full[i, j]) for i in range(2) for j in range(2))
    return _replace(system, jacobian=entries)


def bouncing() -> OdeSystem:
    """A ball bouncing under a PWM-switched force: modes, events, Piecewise, step, pwm, pulse..."""
    from bgc.expr import limit, pulse, pwm, ramp, step

    t, h, v = S("t"), S("ball.h"), S("ball.v")
    stuck, bounces = S("stuck"), S("bounces")
    g, e, F, T, duty, t_on, m, c = (S(n) for n in ("g", "e", "F", "T", "duty", "t_on", "m", "c"))
    system = _system(
        "bouncing",
        [_state("ball.h", "m", "height", S("h0")), _state("ball.v", "m/s", "velocity")],
        [_param("g", 9.81, "m/s^2"), _param("e", 0.8, None, "restitution"), _param("F", 3.0, "N"),
         _param("T", 0.25, "s", "pwm period"), _param("duty", 0.3), _param("t_on", 0.5, "s"),
         _param("m", 0.5, "kg"), _param("c", 0.05, "N*s/m", "drag"), _param("h0", 2.0, "m"),
         _param("t_stop", 3.0, "s"), _param("h_mark", 1.0, "m")],
        [_assign("force", F * pwm(t, T, duty) * step(t - t_on), "MSe push: e = F pwm(T, duty) step(t - t_on)"),
         _assign("drag", sympy.Piecewise((c * v, v > 0), (2 * c * v, True)), "R air: e = c v (2 c v falling)"),
         _assign("acc", sympy.Piecewise((0, sympy.Eq(stuck, 1)), ((S("force") + S("wind") - S("drag")) / m - g, True)),
                 "I ball: der(v) = (force + wind - drag) / m - g unless stuck")],
        [_der("ball.h", sympy.Piecewise((0, sympy.Eq(stuck, 1)), (v, True)), "ball: der(h) = v unless stuck"),
         _der("ball.v", S("acc"), "ball: der(v) = acc")],
        [_output("energy", m * g * h + m * v**2 / 2, "J"), _output("force_out", S("force"), "N"),
         _output("window", pulse(t, t_on, S("t_stop"))), _output("ramp_out", ramp(t - t_on)),
         _output("v_limited", limit(v, -1, 1), "m/s"), _output("hits", bounces)],
        inputs=(Input("wind", S("wind"), sympy.Rational(1, 10) * sympy.sin(3 * t), "N", "wind force"),),
        modes=(Mode("stuck", stuck, 0.0, "1 once the ball is held"), Mode("bounces", bounces, 0.0, "bounce count")),
        events=(
            Event(Trigger.FALLING, h, sympy.Eq(stuck, 0),
                  (Action(v, -e * v, True), Action(bounces, bounces + 1, False)), Origin("when falling(ball.h)")),
            Event(Trigger.AT, S("t_stop"), None,
                  (Action(stuck, sympy.Integer(1), False), Action(v, sympy.Integer(0), True)),
                  Origin("when at(t_stop)")),
            Event(Trigger.CROSSING, h - S("h_mark"), sympy.Gt(bounces, 2), (),
                  Origin("when crossing(ball.h - h_mark)")),
        ),
        time_events=(t_on,),
        periodic_events=((T, sympy.Integer(0)), (T, duty * T)),
    )
    return _replace(system, jacobian=symbolic_jacobian(system))


def _replace(system: OdeSystem, **changes) -> OdeSystem:
    from dataclasses import replace

    return replace(system, **changes)
