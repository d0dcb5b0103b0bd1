"""Causal bond graph to a sorted, explicit equation system (``bgc.ode.OdeSystem``).

One effort and one flow variable per bond (``b3.e``, ``b3.f``; ``b3.e_1`` ... for multibonds).
Each junction, two-port and constitutive relation is written in its causal (assignment) form as
the strokes dictate; the assignments are sorted with Tarjan's strongly connected components, and
components of more than one equation -- algebraic loops -- are solved symbolically when linear,
else become a Newton block.

Storage elements in derivative causality and source-sensor constraints (residual sinks, the
sinks of fixed causality of variable-structure models) make the time derivatives appear on both
sides.  They are handled by structural index reduction: the dependent energy variable of a
derivative storage element is expressed through the states and differentiated (chain rule);
a constraint that does not contain its own unknown is differentiated until it does; the result is
linear in the unknown derivatives and constraint forces, and is solved symbolically when small,
or kept as a mass-matrix ``LinearBlock`` solved numerically.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field

import sympy

from . import ir, ode
from .causality import Causality, CausalModel
from .diagnostics import BgcError, Diagnostic, Note
from .elaborate import describe
from .expr import TIME_SYMBOL, limit, pulse, pwm, ramp, step, symbol
from .ir import ElementKind as K
from .sorting import strongly_connected_components

__all__ = ["derive", "format_equations", "SYMBOLIC_SOLVE_LIMIT"]

#: Linear systems in the unknown derivatives up to this size are solved symbolically (giving the
#: explicit Lagrange form); larger ones stay a mass-matrix block solved by the generated code.
SYMBOLIC_SOLVE_LIMIT = 8
_MAX_INDEX = 3


@dataclass
class _Eq:
    target: sympy.Symbol
    rhs: sympy.Expr
    origin: ode.Origin
    kind: ode.AssignKind = ode.AssignKind.ALGEBRAIC


@dataclass
class _Constraint:
    """``residual == 0`` must hold; ``unknown`` is the sink variable that enforces it."""

    element: ir.Element
    residual: sympy.Expr
    unknown: sympy.Symbol


@dataclass
class _Build:
    """Everything collected while writing the causal equations of one model."""

    equations: list[_Eq] = field(default_factory=list)
    states: list[ode.State] = field(default_factory=list)
    derivatives: dict[sympy.Symbol, _Eq] = field(default_factory=dict)  # state symbol -> der
    dependent: dict[sympy.Symbol, sympy.Symbol] = field(default_factory=dict)  # D placeholder -> q/p
    constraints: list[_Constraint] = field(default_factory=list)
    aliases: dict[sympy.Symbol, sympy.Expr] = field(default_factory=dict)
    decisions: list[str] = field(default_factory=list)

    def add(self, target, rhs, text: str, element: str | None = None, bond: str | None = None):
        self.equations.append(_Eq(target, rhs, ode.Origin(text, element, bond)))


# ---- bond variables -------------------------------------------------------------------------


def _vector(bond: ir.Bond, variable: str) -> list[sympy.Symbol]:
    if bond.dimension == 1:
        return [symbol(f"{bond.name}.{variable}")]
    return [symbol(f"{bond.name}.{variable}_{k}") for k in range(1, bond.dimension + 1)]


def effort(bond: ir.Bond) -> list[sympy.Symbol]:
    return _vector(bond, "e")


def flow(bond: ir.Bond) -> list[sympy.Symbol]:
    return _vector(bond, "f")


def _short(expr: sympy.Basic, limit: int = 90) -> str:
    text = sympy.sstr(expr)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _into(bond: ir.Bond, node: str) -> int:
    """+1 when the bond's half arrow points into ``node``, -1 when it points away."""
    return 1 if bond.head == node else -1


# ---- the causal equations of each element ---------------------------------------------------


class _Writer:
    """Writes the causal equations of every element of a causal model into a ``_Build``."""

    def __init__(self, causal: CausalModel):
        self.causal = causal
        self.model = causal.model
        self.b = _Build()
        self.bonds_at: dict[str, list[ir.Bond]] = {e.name: [] for e in self.model.elements}
        for bond in self.model.bonds:
            self.bonds_at[bond.tail].append(bond)
            self.bonds_at[bond.head].append(bond)

    def run(self) -> _Build:
        for element in self.model.elements:
            self._aliases(element)
        for element in self.model.elements:
            getattr(self, f"_eq_{_METHOD[element.kind]}")(element)
        return self.b

    def gets_effort(self, bond: ir.Bond, node: str) -> bool:
        return self.causal.receives_effort(bond, node)

    def port(self, element: ir.Element, number: int) -> ir.Bond:
        wanted = str(number) if (element.kind.is_two_port or element.ports > 1) else ""
        for bond in self.bonds_at[element.name]:
            if (bond.tail == element.name and bond.tail_port == wanted) or (
                    bond.head == element.name and bond.head_port == wanted):
                return bond
        raise AssertionError(f"element {element.name} has no bond at port {number}")

    def law(self, element: ir.Element, variable: str) -> sympy.Expr | None:
        relation = element.relation(variable)
        return None if relation is None else self.subs(relation.expr.value)

    def subs(self, value: sympy.Basic) -> sympy.Basic:
        return value.xreplace(self.b.aliases) if self.b.aliases else value

    # -- port variables usable in expressions --
    def _aliases(self, element: ir.Element) -> None:
        name = element.name
        bonds = self.bonds_at[name]
        if not bonds:
            return
        alias = self.b.aliases
        if element.kind.is_junction:
            common = effort(bonds[0]) if element.kind is K.ZERO else flow(bonds[0])
            variable = "e" if element.kind is K.ZERO else "f"
            if element.dimension == 1:
                alias[symbol(f"{name}.{variable}")] = common[0]
            for k, value in enumerate(common if element.dimension > 1 else [], start=1):
                alias[symbol(f"{name}.{variable}_{k}")] = value
            return
        if element.kind.is_two_port or element.ports > 1:
            count = 2 if element.kind.is_two_port else element.ports
            for i in range(1, count + 1):
                bond = self.port(element, i)
                if bond.dimension == 1:
                    alias[symbol(f"{name}.e{i}")] = effort(bond)[0]
                    alias[symbol(f"{name}.f{i}")] = flow(bond)[0]
            return
        bond = bonds[0]
        if bond.dimension == 1:
            alias[symbol(f"{name}.e")] = effort(bond)[0]
            alias[symbol(f"{name}.f")] = flow(bond)[0]
            return
        for k, (e, f) in enumerate(zip(effort(bond), flow(bond), strict=True), start=1):
            alias[symbol(f"{name}.e_{k}")] = e
            alias[symbol(f"{name}.f_{k}")] = f

    # -- sources, detectors, source-sensors --
    def _eq_source(self, element: ir.Element) -> None:
        bond = self.port(element, 1)
        variable = "e" if element.kind in (K.SE, K.MSE) else "f"
        value = self.law(element, variable)
        targets = effort(bond) if variable == "e" else flow(bond)
        for target, v in zip(targets, _components(value, len(targets)), strict=True):
            self.b.add(target, v, f"{describe(element.kind, element.name)}: {target} = {_short(v)}",
                       element.name, bond.name)

    def _eq_detector(self, element: ir.Element) -> None:
        bond = self.port(element, 1)
        targets = flow(bond) if element.kind is K.DE else effort(bond)
        for target in targets:
            self.b.add(target, sympy.Integer(0),
                       f"{describe(element.kind, element.name)}: {target} = 0 (an ideal sensor draws no power)",
                       element.name, bond.name)

    def _eq_sensor_source(self, element: ir.Element) -> None:
        """A source-sensor imposes the unknown (constraint) variable that keeps its law true."""
        bond = self.port(element, 1)
        imposes_effort = element.relation("f") is not None
        law = self.law(element, "f" if imposes_effort else "e")
        variable = effort(bond)[0] if imposes_effort else flow(bond)[0]
        measured = flow(bond)[0] if imposes_effort else effort(bond)[0]
        unknown = symbol(f"{element.name}.{'e' if imposes_effort else 'f'}")
        what = describe(element.kind, element.name)
        self.b.add(variable, unknown, f"{what}: {variable} = {unknown}, the {'effort' if imposes_effort else 'flow'} "
                   f"that keeps {measured} = {_short(law)}", element.name, bond.name)
        self.b.constraints.append(_Constraint(element, measured - law, unknown))

    # -- storage --
    def _eq_storage(self, element: ir.Element) -> None:
        if element.ports > 1:
            self._eq_storage_field(element)
            return
        bond = self.port(element, 1)
        sign = _into(bond, element.name)
        is_c = element.kind is K.C
        energy_name, state_var = ("q", "e") if is_c else ("p", "f")
        dim = bond.dimension
        energies = ([symbol(f"{element.name}.{energy_name}")] if dim == 1 else
                    [symbol(f"{element.name}.{energy_name}_{k}") for k in range(1, dim + 1)])
        for energy in energies:
            self.b.aliases[energy] = energy
        out_vars = effort(bond) if is_c else flow(bond)  # what integral causality computes
        in_vars = flow(bond) if is_c else effort(bond)
        law = self._storage_law(element, energies, out_vars, sign)
        what = describe(element.kind, element.name)
        if self.causal.storage[element.name] is Causality.INTEGRAL:
            for energy, out, value, inp in zip(energies, out_vars, law.output(), in_vars, strict=True):
                self.b.add(out, value, f"{what}: {out} = {_short(value)}", element.name, bond.name)
                self._add_state(element, energy, energy_name)
                der = ode.derivative_symbol(str(energy))
                self.b.derivatives[energy] = _Eq(der, sign * inp, ode.Origin(
                    f"{what}: d{energy}/dt = {'-' if sign < 0 else ''}{inp}", element.name, bond.name),
                    ode.AssignKind.DERIVATIVE)
            return
        # derivative causality: the energy variable follows from the input, its rate is the output
        for energy, value in zip(energies, law.energy(), strict=True):
            self.b.add(energy, value, f"{what} (derivative causality): {energy} = {_short(value)}",
                       element.name, bond.name)
        for energy, inp in zip(energies, in_vars, strict=True):
            placeholder = symbol(f"rate({energy})")
            self.b.dependent[placeholder] = energy
            self.b.add(inp, sign * placeholder,
                       f"{what} (derivative causality): {inp} = {'-' if sign < 0 else ''}d{energy}/dt",
                       element.name, bond.name)

    def _storage_law(self, element: ir.Element, energies, out_vars, sign) -> _StorageLaw:
        is_c = element.kind is K.C
        parameter = self.law(element, "C" if is_c else "I")
        co_name = "e" if is_c else "f"
        energy_name = "q" if is_c else "p"
        return _StorageLaw(self, element, energies, parameter, self.law(element, co_name),
                           self.law(element, energy_name), co_name, energy_name, sign, out_vars)

    def _add_state(self, element: ir.Element, energy: sympy.Symbol, energy_name: str) -> None:
        what = "displacement q" if energy_name == "q" else "momentum p"
        self.b.states.append(ode.State(str(energy), energy, None,
                                       f"{what} of {describe(element.kind, element.name)}", sympy.Integer(0)))

    def _eq_storage_field(self, element: ir.Element) -> None:
        what = describe(element.kind, element.name)
        if self.causal.storage[element.name] is not Causality.INTEGRAL:
            raise BgcError([Diagnostic(f"{what}: derivative causality of a multiport field is not supported",
                                       element.span)])
        is_c = element.kind is K.C
        energy_name, out_name = ("q", "e") if is_c else ("p", "f")
        n = element.ports
        bonds = [self.port(element, i) for i in range(1, n + 1)]
        energies = [symbol(f"{element.name}.{energy_name}{i}") for i in range(1, n + 1)]
        for i, energy in enumerate(energies, start=1):
            self.b.aliases[symbol(f"{element.name}.{energy_name}{i}")] = energy
        matrix = self.law(element, "C" if is_c else "I")
        if matrix is not None:
            outputs = list(sympy.Matrix(matrix).inv() * sympy.Matrix(energies))
        else:
            outputs = []
            for i in range(1, n + 1):
                law = self.law(element, f"{out_name}{i}")
                if law is None:
                    raise BgcError([Diagnostic(f"{what}: give the laws as {out_name}1 ... {out_name}{n} "
                                               f"in the {energy_name} variables", element.span)])
                outputs.append(law)
        for bond, energy, value in zip(bonds, energies, outputs, strict=True):
            sign = _into(bond, element.name)
            out = (effort(bond) if is_c else flow(bond))[0]
            inp = (flow(bond) if is_c else effort(bond))[0]
            self.b.add(out, sign * value if not is_c else value, f"{what}: {out} = {_short(value)}",
                       element.name, bond.name)
            self._add_state(element, energy, energy_name)
            self.b.derivatives[energy] = _Eq(ode.derivative_symbol(str(energy)), sign * inp,
                                             ode.Origin(f"{what}: d{energy}/dt = {inp}", element.name, bond.name),
                                             ode.AssignKind.DERIVATIVE)

    # -- resistors --
    def _eq_resistor(self, element: ir.Element) -> None:
        if element.ports > 1:
            self._eq_resistor_field(element)
            return
        bond = self.port(element, 1)
        what = describe(element.kind, element.name)
        gets_effort = self.gets_effort(bond, element.name)
        e, f = effort(bond), flow(bond)
        resistance = self.law(element, "R")
        if resistance is not None:
            matrix = sympy.Matrix(resistance) if isinstance(resistance, sympy.MatrixBase) else None
            if gets_effort:
                values = list(matrix.inv() * sympy.Matrix(e)) if matrix is not None else [e[0] / resistance]
                targets = f
            else:
                values = list(matrix * sympy.Matrix(f)) if matrix is not None else [resistance * f[0]]
                targets = e
            for target, value in zip(targets, values, strict=True):
                self.b.add(target, value, f"{what}: {target} = {_short(value)}", element.name, bond.name)
            return
        given = "f" if element.relation("f") is not None else "e"
        law = self.law(element, given)
        known, wanted = (e[0], f[0]) if gets_effort else (f[0], e[0])
        if (given == "f") == gets_effort:
            self.b.add(wanted, law, f"{what}: {wanted} = {_short(law)}", element.name, bond.name)
            return
        self._inverted(element, wanted, known, law, bond)

    def _inverted(self, element: ir.Element, wanted, known, law, bond: ir.Bond) -> None:
        """The junction structure needs the inverse of the given law: solve it, or iterate."""
        what = describe(element.kind, element.name)
        solutions = _solve_unique(sympy.Eq(known, law), wanted)
        if solutions is not None:
            self.b.add(wanted, solutions, f"{what} (law inverted): {wanted} = {_short(solutions)}",
                       element.name, bond.name)
            self.b.decisions.append(f"{what}: its law was inverted symbolically for {wanted}")
            return
        self.b.add(wanted, wanted + (known - law), f"{what} (implicit law): {known} = {_short(law)}",
                   element.name, bond.name)
        self.b.decisions.append(f"{what}: its law cannot be inverted symbolically; solved by Newton iteration")

    def _eq_resistor_field(self, element: ir.Element) -> None:
        what = describe(element.kind, element.name)
        n = element.ports
        bonds = [self.port(element, i) for i in range(1, n + 1)]
        matrix = self.law(element, "R")
        gets = [self.gets_effort(b, element.name) for b in bonds]
        if len(set(gets)) != 1:
            raise BgcError([Diagnostic(f"{what}: mixed causality at the ports of an R field is not supported",
                                       element.span)])
        if matrix is not None:
            m = sympy.Matrix(matrix)
            es = sympy.Matrix([effort(b)[0] for b in bonds])
            fs = sympy.Matrix([flow(b)[0] for b in bonds])
            values, targets = (list(m.inv() * es), list(fs)) if gets[0] else (list(m * fs), list(es))
        else:
            family = "f" if gets[0] else "e"
            targets = [(flow(b) if gets[0] else effort(b))[0] for b in bonds]
            values = [self.law(element, f"{family}{i}") for i in range(1, n + 1)]
            if any(v is None for v in values):
                raise BgcError([Diagnostic(
                    f"{what}: the junction structure makes it receive {'effort' if gets[0] else 'flow'} "
                    f"at every port, so give its laws as {family}1 ... {family}{n}", element.span)])
        for bond, target, value in zip(bonds, targets, values, strict=True):
            self.b.add(target, value, f"{what}: {target} = {_short(value)}", element.name, bond.name)

    # -- two-ports --
    def _eq_two_port(self, element: ir.Element) -> None:
        b1, b2 = self.port(element, 1), self.port(element, 2)
        s1, s2 = _into(b1, element.name), -_into(b2, element.name)  # port 1 in, port 2 out
        modulus = self.law(element, "m" if element.kind in (K.TF, K.MTF) else "r")
        n = max(b1.dimension, b2.dimension)
        m = sympy.Matrix(modulus) if isinstance(modulus, sympy.MatrixBase) else sympy.eye(n) * modulus
        if m.shape[0] != m.shape[1] and self.gets_effort(b1, element.name) is not (element.kind in (K.GY, K.MGY)):
            raise BgcError([Diagnostic(
                f"{describe(element.kind, element.name)} has a {m.shape[0]}x{m.shape[1]} modulus, which cannot be "
                f"inverted, but the causality needs its inverse", element.span,
                (Note("a non-square transformer must receive flow at port 1 and effort at port 2"),))])
        e1, f1 = sympy.Matrix(effort(b1)), sympy.Matrix(flow(b1)) * s1
        e2, f2 = sympy.Matrix(effort(b2)), sympy.Matrix(flow(b2)) * s2
        what = describe(element.kind, element.name)
        if element.kind in (K.TF, K.MTF):
            if self.gets_effort(b1, element.name):  # e2 = m^-T e1, f1 = m^-1 f2
                inverse = _inverse(m)
                pairs = [(effort(b2), inverse.T * e1, 1), (flow(b1), inverse * f2, s1)]
            else:  # e1 = m^T e2, f2 = m f1
                pairs = [(effort(b1), m.T * e2, 1), (flow(b2), m * f1, s2)]
        else:
            if self.gets_effort(b1, element.name):  # f2 = r^-T e1, f1 = r^-1 e2
                inverse = _inverse(m)
                pairs = [(flow(b2), inverse.T * e1, s2), (flow(b1), inverse * e2, s1)]
            else:  # e1 = r^T f2, e2 = r f1
                pairs = [(effort(b1), m.T * f2, 1), (effort(b2), m * f1, 1)]
        for targets, values, sign in pairs:
            for target, value in zip(targets, values, strict=True):
                value = sympy.expand(sign * value) if n > 1 else sign * value
                bond = b1 if target in effort(b1) + flow(b1) else b2
                self.b.add(target, value, f"{what}: {target} = {_short(value)}", element.name, bond.name)

    # -- junctions --
    def _eq_junction(self, element: ir.Element) -> None:
        bonds = self.bonds_at[element.name]
        is_zero = element.kind is K.ZERO
        strong = next(b for b in bonds if self.gets_effort(b, element.name) is is_zero)
        common, summed = (effort, flow) if is_zero else (flow, effort)
        what = describe(element.kind, element.name)
        for bond in bonds:
            if bond is strong:
                continue
            for target, source in zip(common(bond), common(strong), strict=True):
                self.b.add(target, source, f"{what}: {target} = {source}", element.name, bond.name)
        sign = _into(strong, element.name)
        for k, target in enumerate(summed(strong)):
            terms = [(-sign * _into(b, element.name), summed(b)[k]) for b in bonds if b is not strong]
            value = sympy.Add(*[s * v for s, v in terms])
            law = "flows" if is_zero else "efforts"
            self.b.add(target, value, f"{what} ({law} sum to zero): {target} = {_short(value)}",
                       element.name, strong.name)


_METHOD = {
    K.SE: "source", K.SF: "source", K.MSE: "source", K.MSF: "source", K.DE: "detector", K.DF: "detector",
    K.SS: "sensor_source", K.C: "storage", K.I: "storage", K.R: "resistor", K.TF: "two_port",
    K.MTF: "two_port", K.GY: "two_port", K.MGY: "two_port", K.ZERO: "junction", K.ONE: "junction",
}


@dataclass
class _StorageLaw:
    """The constitutive law of a one-port (or multibond) C or I in both causal directions."""

    writer: _Writer
    element: ir.Element
    energies: list[sympy.Symbol]
    parameter: sympy.Expr | None  # C or I (scalar or matrix)
    co_law: sympy.Expr | None  # e = phi(q) of a C, f = phi(p) of an I
    energy_law: sympy.Expr | None  # q = phi^-1(e), p = phi^-1(f)
    co_name: str
    energy_name: str
    sign: int
    out_vars: list[sympy.Symbol]

    def _own(self) -> sympy.Symbol:
        return symbol(f"{self.element.name}.{self.co_name}")

    def output(self) -> list[sympy.Expr]:
        """Integral causality: the co-energy variable (e of C, f of I) from the energy variable."""
        if self.parameter is not None:
            if isinstance(self.parameter, sympy.MatrixBase):
                return list(_inverse(sympy.Matrix(self.parameter)) * sympy.Matrix(self.energies) * self.sign)
            return [self.sign * self.energies[0] / self.parameter]
        if self.co_law is not None:
            return [self.sign * self.co_law]
        own = self.out_vars[0]
        solved = _solve_unique(sympy.Eq(self.energies[0], self.energy_law.xreplace({self._own(): own})), own)
        if solved is None:
            raise BgcError([Diagnostic(f"{describe(self.element.kind, self.element.name)}: cannot solve "
                                       f"its law for {self.co_name}; give it as {self.co_name} = ...",
                                       self.element.span)])
        return [self.sign * solved]

    def energy(self) -> list[sympy.Expr]:
        """Derivative causality: the energy variable from the (known) co-energy variable."""
        inputs = [self.sign * v for v in self.out_vars]
        if self.parameter is not None:
            if isinstance(self.parameter, sympy.MatrixBase):
                return list(sympy.Matrix(self.parameter) * sympy.Matrix(inputs))
            return [self.parameter * inputs[0]]
        if self.energy_law is not None:
            return [self.energy_law.xreplace({self._own(): inputs[0]})]
        solved = _solve_unique(sympy.Eq(inputs[0], self.co_law), self.energies[0])
        if solved is None:
            raise BgcError([Diagnostic(
                f"{describe(self.element.kind, self.element.name)} has derivative causality, so its law must "
                f"give {self.energy_name} from {self.co_name}; it cannot be inverted symbolically",
                self.element.span, (Note(f"give it as {self.energy_name} = ..."),))])
        return [solved]


def _components(value: sympy.Basic, n: int) -> list[sympy.Expr]:
    if isinstance(value, sympy.MatrixBase):
        return list(value)
    return [value] * n if n > 1 else [value]


def _inverse(m: sympy.Matrix) -> sympy.Matrix:
    if m.shape == (1, 1):
        return sympy.Matrix([[1 / m[0, 0]]])
    inverse = m.inv()
    return inverse.applyfunc(lambda v: sympy.trigsimp(sympy.cancel(v)))


def _solve_unique(equation: sympy.Eq, unknown: sympy.Symbol) -> sympy.Expr | None:
    try:
        solutions = sympy.solve(equation, unknown, dict=False)
    except (NotImplementedError, ValueError, TypeError):
        return None
    return solutions[0] if isinstance(solutions, list) and len(solutions) == 1 else None


# ---- signals, declared states, outputs ------------------------------------------------------


def _signals(model: ir.Model, build: _Build) -> list[_Eq]:
    s = build.aliases
    signals = [_Eq(symbol(sig.name), sig.expr.value.xreplace(s), ode.Origin(
        f"signal {sig.name} = {_short(sig.expr.value)}")) for sig in model.signals]
    for declared in model.states:
        sym = symbol(declared.name)
        build.states.append(ode.State(declared.name, sym, declared.unit,
                                      declared.description or f"declared state der({declared.name})", sympy.Integer(0)))
        build.derivatives[sym] = _Eq(ode.derivative_symbol(declared.name), declared.derivative.value.xreplace(s),
                                     ode.Origin(f"der({declared.name}) = {_short(declared.derivative.value)}"),
                                     ode.AssignKind.DERIVATIVE)
    return signals


# ---- sorting and algebraic loops ------------------------------------------------------------


def _sort(equations: list[_Eq], decisions: list[str]) -> list[ode.Step]:
    """Evaluation order by Tarjan's SCCs; each loop solved symbolically or kept implicit."""
    index = {eq.target: i for i, eq in enumerate(equations)}
    graph = [[index[s] for s in _sorted_symbols(eq.rhs) if s in index] for eq in equations]
    steps: list[ode.Step] = []
    for component in strongly_connected_components(graph):
        if len(component) == 1 and component[0] not in graph[component[0]]:
            eq = equations[component[0]]
            steps.append(ode.Assignment(eq.target, eq.rhs, eq.origin, eq.kind))
            continue
        steps += _loop([equations[i] for i in sorted(component)], decisions)
    return steps


def _sorted_symbols(expr: sympy.Basic) -> list[sympy.Symbol]:
    return sorted(expr.free_symbols, key=str)


def _loop(equations: list[_Eq], decisions: list[str]) -> list[ode.Step]:
    unknowns = [eq.target for eq in equations]
    residuals = [eq.target - eq.rhs for eq in equations]
    names = ", ".join(str(u) for u in unknowns)
    elements = sorted({eq.origin.element for eq in equations if eq.origin.element})
    where = ", ".join(elements)
    try:
        matrix, rhs = sympy.linear_eq_to_matrix(residuals, unknowns)
        linear = not any(m.has(*unknowns) for m in matrix) and not any(r.has(*unknowns) for r in rhs)
    except (sympy.polys.polyerrors.PolynomialError, ValueError):
        linear = False
    if linear:
        solution = matrix.LUsolve(rhs)
        decisions.append(f"algebraic loop through {where} ({names}) is linear: solved symbolically")
        origin = ode.Origin(f"algebraic loop through {where}, solved symbolically")
        return [ode.Assignment(u, sympy.cancel(v), origin, ode.AssignKind.ALGEBRAIC)
                for u, v in zip(unknowns, solution, strict=True)]
    decisions.append(f"algebraic loop through {where} ({names}) is nonlinear: Newton iteration")
    jacobian = tuple(tuple(sympy.diff(r, u) for u in unknowns) for r in residuals)
    return [ode.NewtonBlock(tuple(unknowns), tuple(residuals), jacobian, tuple(sympy.Integer(0) for _ in unknowns),
                            ode.Origin(f"nonlinear algebraic loop through {where}: Newton iteration"))]


# ---- derivative causality and constraints ---------------------------------------------------


class _Reducer:
    """Index reduction: makes derivative-causality storage and constraints explicit."""

    def __init__(self, build: _Build, steps: list[ode.Step], model: ir.Model):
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

    def time_derivative(self, expr: sympy.Expr, velocity: dict[sympy.Symbol, sympy.Symbol]) -> sympy.Expr:
        """d/dt of ``expr`` by the chain rule through the states, the velocities and t."""
        result = sympy.diff(expr, TIME_SYMBOL)
        for state in sorted(expr.free_symbols & self.state_derivatives.keys(), key=str):
            result += sympy.diff(expr, state) * self.state_derivatives[state]
        for v in sorted(expr.free_symbols & velocity.keys(), key=str):
            result += sympy.diff(expr, v) * velocity[v]
        return _drop_deltas(result)

    def run(self) -> tuple[list[_Eq], list[ode.State]]:
        b = self.build
        lambdas = [c.unknown for c in b.constraints]
        dependent = {p: self.full[q] for p, q in b.dependent.items()}
        promoted = sorted({lam for lam in lambdas for q in dependent.values() if q.has(lam)}, key=str)
        velocity = {lam: symbol(f"rate({lam})") for lam in promoted}
        new_states = [self._velocity_state(lam) for lam in promoted]
        unknowns = list(b.dependent) + [velocity[lam] for lam in promoted] + [u for u in lambdas if u not in velocity]
        equations = [sympy.Eq(p, self.time_derivative(q, velocity)) for p, q in dependent.items()]
        switched: list[tuple[sympy.Symbol, dict]] = []
        for constraint in b.constraints:
            residual, active = self._active_mode(constraint)
            equations.append(sympy.Eq(self._reduced(constraint, residual, unknowns, velocity), 0))
            if active:
                switched.append((constraint.unknown, active))
        if not switched:
            return self._solve(equations, unknowns, promoted, velocity), new_states
        return self._solve_switched(equations, unknowns, promoted, velocity, switched), new_states

    def _active_mode(self, constraint: _Constraint) -> tuple[sympy.Expr, dict]:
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

    def _solve_switched(self, equations, unknowns, promoted, velocity, switched) -> list[_Eq]:
        """Forces of mode-switched constraints from their active mode, then the rest with them known."""
        forces = [u for u, _ in switched]
        result: list[_Eq] = []
        for force, active in switched:
            active_equations = [sympy.Eq(e.lhs.xreplace(active), e.rhs.xreplace(active)) for e in equations]
            matrix, rhs = sympy.linear_eq_to_matrix([e.lhs - e.rhs for e in active_equations], unknowns)
            solution = _solve_linear(matrix, rhs)
            value = solution[unknowns.index(force)]
            result.append(_Eq(force, value, ode.Origin(f"constraint force {force}, derived in its active mode")))
        rows = [e for e, u in zip(equations, unknowns, strict=False)]
        remaining = [u for u in unknowns if u not in forces]
        rest_equations = rows[: len(remaining)] if remaining else []
        if remaining:
            result += self._solve(rest_equations, remaining, promoted, velocity)
        else:
            self._solve([], [], promoted, velocity)
        return result

    def _velocity_state(self, lam: sympy.Symbol) -> ode.State:
        sink = next(c.element for c in self.build.constraints if c.unknown == lam)
        self.build.decisions.append(
            f"the flow {lam} imposed by {describe(sink.kind, sink.name)} drives storage elements in derivative "
            f"causality: it is a generalised velocity and becomes a state")
        return ode.State(str(lam), lam, None, f"generalised velocity imposed by {describe(sink.kind, sink.name)}",
                         sympy.Integer(0))

    def _reduced(self, constraint: _Constraint, g: sympy.Expr, unknowns, velocity) -> sympy.Expr:
        """Differentiate the constraint until one of the unknowns appears (index reduction)."""
        what = describe(constraint.element.kind, constraint.element.name)
        for order in range(_MAX_INDEX):
            if g.has(*unknowns):
                if order:
                    self.build.decisions.append(
                        f"constraint of {what} ({_short(constraint.residual)} = 0) differentiated {order} "
                        f"time{'s' if order > 1 else ''} (index reduction) to determine {constraint.unknown}")
                return g
            g = self.time_derivative(g, velocity)
        raise BgcError([Diagnostic(f"the constraint of {what} does not determine {constraint.unknown}: "
                                   f"it stays free after {_MAX_INDEX} differentiations", constraint.element.span)])

    def _solve(self, equations, unknowns, promoted, velocity) -> list[_Eq]:
        if not unknowns:
            self._promote(promoted, velocity)
            return []
        matrix, rhs = sympy.linear_eq_to_matrix([e.lhs - e.rhs for e in equations], unknowns)
        if any(m.has(*unknowns) for m in matrix):
            raise BgcError([Diagnostic("the derivative-causality equations are not linear in the unknown "
                                       "derivatives", None)])
        origin = ode.Origin("derivative causality / constraints: linear system in " +
                            ", ".join(str(u) for u in unknowns))
        if len(unknowns) <= SYMBOLIC_SOLVE_LIMIT:
            solution = _solve_linear(matrix, rhs)
            self.build.decisions.append(f"derivative causality and constraints: the {len(unknowns)} unknowns "
                                        f"({', '.join(map(str, unknowns))}) solved symbolically")
            eqs = [_Eq(u, v, origin) for u, v in zip(unknowns, solution, strict=True)]
        else:
            self.build.decisions.append(f"derivative causality: {len(unknowns)} unknowns kept as a mass-matrix "
                                        f"system M(x) x' = g(x) solved numerically")
            eqs = [_Eq(u, sympy.Integer(0), origin) for u in unknowns]
            self.linear_block = ode.LinearBlock(tuple(unknowns), tuple(tuple(r) for r in matrix.tolist()),
                                                tuple(rhs), origin)
        self._promote(promoted, velocity)
        return eqs

    def _promote(self, promoted, velocity) -> None:
        for lam in promoted:
            self.build.derivatives[lam] = _Eq(ode.derivative_symbol(str(lam)), velocity[lam], ode.Origin(
                f"generalised velocity {lam}"), ode.AssignKind.DERIVATIVE)


def _solve_linear(matrix: sympy.Matrix, rhs: sympy.Matrix) -> list[sympy.Expr]:
    solution = matrix.LUsolve(rhs)
    return [_tidy(v) for v in solution]


_NONSMOOTH = (sympy.sign, sympy.Abs, sympy.Piecewise, sympy.Min, sympy.Max, sympy.Heaviside,
              step, ramp, pulse, pwm, limit)


def _tidy(value: sympy.Expr) -> sympy.Expr:
    """Simplify a solved unknown when that is safe and cheap; sympy would turn sign and abs
    into case distinctions, so expressions with non-smooth functions are only cancelled."""
    if value.has(*_NONSMOOTH):
        return value
    value = sympy.cancel(sympy.together(value))
    if sympy.count_ops(value) < 300:
        value = sympy.simplify(value)
    return value


def _is_switching(f: sympy.Basic) -> bool:
    return isinstance(f, (sympy.sign, sympy.Heaviside, step, pulse, pwm))


def _drop_deltas(expr: sympy.Expr) -> sympy.Expr:
    """Derivatives of the piecewise-constant functions are zero almost everywhere: drop them."""
    if expr.has(sympy.DiracDelta):
        expr = expr.replace(sympy.DiracDelta, lambda *args: sympy.Integer(0))
    if expr.has(sympy.Derivative):
        expr = expr.replace(lambda d: isinstance(d, sympy.Derivative) and _is_switching(d.expr),
                            lambda d: sympy.Integer(0))
    return expr


# ---- assembly -------------------------------------------------------------------------------


def derive(causal: CausalModel) -> ode.OdeSystem:
    """The sorted equation system of a causal bond graph."""
    model = causal.model
    build = _Writer(causal).run()
    build.decisions[:0] = list(causal.decisions)
    equations = build.equations + _signals(model, build)
    equations += _inputs(model, build)
    linear_block = None
    if build.dependent or build.constraints:
        reducer = _Reducer(build, _sort(_algebraic(equations), []), model)
        extra, new_states = reducer.run()
        build.states += new_states
        linear_block = getattr(reducer, "linear_block", None)
        equations += extra
    for eq in build.derivatives.values():
        eq.rhs = eq.rhs.xreplace(build.aliases)
    steps = _sort(_algebraic(equations), build.decisions)
    if linear_block is not None:
        steps = _place_block(steps, linear_block)
    return _assemble(model, causal, build, steps)


def _algebraic(equations: list[_Eq]) -> list[_Eq]:
    return [eq for eq in equations if eq.kind is not ode.AssignKind.DERIVATIVE]


def _inputs(model: ir.Model, build: _Build) -> list[_Eq]:
    def default(i: ir.Input) -> sympy.Expr:
        return (i.default.value if i.default is not None else sympy.Integer(0)).xreplace(build.aliases)

    return [_Eq(symbol(i.name), default(i), ode.Origin(f"input {i.name}"), ode.AssignKind.INPUT) for i in model.inputs]


def _place_block(steps: list[ode.Step], block: ode.LinearBlock) -> list[ode.Step]:
    """Replace the placeholder assignments of a mass-matrix block's unknowns by the block."""
    targets = set(block.targets)
    first = next(i for i, s in enumerate(steps) if isinstance(s, ode.Assignment) and s.target in targets)
    rest = [s for s in steps if not (isinstance(s, ode.Assignment) and s.target in targets)]
    rest.insert(first, block)
    return rest


def _assemble(model: ir.Model, causal: CausalModel, build: _Build, steps: list[ode.Step]) -> ode.OdeSystem:
    values = {symbol(p.name): p.value for p in model.parameters}
    parameters, constants = _parameters(model)
    inits = {i.target.name: i.expr.value for i in model.inits}
    states = tuple(ode.State(s.name, s.symbol, s.unit, s.description, inits.get(s.name, s.initial))
                   for s in build.states)
    derivatives = tuple(ode.Assignment(build.derivatives[s.symbol].target, build.derivatives[s.symbol].rhs,
                                       build.derivatives[s.symbol].origin, ode.AssignKind.DERIVATIVE) for s in states)
    outputs = tuple(ode.Assignment(symbol(o.name), o.expr.value.xreplace(build.aliases),
                                   ode.Origin(f"output {o.name} = {_short(o.expr.value)}"), ode.AssignKind.OUTPUT,
                                   o.unit, o.description)
                    for o in model.outputs)
    full = _full_substitution(steps)
    state_symbols = [s.symbol for s in states]
    main_text = dict(model.sources).get(model.path, "")
    return ode.OdeSystem(
        name=model.name, description=model.description, source_path=model.path,
        source_sha256=hashlib.sha256(main_text.encode("utf-8")).hexdigest(),
        states=states, parameters=parameters,
        inputs=tuple(ode.Input(i.name, symbol(i.name), i.default.value if i.default is not None else sympy.Integer(0),
                               i.unit, i.description) for i in model.inputs),
        modes=tuple(ode.Mode(m.name, symbol(m.name), float(m.initial.value.xreplace(values)), m.description)
                    for m in model.modes),
        constants=constants, steps=tuple(steps), derivatives=derivatives, outputs=outputs,
        jacobian=_jacobian(derivatives, state_symbols, full),
        events=_events(model, build, full), time_events=_time_events(model, steps),
        decisions=tuple(build.decisions), periodic_events=_periodic_events(steps))


def _parameters(model: ir.Model) -> tuple[tuple[ode.Parameter, ...], tuple[ode.Assignment, ...]]:
    """Literal parameters are tunable; parameters defined by expressions are derived constants."""
    tunable, derived = [], []
    for p in model.parameters:
        if p.expr.value.is_number:
            tunable.append(ode.Parameter(p.name, symbol(p.name), float(p.value), p.unit, p.description))
        else:
            derived.append(_Eq(symbol(p.name), p.expr.value, ode.Origin(f"parameter {p.name} = {_short(p.expr.value)}"),
                               ode.AssignKind.CONSTANT))
    constants = [s for s in _sort(derived, []) if isinstance(s, ode.Assignment)]
    constants = [ode.Assignment(s.target, s.rhs, s.origin, ode.AssignKind.CONSTANT) for s in constants]
    return tuple(tunable), tuple(constants)


def _full_substitution(steps: list[ode.Step]) -> dict[sympy.Symbol, sympy.Expr] | None:
    full: dict[sympy.Symbol, sympy.Expr] = {}
    for item in steps:
        if not isinstance(item, ode.Assignment):
            return None
        if item.kind is not ode.AssignKind.INPUT:
            full[item.target] = item.rhs.xreplace(full)
    return full


def _jacobian(derivatives, states, full) -> tuple[tuple[int, int, sympy.Expr], ...] | None:
    """Sparse d(der_i)/d(x_j) in states, parameters, modes and t; None with implicit blocks."""
    if full is None:
        return None
    position = {s: j for j, s in enumerate(states)}
    entries = []
    for i, der in enumerate(derivatives):
        expr = der.rhs.xreplace(full)
        for s in sorted(expr.free_symbols & position.keys(), key=lambda x: position[x]):
            entry = _drop_deltas(sympy.diff(expr, s))
            if entry != 0:
                entries.append((i, position[s], entry))
    return tuple(entries)


def _events(model: ir.Model, build: _Build, full) -> tuple[ode.Event, ...]:
    def resolve(value):
        value = value.xreplace(build.aliases)
        return value.xreplace(full) if full is not None else value

    events = []
    for ev in model.events:
        actions = tuple(ode.Action(symbol(a.target.name), resolve(a.expr.value), a.reinit) for a in ev.actions)
        function = resolve(ev.expr.value)
        if ev.trigger is ir.Trigger.AT:
            function = TIME_SYMBOL - function
        events.append(ode.Event(ev.trigger, function, resolve(ev.guard.value) if ev.guard is not None else None,
                                actions, ode.Origin(f"when {ev.trigger.value}({_short(ev.expr.value, 50)}) "
                                                    f"(line {ev.span.line})")))
    return tuple(events)


def _time_events(model: ir.Model, steps: Iterable[ode.Step]) -> tuple[sympy.Expr, ...]:
    """Instants where a step, ramp or pulse of the time switches, in parameters."""
    found: set[sympy.Expr] = set()
    exprs = [s.rhs for s in steps if isinstance(s, ode.Assignment)]
    for expr in exprs:
        for f in expr.atoms(step, ramp):
            argument = f.args[0]
            if argument.has(TIME_SYMBOL) and sympy.diff(argument, TIME_SYMBOL) == 1:
                found.add(sympy.solve(argument, TIME_SYMBOL)[0])
        for f in expr.atoms(pulse):
            if f.args[0] == TIME_SYMBOL:
                found.update(f.args[1:])
    return tuple(sorted(found, key=sympy.default_sort_key))


def _periodic_events(steps: Iterable[ode.Step]) -> tuple[tuple[sympy.Expr, sympy.Expr], ...]:
    """The two edges per period of every ``pwm(t, T, duty)``: (T, 0) and (T, duty*T)."""
    found: set[tuple[sympy.Expr, sympy.Expr]] = set()
    for s in steps:
        if isinstance(s, ode.Assignment):
            for f in s.rhs.atoms(pwm):
                if f.args[0] == TIME_SYMBOL:
                    period, duty = f.args[1], f.args[2]
                    found.update({(period, sympy.Integer(0)), (period, duty * period)})
    return tuple(sorted(found, key=sympy.default_sort_key))


# ---- report ---------------------------------------------------------------------------------


def format_equations(system: ode.OdeSystem) -> str:
    """The sorted equations in readable form, as ``bgc equations`` prints them."""
    lines = [f"equations of model {system.name}", "states:"]
    lines += [f"  {s.name}  ({s.description}), initial {sympy.sstr(s.initial)}" for s in system.states]
    if system.constants:
        lines.append("constants:")
        lines += [f"  {c.target} = {sympy.sstr(c.rhs)}" for c in system.constants]
    lines.append("sorted equations:")
    for item in system.steps:
        targets = ", ".join(map(str, getattr(item, "targets", ())))
        if isinstance(item, ode.Assignment):
            lines.append(f"  {item.target} = {sympy.sstr(item.rhs)}    # {item.origin.text}")
        elif isinstance(item, ode.LinearBlock):
            lines.append(f"  solve M * [{targets}] = g    # {item.origin.text}")
        else:
            lines.append(f"  solve 0 = F({targets}) by Newton    # {item.origin.text}")
    lines.append("derivatives:")
    lines += [f"  {d.target} = {sympy.sstr(d.rhs)}" for d in system.derivatives]
    if system.outputs:
        lines.append("outputs:")
        lines += [f"  {o.target} = {sympy.sstr(o.rhs)}" for o in system.outputs]
    if system.decisions:
        lines.append("decisions:")
        lines += [f"  - {d}" for d in system.decisions]
    return "\n".join(lines)
