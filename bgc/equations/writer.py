"""The causal (assignment) form of every element's equations, as the strokes dictate."""

from __future__ import annotations

from dataclasses import dataclass

import sympy

from .. import ir, ode
from ..causality import Causality, CausalModel
from ..diagnostics import BgcError, Diagnostic, Note
from ..elaborate import describe
from ..expr import is_undefined, symbol
from ..ir import ElementKind as K
from .model import Build, Constraint, Equation, effort, flow, into, short

# ---- the causal equations of each element ---------------------------------------------------


class Writer:
    """Writes the causal equations of every element of a causal model into a ``Build``."""

    def __init__(self, causal: CausalModel):
        self.causal = causal
        self.model = causal.model
        self.b = Build()
        self._bond_variables: dict[tuple[str, object], list[sympy.Symbol]] = {}
        self.bonds_at: dict[str, list[ir.Bond]] = {e.name: [] for e in self.model.elements}
        for bond in self.model.bonds:
            self.bonds_at[bond.tail].append(bond)
            self.bonds_at[bond.head].append(bond)

    def run(self) -> Build:
        for element in self.model.elements:
            self._aliases(element)
        for element in self.model.elements:
            written = len(self.b.equations)
            try:
                getattr(self, f"_eq_{_METHOD[element.kind]}")(element)
            except sympy.matrices.exceptions.NonInvertibleMatrixError:
                raise BgcError([_not_invertible(element, "its matrix is singular")]) from None
            if any(is_undefined(eq.rhs) for eq in self.b.equations[written:]):
                raise BgcError([_not_invertible(element, "a value it divides by is 0")])
        return self.b

    def effort(self, bond: ir.Bond) -> list[sympy.Symbol]:
        """The effort variables of ``bond`` (made once per bond: large models ask many times)."""
        return self._variables(bond, effort)

    def flow(self, bond: ir.Bond) -> list[sympy.Symbol]:
        """The flow variables of ``bond``."""
        return self._variables(bond, flow)

    def _variables(self, bond: ir.Bond, make) -> list[sympy.Symbol]:
        key = (bond.name, make)
        known = self._bond_variables.get(key)
        if known is None:
            known = self._bond_variables[key] = make(bond)
        return list(known)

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
            common = self.effort(bonds[0]) if element.kind is K.ZERO else self.flow(bonds[0])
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
                    alias[symbol(f"{name}.e{i}")] = self.effort(bond)[0]
                    alias[symbol(f"{name}.f{i}")] = self.port_sign(element, bond, i) * self.flow(bond)[0]
            return
        bond = bonds[0]
        sign = self.port_sign(element, bond)
        if bond.dimension == 1:
            alias[symbol(f"{name}.e")] = self.effort(bond)[0]
            alias[symbol(f"{name}.f")] = sign * self.flow(bond)[0]
            return
        for k, (e, f) in enumerate(zip(self.effort(bond), self.flow(bond), strict=True), start=1):
            alias[symbol(f"{name}.e_{k}")] = e
            alias[symbol(f"{name}.f_{k}")] = sign * f

    def port_sign(self, element: ir.Element, bond: ir.Bond, number: int = 1) -> int:
        """How the element's own flow at a port relates to the bond's: ``f_own = sign * b.f``.

        The efforts are always the bond's.  A C, I or R (one-port or field) counts its flow into
        itself, so an outward bond negates it and the physics does not depend on the bond's
        direction; a two-port counts flow in at port 1 and out at port 2.  Sources, sensors and
        source-sensors impose or measure the bond's own variables, in the bond's direction.
        """
        if element.kind.is_two_port:
            return into(bond, element.name) if number == 1 else -into(bond, element.name)
        if element.kind in (K.C, K.I, K.R):
            return into(bond, element.name)
        return 1

    # -- sources, detectors, source-sensors --
    def _eq_source(self, element: ir.Element) -> None:
        bond = self.port(element, 1)
        variable = "e" if element.kind in (K.SE, K.MSE) else "f"
        value = self.law(element, variable)
        targets = self.effort(bond) if variable == "e" else self.flow(bond)
        for target, v in zip(targets, _components(value, len(targets)), strict=True):
            self.b.add(target, v, f"{describe(element.kind, element.name)}: {target.name} = {short(v)}",
                       element.name, bond.name)

    def _eq_detector(self, element: ir.Element) -> None:
        bond = self.port(element, 1)
        targets = self.flow(bond) if element.kind is K.DE else self.effort(bond)
        for target in targets:
            self.b.add(target, sympy.Integer(0),
                       f"{describe(element.kind, element.name)}: {target} = 0 (an ideal sensor draws no power)",
                       element.name, bond.name)

    def _eq_sensor_source(self, element: ir.Element) -> None:
        """A source-sensor imposes the unknown (constraint) variable that keeps its law true."""
        bond = self.port(element, 1)
        imposes_effort = element.relation("f") is not None
        law = self.law(element, "f" if imposes_effort else "e")
        variable = self.effort(bond)[0] if imposes_effort else self.flow(bond)[0]
        measured = self.flow(bond)[0] if imposes_effort else self.effort(bond)[0]
        unknown = symbol(f"{element.name}.{'e' if imposes_effort else 'f'}")
        what = describe(element.kind, element.name)
        self.b.add(variable, unknown, f"{what}: {variable} = {unknown}, the {'effort' if imposes_effort else 'flow'} "
                   f"that keeps {measured} = {short(law)}", element.name, bond.name)
        self.b.constraints.append(Constraint(element, measured - law, unknown))

    # -- storage --
    def _eq_storage(self, element: ir.Element) -> None:
        if element.ports > 1:
            self._eq_storage_field(element)
            return
        bond = self.port(element, 1)
        is_c = element.kind is K.C
        energy_name = "q" if is_c else "p"
        dim = bond.dimension
        energies = ([symbol(f"{element.name}.{energy_name}")] if dim == 1 else
                    [symbol(f"{element.name}.{energy_name}_{k}") for k in range(1, dim + 1)])
        for energy in energies:
            self.b.aliases[energy] = energy
        out_vars = self.effort(bond) if is_c else self.flow(bond)  # what integral causality computes
        in_vars = self.flow(bond) if is_c else self.effort(bond)
        sign = self.port_sign(element, bond)  # only the flow follows the bond's direction
        out_sign, in_sign = (1, sign) if is_c else (sign, 1)
        law = self._storage_law(element, energies, out_vars, out_sign)
        what = describe(element.kind, element.name)
        if self.causal.storage[element.name] is Causality.INTEGRAL:
            for energy, out, value, inp in zip(energies, out_vars, law.output(), in_vars, strict=True):
                self.b.add(out, value, f"{what}: {out.name} = {short(value)}", element.name, bond.name)
                self._add_state(element, energy, energy_name)
                der = ode.derivative_symbol(energy.name)
                self.b.derivatives[energy] = Equation(der, in_sign * inp, ode.Origin(
                    f"{what}: d{energy.name}/dt = {'-' if in_sign < 0 else ''}{inp.name}", element.name, bond.name),
                    ode.AssignKind.DERIVATIVE)
            return
        # derivative causality: the energy variable follows from the input, its rate is the output
        for energy, value in zip(energies, law.energy(), strict=True):
            self.b.add(energy, value, f"{what} (derivative causality): {energy} = {short(value)}",
                       element.name, bond.name)
        for energy, inp in zip(energies, in_vars, strict=True):
            placeholder = symbol(f"rate({energy})")
            self.b.dependent[placeholder] = energy
            self.b.add(inp, in_sign * placeholder,
                       f"{what} (derivative causality): {inp} = {'-' if in_sign < 0 else ''}d{energy}/dt",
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
            sign = self.port_sign(element, bond)  # only the flow follows the bond's direction
            out_sign, in_sign = (1, sign) if is_c else (sign, 1)
            out = (self.effort(bond) if is_c else self.flow(bond))[0]
            inp = (self.flow(bond) if is_c else self.effort(bond))[0]
            self.b.add(out, out_sign * value, f"{what}: {out} = {short(out_sign * value)}",
                       element.name, bond.name)
            self._add_state(element, energy, energy_name)
            self.b.derivatives[energy] = Equation(ode.derivative_symbol(str(energy)), in_sign * inp,
                                             ode.Origin(f"{what}: d{energy}/dt = {'-' if in_sign < 0 else ''}{inp}",
                                                        element.name, bond.name),
                                             ode.AssignKind.DERIVATIVE)

    # -- resistors --
    def _eq_resistor(self, element: ir.Element) -> None:
        if element.ports > 1:
            self._eq_resistor_field(element)
            return
        bond = self.port(element, 1)
        what = describe(element.kind, element.name)
        gets_effort = self.gets_effort(bond, element.name)
        sign = self.port_sign(element, bond)
        e, f = self.effort(bond), self.flow(bond)
        own_f = [sign * v for v in f]  # the flow into the resistor
        resistance = self.law(element, "R")
        if resistance is not None:
            matrix = sympy.Matrix(resistance) if isinstance(resistance, sympy.MatrixBase) else None
            if gets_effort:
                values = list(matrix.inv() * sympy.Matrix(e)) if matrix is not None else [e[0] / resistance]
                values, targets = [sign * v for v in values], f
            else:
                values = list(matrix * sympy.Matrix(own_f)) if matrix is not None else [resistance * own_f[0]]
                targets = e
            for target, value in zip(targets, values, strict=True):
                self.b.add(target, value, f"{what}: {target.name} = {short(value)}", element.name, bond.name)
            return
        given = "f" if element.relation("f") is not None else "e"
        law = self.law(element, given)
        known, wanted = (e[0], f[0]) if gets_effort else (own_f[0], e[0])
        if (given == "f") == gets_effort:
            value = sign * law if gets_effort else law
            self.b.add(wanted, value, f"{what}: {wanted} = {short(value)}", element.name, bond.name)
            return
        self._inverted(element, wanted, known, law, bond)

    def _inverted(self, element: ir.Element, wanted, known, law, bond: ir.Bond) -> None:
        """The junction structure needs the inverse of the given law: solve it, or iterate."""
        what = describe(element.kind, element.name)
        solutions = _solve_unique(sympy.Eq(known, law), wanted)
        if solutions is not None:
            self.b.add(wanted, solutions, f"{what} (law inverted): {wanted} = {short(solutions)}",
                       element.name, bond.name)
            self.b.decisions.append(f"{what}: its law was inverted symbolically for {wanted}")
            return
        self.b.add(wanted, wanted + (known - law), f"{what} (implicit law): {known} = {short(law)}",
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
        signs = [self.port_sign(element, b) for b in bonds]  # own flow = sign * bond flow
        if matrix is not None:
            m = sympy.Matrix(matrix)
            es = sympy.Matrix([self.effort(b)[0] for b in bonds])
            fs = sympy.Matrix([s * self.flow(b)[0] for s, b in zip(signs, bonds, strict=True)])
            values, targets = (list(m.inv() * es), [self.flow(b)[0] for b in bonds]) if gets[0] else (
                list(m * fs), list(es))
        else:
            family = "f" if gets[0] else "e"
            targets = [(self.flow(b) if gets[0] else self.effort(b))[0] for b in bonds]
            values = [self.law(element, f"{family}{i}") for i in range(1, n + 1)]
            if any(v is None for v in values):
                raise BgcError([Diagnostic(
                    f"{what}: the junction structure makes it receive {'effort' if gets[0] else 'flow'} "
                    f"at every port, so give its laws as {family}1 ... {family}{n}", element.span)])
        if gets[0]:
            values = [s * v for s, v in zip(signs, values, strict=True)]
        for bond, target, value in zip(bonds, targets, values, strict=True):
            self.b.add(target, value, f"{what}: {target} = {short(value)}", element.name, bond.name)

    # -- two-ports --
    def _eq_two_port(self, element: ir.Element) -> None:
        b1, b2 = self.port(element, 1), self.port(element, 2)
        s1, s2 = into(b1, element.name), -into(b2, element.name)  # port 1 in, port 2 out
        modulus = self.law(element, "m" if element.kind in (K.TF, K.MTF) else "r")
        n = max(b1.dimension, b2.dimension)
        m = sympy.Matrix(modulus) if isinstance(modulus, sympy.MatrixBase) else sympy.eye(n) * modulus
        if m.shape[0] != m.shape[1] and self.gets_effort(b1, element.name) is not (element.kind in (K.GY, K.MGY)):
            raise BgcError([Diagnostic(
                f"{describe(element.kind, element.name)} has a {m.shape[0]}x{m.shape[1]} modulus, which cannot be "
                f"inverted, but the causality needs its inverse", element.span,
                (Note("a non-square transformer must receive flow at port 1 and effort at port 2"),))])
        e1, f1 = sympy.Matrix(self.effort(b1)), sympy.Matrix(self.flow(b1)) * s1
        e2, f2 = sympy.Matrix(self.effort(b2)), sympy.Matrix(self.flow(b2)) * s2
        what = describe(element.kind, element.name)
        if element.kind in (K.TF, K.MTF):
            if self.gets_effort(b1, element.name):  # e2 = m^-T e1, f1 = m^-1 f2
                inverse = self._invertible(element, m, b1)
                pairs = [(self.effort(b2), inverse.T * e1, 1), (self.flow(b1), inverse * f2, s1)]
            else:  # e1 = m^T e2, f2 = m f1
                pairs = [(self.effort(b1), m.T * e2, 1), (self.flow(b2), m * f1, s2)]
        else:
            if self.gets_effort(b1, element.name):  # f2 = r^-T e1, f1 = r^-1 e2
                inverse = self._invertible(element, m, b1)
                pairs = [(self.flow(b2), inverse.T * e1, s2), (self.flow(b1), inverse * e2, s1)]
            else:  # e1 = r^T f2, e2 = r f1
                pairs = [(self.effort(b1), m.T * f2, 1), (self.effort(b2), m * f1, 1)]
        for targets, values, sign in pairs:
            for target, value in zip(targets, values, strict=True):
                value = sympy.expand(sign * value) if n > 1 else sign * value
                bond = b1 if target in self.effort(b1) + self.flow(b1) else b2
                self.b.add(target, value, f"{what}: {target} = {short(value)}", element.name, bond.name)

    def _invertible(self, element: ir.Element, m: sympy.Matrix, b1: ir.Bond) -> sympy.Matrix:
        """The inverse of a two-port's modulus, which its causality needs; a located error where the
        modulus is singular: for every value (0, a singular matrix) or for the model's parameters."""
        determinant = m[0, 0] if m.shape == (1, 1) else sympy.cancel(m.det())
        what = describe(element.kind, element.name)
        name = "modulus" if m.shape == (1, 1) else "modulus matrix"
        values = {symbol(p.name): p.value for p in self.model.parameters if p.value is not None}
        at = ""
        if determinant != 0 and determinant.free_symbols and determinant.free_symbols <= values.keys():
            value = determinant.xreplace({s: sympy.Float(values[s], 20) for s in determinant.free_symbols})
            if value.is_number and abs(complex(value.evalf(20))) <= 1e-300:
                at = " at the parameter values of the model (" + ", ".join(
                    f"{s} = {values[s]:g}" for s in sorted(determinant.free_symbols, key=str)) + ")"
            else:
                return _inverse(m)
        elif determinant != 0:
            return _inverse(m)
        singular = "modulus 0" if m.shape == (1, 1) else "a singular modulus matrix"
        source = self.causal.causes.get(b1.name, "")
        who = (describe(self.model.element(source).kind, source) if source in self.bonds_at
               else f"the stroke fixed on '{source}'")
        notes = (Note(f"bond '{b1.name}' brings the effort into port 1: {who} determines it", b1.span),
                 Note("with this causality the equations use the inverse of the " + name))
        raise BgcError([Diagnostic(f"{what} has {singular}{at}, but its causality needs its inverse",
                                   element.span, notes)])

    # -- junctions --
    def _eq_junction(self, element: ir.Element) -> None:
        bonds = self.bonds_at[element.name]
        is_zero = element.kind is K.ZERO
        strong = next(b for b in bonds if self.gets_effort(b, element.name) is is_zero)
        common, summed = (self.effort, self.flow) if is_zero else (self.flow, self.effort)
        what = describe(element.kind, element.name)
        for bond in bonds:
            if bond is strong:
                continue
            for target, source in zip(common(bond), common(strong), strict=True):
                self.b.add(target, source, f"{what}: {target.name} = {source.name}", element.name, bond.name)
        sign = into(strong, element.name)
        for k, target in enumerate(summed(strong)):
            terms = [(-sign * into(b, element.name), summed(b)[k]) for b in bonds if b is not strong]
            value = sympy.Add(*[v if s > 0 else -v for s, v in terms])
            law = "flows" if is_zero else "efforts"
            self.b.add(target, value, f"{what} ({law} sum to zero): {target.name} = {short(value)}",
                       element.name, strong.name)


_METHOD = {
    K.SE: "source", K.SF: "source", K.MSE: "source", K.MSF: "source", K.DE: "detector", K.DF: "detector",
    K.SS: "sensor_source", K.C: "storage", K.I: "storage", K.R: "resistor", K.TF: "two_port",
    K.MTF: "two_port", K.GY: "two_port", K.MGY: "two_port", K.ZERO: "junction", K.ONE: "junction",
}


@dataclass
class _StorageLaw:
    """The constitutive law of a one-port (or multibond) C or I in both causal directions."""

    writer: Writer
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
        own = self.out_vars[0]  # the law reads the element's own variable, already signed by the port alias
        solved = _solve_unique(sympy.Eq(self.energies[0], self.energy_law.xreplace({self._own(): self.sign * own})),
                               own)
        if solved is None:
            raise BgcError([Diagnostic(f"{describe(self.element.kind, self.element.name)}: cannot solve "
                                       f"its law for {self.co_name}; give it as {self.co_name} = ...",
                                       self.element.span)])
        return [solved]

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


def _not_invertible(element: ir.Element, why: str) -> Diagnostic:
    what = describe(element.kind, element.name)
    return Diagnostic(f"{what} cannot be written in its causal form: {why}", element.span,
                      (Note("its causality needs the inverse of its law"),))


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


def signal_equations(model: ir.Model, build: Build) -> list[Equation]:
    s = build.aliases
    signals = [Equation(symbol(sig.name), sig.expr.value.xreplace(s), ode.Origin(
        f"signal {sig.name} = {short(sig.expr.value)}")) for sig in model.signals]
    for declared in model.states:
        sym = symbol(declared.name)
        build.states.append(ode.State(declared.name, sym, declared.unit,
                                      declared.description or f"declared state der({declared.name})", sympy.Integer(0)))
        build.derivatives[sym] = Equation(ode.derivative_symbol(declared.name), declared.derivative.value.xreplace(s),
                                     ode.Origin(f"der({declared.name}) = {short(declared.derivative.value)}"),
                                     ode.AssignKind.DERIVATIVE)
    return signals


