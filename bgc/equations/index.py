"""Index reduction: derivative causality and constraint sinks made explicit."""

from __future__ import annotations

import sympy

from .. import ir, ode
from ..diagnostics import BgcError, Diagnostic
from ..elaborate import describe
from ..expr import TIME_SYMBOL, limit, pulse, pwm, ramp, step, symbol
from .model import MAX_INDEX, SYMBOLIC_SOLVE_LIMIT, Build, Constraint, Equation, short
from .tearing import affine_residuals, tear

# ---- derivative causality and constraints ---------------------------------------------------


class Reducer:
    """Index reduction: makes derivative-causality storage and constraints explicit."""

    def __init__(self, build: Build, steps: list[ode.Step], model: ir.Model):
        self.build = build
        self.model = model
        self.full: dict[sympy.Symbol, sympy.Expr] = {}
        for item in steps:
            if not isinstance(item, ode.Assignment):
                raise BgcError([Diagnostic(
                    "a nonlinear algebraic loop together with derivative causality or a constraint "
                    "is not supported", None)])
            if item.kind is not ode.AssignKind.INPUT:  # inputs stay symbols: analyses drive them
                self.full[item.target] = item.rhs.xreplace(self.full)
        self.state_derivatives = {s: eq.rhs.xreplace(self.full) for s, eq in build.derivatives.items()}
        self.inputs = {symbol(i.name): i for i in model.inputs}
        self.input_rates: dict[sympy.Symbol, Equation] = {}  # der(u) of an input u -> its default

    def _input_rate(self, u: sympy.Symbol) -> sympy.Symbol:
        """The rate of a top-level input, needed when an input is differentiated: ``der(u)``, an
        input of its own whose default is the time derivative of ``u``'s default."""
        rate = self.input_rates.get(u)
        if rate is None:
            declared = self.inputs[u]
            default = declared.default.value if declared.default is not None else sympy.Integer(0)
            value = drop_deltas(sympy.diff(default.xreplace(self.build.aliases), TIME_SYMBOL))
            rate = self.input_rates[u] = Equation(symbol(f"der({u})"), value, ode.Origin(
                f"input der({u}): the rate of input {u}, by default d/dt of its default = {short(value)}"),
                ode.AssignKind.INPUT)
            self.build.decisions.append(
                f"the rate of input {u} is needed (derivative causality or a differentiated constraint): "
                f"it is the input der({u}), by default the time derivative of {u}'s default, {short(value)}")
        return rate.target

    def time_derivative(self, expr: sympy.Expr, velocity: dict[sympy.Symbol, sympy.Symbol]) -> sympy.Expr:
        """d/dt of ``expr`` by the chain rule through the states, the velocities and t."""
        result = sympy.diff(expr, TIME_SYMBOL)
        for state in sorted(expr.free_symbols & self.state_derivatives.keys(), key=str):
            result += sympy.diff(expr, state) * self.state_derivatives[state]
        for v in sorted(expr.free_symbols & velocity.keys(), key=str):
            result += sympy.diff(expr, v) * velocity[v]
        for u in sorted(expr.free_symbols & self.inputs.keys(), key=str):
            result += sympy.diff(expr, u) * self._input_rate(u)
        return drop_deltas(result)

    def run(self) -> tuple[list[Equation], list[ode.State]]:
        b = self.build
        lambdas = [c.unknown for c in b.constraints]
        dependent = {p: self.full[q] for p, q in b.dependent.items()}
        promoted = sorted({lam for lam in lambdas for q in dependent.values() if q.has(lam)}, key=str)
        velocity = {lam: symbol(f"rate({lam})") for lam in promoted}
        new_states = [self._velocity_state(lam) for lam in promoted]
        unknowns = list(b.dependent) + [velocity[lam] for lam in promoted] + [u for u in lambdas if u not in velocity]
        equations = [sympy.Eq(p, self.time_derivative(q, velocity)) for p, q in dependent.items()]
        switched: list[tuple[sympy.Symbol, dict, int]] = []  # force, active mode, its equation's row
        for constraint in b.constraints:
            residual, active = self._active_mode(constraint)
            equations.append(sympy.Eq(self._reduced(constraint, residual, unknowns, velocity), 0))
            if active:
                switched.append((constraint.unknown, active, len(equations) - 1))
        if not switched:
            return self._solve(equations, unknowns, promoted, velocity), new_states
        return self._solve_switched(equations, unknowns, promoted, velocity, switched), new_states

    def _active_mode(self, constraint: Constraint) -> tuple[sympy.Expr, dict]:
        """Split a mode factor off a constraint: ``(1 - b) * (w1 - w2) = 0`` holds in the mode
        b = 0 only, so its force is derived in that mode (a switch modulus takes the values 0, 1)."""
        residual = constraint.residual.xreplace(self.full)
        modes = {symbol(m.name) for m in self.model.modes}
        if not residual.free_symbols & modes:
            return residual, {}
        factors = sympy.factor(residual).as_ordered_factors()
        switch = [f for f in factors if f.free_symbols and f.free_symbols <= modes]
        if not switch:
            return residual, {}
        active: dict[sympy.Symbol, sympy.Expr] = {}
        for factor in switch:
            mode = sorted(factor.free_symbols, key=str)[0]
            holds = [v for v in (sympy.Integer(0), sympy.Integer(1)) if factor.xreplace({mode: v}) != 0]
            if len(holds) == 1:
                active[mode] = holds[0]
        what = describe(constraint.element.kind, constraint.element.name)
        where = ", ".join(f"{m} = {v}" for m, v in sorted(active.items(), key=lambda kv: str(kv[0])))
        self.build.decisions.append(f"the constraint of {what} is switched by a mode: its force "
                                    f"{constraint.unknown} is derived in the mode where it holds ({where})")
        return sympy.Mul(*[f for f in factors if f not in switch]), active

    def _solve_switched(self, equations, unknowns, promoted, velocity, switched) -> list[Equation]:
        """Forces of mode-switched constraints from their active mode, then the rest with them known."""
        result: list[Equation] = []
        for force, active, _ in switched:
            active_equations = [sympy.Eq(e.lhs.xreplace(active), e.rhs.xreplace(active)) for e in equations]
            matrix, rhs = sympy.linear_eq_to_matrix([e.lhs - e.rhs for e in active_equations], unknowns)
            solution = _solve_linear(matrix, rhs)
            value = solution[unknowns.index(force)]
            result.append(Equation(force, value, ode.Origin(f"constraint force {force}, derived in its active mode")))
        forces, rows = {force for force, _, _ in switched}, {row for _, _, row in switched}
        rest = [e for i, e in enumerate(equations) if i not in rows]
        result += self._solve(rest, [u for u in unknowns if u not in forces], promoted, velocity)
        return result

    def _velocity_state(self, lam: sympy.Symbol) -> ode.State:
        sink = next(c.element for c in self.build.constraints if c.unknown == lam)
        self.build.decisions.append(
            f"the flow {lam} imposed by {describe(sink.kind, sink.name)} drives storage elements in derivative "
            f"causality: it is a generalised velocity and becomes a state")
        return ode.State(str(lam), lam, None, f"generalised velocity imposed by {describe(sink.kind, sink.name)}",
                         sympy.Integer(0))

    def _reduced(self, constraint: Constraint, g: sympy.Expr, unknowns, velocity) -> sympy.Expr:
        """Differentiate the constraint until one of the unknowns appears (index reduction)."""
        what = describe(constraint.element.kind, constraint.element.name)
        for order in range(MAX_INDEX):
            if g.has(*unknowns):
                if order:
                    self.build.decisions.append(
                        f"constraint of {what} ({short(constraint.residual)} = 0) differentiated {order} "
                        f"time{'s' if order > 1 else ''} (index reduction) to determine {constraint.unknown}")
                return g
            g = self.time_derivative(g, velocity)
        raise BgcError([Diagnostic(f"the constraint of {what} does not determine {constraint.unknown}: "
                                   f"it stays free after {MAX_INDEX} differentiations", constraint.element.span)])

    def _solve(self, equations, unknowns, promoted, velocity) -> list[Equation]:
        if not unknowns:
            self._promote(promoted, velocity)
            return []
        origin = ode.Origin("derivative causality / constraints: linear system in " +
                            ", ".join(str(u) for u in unknowns))
        torn = _torn_system(equations, unknowns)
        if torn is None:
            raise BgcError([Diagnostic("the derivative-causality equations are not linear in the unknown "
                                       "derivatives", None)])
        variables, inner, system = torn
        forward = [Equation(eq.target, eq.rhs, origin) for eq in inner]
        named = ", ".join(map(str, unknowns))
        torn_at = ", ".join(map(str, variables))
        if len(variables) <= SYMBOLIC_SOLVE_LIMIT:
            solution = _solve_linear(sympy.Matrix(system.dense()), sympy.Matrix(system.rhs)) if variables else []
            self.build.decisions.append(f"derivative causality and constraints: the {len(unknowns)} unknowns "
                                        f"({named}) solved symbolically" + _torn_words(variables, torn_at, unknowns))
            eqs = [Equation(u, v, origin) for u, v in zip(variables, solution, strict=True)] + forward
        else:
            self.build.decisions.append(f"derivative causality: {len(unknowns)} unknowns kept as a mass-matrix "
                                        f"system M(x) x' = g(x) solved numerically" +
                                        _torn_words(variables, torn_at, unknowns))
            eqs = [Equation(u, sympy.Integer(0), origin) for u in variables] + forward
            self.linear_block = ode.LinearBlock(tuple(variables), system.dense(), system.rhs, origin, system.pattern())
        self._promote(promoted, velocity)
        return eqs

    def _promote(self, promoted, velocity) -> None:
        for lam in promoted:
            self.build.derivatives[lam] = Equation(ode.derivative_symbol(str(lam)), velocity[lam], ode.Origin(
                f"generalised velocity {lam}"), ode.AssignKind.DERIVATIVE)


def _solve_linear(matrix: sympy.Matrix, rhs: sympy.Matrix) -> list[sympy.Expr]:
    solution = matrix.LUsolve(rhs)
    return [_tidy(v) for v in solution]


_NONSMOOTH = (sympy.sign, sympy.Abs, sympy.Piecewise, sympy.Min, sympy.Max, sympy.Heaviside,
              step, ramp, pulse, pwm, limit)


def _tidy(value: sympy.Expr) -> sympy.Expr:
    """A solved unknown as one cancelled fraction with its common factors taken out; sympy would
    turn sign and abs into case distinctions, so expressions with non-smooth functions are left
    as they are.  ``sympy.simplify`` would shorten the trigonometric ones by a quarter (sin(2 phi)
    for 2 sin(phi) cos(phi)) but costs seconds per unknown: it made the inverted pendulum's and the
    unbalanced rotor's compile 20 to 30 times slower."""
    if value.has(*_NONSMOOTH):
        return value
    value = sympy.cancel(sympy.together(value))
    if value.has(sympy.sin):
        value = sympy.cancel(_pythagoras(value))
    return sympy.factor_terms(value)


def _pythagoras(value: sympy.Expr) -> sympy.Expr:
    """Even powers of sines written in cosines (sin^2 = 1 - cos^2), so that the sin^2 + cos^2 that
    the chain rule leaves in a mechanism's mass matrix cancel: the cheap step of trigsimp."""
    def even_sine(e: sympy.Basic) -> bool:
        return (isinstance(e, sympy.Pow) and isinstance(e.base, sympy.sin) and e.exp.is_Integer
                and e.exp > 0 and e.exp % 2 == 0)

    return value.replace(even_sine, lambda e: (1 - sympy.cos(e.base.args[0]) ** 2) ** (e.exp // 2))


def _torn_system(equations: list[sympy.Eq], unknowns: list[sympy.Symbol]):
    """The linear system of index reduction, torn: (tearing variables, forward equations, A z = b).

    An equation ``u = expr`` with an unknown u alone on its left (a dependent storage element's
    rate) is a forward substitution; the unknowns no such equation gives (the generalised
    accelerations, the constraint forces) and those where the forward equations form a loop are
    the tearing variables, and the other equations (the constraints, differentiated) their
    residuals.  A system of six unknowns, as the inverted pendulum's, becomes one of two."""
    wanted = set(unknowns)
    explicit, residuals = {}, []
    for e in equations:
        lhs = e.lhs
        if lhs in wanted and lhs not in explicit and not e.rhs.has(lhs):
            explicit[lhs] = Equation(lhs, e.rhs, ode.Origin(""))
        else:
            residuals.append(e.lhs - e.rhs)
    defined = [explicit[u] for u in unknowns if u in explicit]
    cut = tear(defined)  # the forward equations that form loops among themselves need tearing too
    variables = [u for u in unknowns if u not in explicit] + list(cut.variables)
    residuals += [eq.target - eq.rhs for eq in cut.torn]
    system = affine_residuals(variables, cut.inner, residuals)
    return None if system is None else (variables, list(cut.inner), system)


def _torn_words(variables, torn_at: str, unknowns) -> str:
    if len(variables) == len(unknowns):
        return ""
    return (f", torn at {torn_at or 'no unknown'} ({len(variables)} of {len(unknowns)}: the others by forward "
            "substitution)")


def _is_switching(f: sympy.Basic) -> bool:
    return isinstance(f, (sympy.sign, sympy.Heaviside, step, pulse, pwm))


def drop_deltas(expr: sympy.Expr) -> sympy.Expr:
    """Derivatives of the piecewise-constant functions are zero almost everywhere: drop them."""
    if expr.has(sympy.DiracDelta):
        expr = expr.replace(sympy.DiracDelta, lambda *args: sympy.Integer(0))
    if expr.has(sympy.Derivative):
        expr = expr.replace(lambda d: isinstance(d, sympy.Derivative) and _is_switching(d.expr),
                            lambda d: sympy.Integer(0))
    return expr


