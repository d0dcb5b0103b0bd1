"""An acausal reference for linear bond graphs: the descriptor system E w' = A w + B u.

Nothing here knows of causality.  The unknowns ``w`` are the effort and flow of every bond and
the energy variable of every storage element (q of a C, p of an I); there is one equation per
junction relation, element law and storage balance, written from the graph with the sign
conventions below, so the system is square.  From it come the finite poles (generalised
eigenvalues of the pencil), the steady state under constant sources, and the periodic steady
state under sinusoidal sources.

Sign conventions.  A bond's power b.e*b.f is positive from tail to head.  A one-port C, I or R
has own variables (e, f) = (b.e, s*b.f), s = +1 when the bond points into the element and -1
when out: C: e = q/C, q' = f; I: f = p/I, p' = e; R: e = R*f.  A source imposes its value on
its bond's variable whatever the bond's direction (Se: b.e = u, Sf: b.f = u) and its port
variables are the bond's.  A two-port takes power in at port 1 and gives it out at port 2:
with s1 = +1 when bond 1 points in and s2 = +1 when bond 2 points out, (e1, f1) = (b1.e, s1*b1.f)
and (e2, f2) = (b2.e, s2*b2.f); TF: e1 = m*e2, f2 = m*f1; GY: e1 = r*f2, e2 = r*f1.  A
0-junction equates its bonds' efforts and sums their flows, signed +1 into the junction, to
zero; a 1-junction does the same with flows and efforts swapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy
import scipy.linalg

from .graph import JUNCTIONS, SOURCES, STORAGES, Graph, port_variables

__all__ = ["Descriptor", "IllPosed", "descriptor", "FINITE_LIMIT", "INFINITE_LIMIT"]

#: a generalised eigenvalue is finite when |lambda| < FINITE_LIMIT and infinite when |lambda| >
#: INFINITE_LIMIT (or beta = 0); parameters in [0.1, 10] put the true poles far below the first and
#: the rounding of infinite ones (of order 1/eps^(1/index)) far above the second, and a graph with
#: an eigenvalue in between is rejected as ill-conditioned rather than guessed at.
FINITE_LIMIT = 1e4
INFINITE_LIMIT = 1e8
#: largest condition number accepted for A (the steady state) and for j*omega*E - A
CONDITION_LIMIT = 1e6


class IllPosed(ValueError):
    """The graph's pencil is singular or too badly conditioned to serve as a reference."""


@dataclass(frozen=True)
class Descriptor:
    """E w' = A w + B u, with ``outputs @ w`` the port variables named ``output_names``."""

    graph: Graph
    E: numpy.ndarray
    A: numpy.ndarray
    B: numpy.ndarray
    names: tuple[str, ...]  # of w: 'b3.e', 'b3.f', 'c1.q'
    sources: tuple[str, ...]  # the source elements, in the order of u
    outputs: numpy.ndarray
    output_names: tuple[str, ...]

    def index(self, name: str) -> int:
        return self.names.index(name)

    # -- poles --
    def generalised_eigenvalues(self) -> numpy.ndarray:
        """Every eigenvalue of the pencil (A, E), infinite ones as numpy.inf."""
        alpha_beta = scipy.linalg.eig(self.A, self.E, right=False, homogeneous_eigvals=True)
        alpha, beta = alpha_beta
        with numpy.errstate(divide="ignore", invalid="ignore"):
            values = numpy.where(numpy.abs(beta) > 0, alpha / numpy.where(beta == 0, 1, beta), numpy.inf)
        return values

    def finite_poles(self) -> numpy.ndarray:
        """The finite generalised eigenvalues; IllPosed if some cannot be told finite or infinite."""
        values = self.generalised_eigenvalues()
        size = numpy.abs(values)
        between = (size >= FINITE_LIMIT) & (size <= INFINITE_LIMIT)
        if numpy.any(numpy.isnan(values)) or numpy.any(between):
            raise IllPosed(f"generalised eigenvalues between {FINITE_LIMIT:g} and {INFINITE_LIMIT:g}: "
                           f"{values[between]}")
        return numpy.sort_complex(values[size < FINITE_LIMIT])

    # -- sources --
    def constant_inputs(self) -> numpy.ndarray:
        """u of the constant sources (time-varying ones at zero)."""
        return numpy.array([e.value if e.waveform == "const" else 0.0 for e in map(self.graph.element, self.sources)])

    def input_phasor(self) -> numpy.ndarray:
        """U with u(t) = Re(U exp(j omega t)) for the time-varying sources (constant ones at zero)."""
        phasor = {"const": 0.0, "sin": -1j, "cos": 1.0}
        return numpy.array([e.value * phasor[e.waveform] for e in map(self.graph.element, self.sources)])

    def inputs(self, t: float) -> numpy.ndarray:
        """u(t): every source at time ``t``."""
        return self.constant_inputs() + numpy.real(self.input_phasor() * numpy.exp(1j * self.graph.omega * t))

    # -- solutions --
    def steady_state(self) -> numpy.ndarray:
        """w with A w + B u = 0 for the constant sources (time-varying ones at zero)."""
        return numpy.linalg.solve(self.A, -self.B @ self.constant_inputs())

    def periodic_phasor(self) -> numpy.ndarray:
        """W with (j omega E - A) W = B U: the periodic response to the time-varying sources."""
        return numpy.linalg.solve(1j * self.graph.omega * self.E - self.A, self.B @ self.input_phasor())

    def periodic(self, t: float) -> tuple[numpy.ndarray, numpy.ndarray]:
        """w(t) and w'(t) on the steady periodic solution under all sources."""
        rotation = self.periodic_phasor() * numpy.exp(1j * self.graph.omega * t)
        return self.steady_state() + numpy.real(rotation), numpy.real(1j * self.graph.omega * rotation)

    def homogeneous(self) -> tuple[numpy.ndarray, numpy.ndarray]:
        """(Z, M): the free responses are w = Z y with y' = M y.

        Z is an orthonormal basis of the deflating subspace of the finite eigenvalues (ordered
        complex QZ), so the consistent states under given sources are w_particular + span(Z)."""
        def finite(alpha, beta):
            return numpy.abs(alpha) < FINITE_LIMIT * numpy.abs(beta)
        AA, BB, _, _, _, Z = scipy.linalg.ordqz(self.A, self.E, sort=finite, output="complex")
        n = len(self.finite_poles())
        return Z[:, :n], numpy.linalg.solve(BB[:n, :n], AA[:n, :n])

    def consistent(self, t: float, states: dict[str, float]) -> tuple[numpy.ndarray, numpy.ndarray]:
        """w(t) and w'(t) on the solution through the given energy variables at time ``t``.

        ``states`` names as many energy variables as there are finite poles (bgc's states); the
        solution is the periodic one plus the free response that takes them to the given values."""
        w, rate = self.periodic(t)
        Z, M = self.homogeneous()
        rows = [self.index(name) for name in states]
        y = numpy.linalg.solve(Z[rows, :], numpy.array(list(states.values())) - w[rows])
        free = Z @ y
        return w + numpy.real(free), rate + numpy.real(Z @ (M @ y))

    def check_well_posed(self) -> None:
        """IllPosed unless the pencil is regular, A invertible, j omega not near a pole, poles separable."""
        rng = numpy.random.default_rng(0)
        for s in rng.normal(size=2) + 1j * rng.normal(size=2):
            if numpy.linalg.cond(s * self.E - self.A) > CONDITION_LIMIT:
                raise IllPosed("singular pencil: det(sE - A) vanishes (or nearly) at a random s")
        if numpy.linalg.cond(self.A) > CONDITION_LIMIT:
            raise IllPosed("A is singular: no unique steady state under constant sources")
        if self.graph.time_varying and numpy.linalg.cond(1j * self.graph.omega * self.E - self.A) > CONDITION_LIMIT:
            raise IllPosed("j omega is (nearly) a pole: no periodic steady state")
        self.finite_poles()


def descriptor(graph: Graph) -> Descriptor:
    """The descriptor system of ``graph``, one equation per element relation and storage balance."""
    names = [f"b{k}.{v}" for k in range(len(graph.bonds)) for v in ("e", "f")]
    names += [f"{e.name}.{'q' if e.kind == 'C' else 'p'}" for e in graph.storages]
    sources = tuple(e.name for e in graph.elements if e.kind in SOURCES)
    rows = _Rows(graph, {n: i for i, n in enumerate(names)}, sources)
    for element in graph.elements:
        rows.element(element)
    E, A, B = rows.matrices()
    if A.shape[0] != A.shape[1]:
        raise IllPosed(f"{A.shape[0]} equations for {A.shape[1]} unknowns: the graph is not closed")
    outputs, output_names = _outputs(graph, rows)
    return Descriptor(graph, E, A, B, tuple(names), sources, outputs, output_names)


class _Rows:
    """Collects the equations row by row: coefficients of w' (E), of w (A) and of u (B)."""

    def __init__(self, graph: Graph, index: dict[str, int], sources: tuple[str, ...]):
        self.graph = graph
        self.index = index
        self.sources = sources
        self.rows: list[tuple[dict[int, float], dict[int, float], dict[int, float]]] = []
        self.ends: dict[tuple[str, str], int] = {}  # (element, port) -> bond number
        self.at: dict[str, list[int]] = {}  # element -> its bonds' numbers
        for k, b in enumerate(graph.bonds):
            self.ends.setdefault((b.tail, b.tail_port), k)
            self.ends.setdefault((b.head, b.head_port), k)
            self.at.setdefault(b.tail, []).append(k)
            self.at.setdefault(b.head, []).append(k)

    def add(self, a: dict[str, float], e: dict[str, float] | None = None, b: dict[int, float] | None = None):
        """One row: sum(e[n] * n') = sum(a[n] * n) + sum(b[k] * u_k)."""
        row = ({self.index[n]: v for n, v in (e or {}).items()}, {}, dict(b or {}))
        for n, v in a.items():
            row[1][self.index[n]] = row[1].get(self.index[n], 0.0) + v
        self.rows.append(row)

    def matrices(self) -> tuple[numpy.ndarray, numpy.ndarray, numpy.ndarray]:
        n, m = len(self.rows), len(self.index)
        E, A, B = numpy.zeros((n, m)), numpy.zeros((n, m)), numpy.zeros((n, len(self.sources)))
        for i, (e, a, b) in enumerate(self.rows):
            for j, v in e.items():
                E[i, j] = v
            for j, v in a.items():
                A[i, j] = v
            for k, v in b.items():
                B[i, k] = v
        return E, A, B

    def bond(self, name: str, port: str = "") -> tuple[str, str, int]:
        """(effort name, flow name, into) of the bond at ``port`` of element ``name``."""
        k = self.ends[(name, port)]
        return f"b{k}.e", f"b{k}.f", self.graph.bonds[k].into(name)

    def element(self, element) -> None:
        getattr(self, "_" + {"0": "zero", "1": "one"}.get(element.kind, element.kind))(element)

    # one-ports
    def _Se(self, el) -> None:
        e, _, _ = self.bond(el.name)
        self.add({e: 1.0}, b={self.sources.index(el.name): -1.0})

    def _Sf(self, el) -> None:
        _, f, _ = self.bond(el.name)
        self.add({f: 1.0}, b={self.sources.index(el.name): -1.0})

    def _C(self, el) -> None:
        e, f, s = self.bond(el.name)
        q = f"{el.name}.q"
        self.add({e: 1.0, q: -1.0 / el.value})  # e = q/C
        self.add({f: float(s)}, e={q: 1.0})  # q' = s*b.f

    def _I(self, el) -> None:
        e, f, s = self.bond(el.name)
        p = f"{el.name}.p"
        self.add({f: float(s), p: -1.0 / el.value})  # s*b.f = p/I
        self.add({e: 1.0}, e={p: 1.0})  # p' = b.e

    def _R(self, el) -> None:
        e, f, s = self.bond(el.name)
        self.add({e: 1.0, f: -el.value * s})  # b.e = R*s*b.f

    # two-ports
    def _ports(self, el):
        e1, f1, into1 = self.bond(el.name, "1")
        e2, f2, into2 = self.bond(el.name, "2")
        return e1, f1, float(into1), e2, f2, float(-into2)

    def _TF(self, el) -> None:
        e1, f1, s1, e2, f2, s2 = self._ports(el)
        self.add({e1: 1.0, e2: -el.value})  # e1 = m*e2
        self.add({f2: s2, f1: -el.value * s1})  # f2 = m*f1

    def _GY(self, el) -> None:
        e1, f1, s1, e2, f2, s2 = self._ports(el)
        self.add({e1: 1.0, f2: -el.value * s2})  # e1 = r*f2
        self.add({e2: 1.0, f1: -el.value * s1})  # e2 = r*f1

    # junctions
    def _junction(self, el, common: str, summed: str) -> None:
        ends = [(k, self.graph.bonds[k].into(el.name)) for k in self.at.get(el.name, [])]
        for (k0, _), (k, _) in zip(ends, ends[1:], strict=False):
            self.add({f"b{k0}.{common}": 1.0, f"b{k}.{common}": -1.0})
        self.add({f"b{k}.{summed}": float(into) for k, into in ends})

    def _zero(self, el) -> None:
        self._junction(el, "e", "f")

    def _one(self, el) -> None:
        self._junction(el, "f", "e")


def _outputs(graph: Graph, rows: _Rows) -> tuple[numpy.ndarray, tuple[str, ...]]:
    """The port variables of every element as rows of a matrix on w, named like the .bg outputs."""
    index = rows.index
    matrix, names = [], []
    for el in graph.elements:
        variables = _port_variable_rows(el, rows)
        assert set(variables) == set(port_variables(el.kind))
        for variable, coefficients in variables.items():
            row = numpy.zeros(len(index))
            for n, v in coefficients.items():
                row[index[n]] += v
            matrix.append(row)
            names.append(f"{el.name}_{variable}")
    return numpy.array(matrix), tuple(names)


def _port_variable_rows(el, rows: _Rows) -> dict[str, dict[str, float]]:
    if el.kind in JUNCTIONS:
        k = rows.at[el.name][0]
        return {"e": {f"b{k}.e": 1.0}} if el.kind == "0" else {"f": {f"b{k}.f": 1.0}}
    if el.kind in SOURCES:
        e, f, _ = rows.bond(el.name)
        return {"e": {e: 1.0}, "f": {f: 1.0}}
    if el.kind in STORAGES or el.kind == "R":
        e, f, s = rows.bond(el.name)
        own = {"e": {e: 1.0}, "f": {f: float(s)}}
        if el.kind in STORAGES:
            energy = "q" if el.kind == "C" else "p"
            own[energy] = {f"{el.name}.{energy}": 1.0}
        return own
    e1, f1, s1, e2, f2, s2 = rows._ports(el)
    return {"e1": {e1: 1.0}, "f1": {f1: s1}, "e2": {e2: 1.0}, "f2": {f2: s2}}
