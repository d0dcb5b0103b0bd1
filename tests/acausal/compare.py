"""bgc on one graph against the acausal reference: what disagrees, by check and backend.

The bgc side uses only the public interface: ``bgc.compile_model`` on the ``.bg`` text, the
generated files written once (``bgc.codegen``) and loaded for each backend by
``bgc.build.load_backend`` (what ``bgc.load_compiled`` does, without generating twice), then the
compiled ``rhs``, ``outputs`` and the names of states, parameters and outputs.  bgc's rhs is
affine in the state for a linear graph, so its matrix A follows from unit steps exactly up to
rounding.

Checks, each a relative error in the infinity norm of the reference's vector:

* ``compile`` / ``build``: bgc raised (the graph is well posed, so any error is a bug);
* ``states``: bgc's states are energy variables of storage elements, as many as finite poles;
* ``outputs``: bgc's outputs are the port variables the ``.bg`` asks for;
* ``poles``: eigenvalues of bgc's A against the finite generalised eigenvalues of the pencil,
  paired by an optimal assignment;
* ``steady``: bgc's steady state under the constant sources (time-varying ones set to zero),
  found from bgc's own A, and every output there;
* ``periodic``: at the reference's periodic solution at T_STAR, bgc's state derivatives and
  outputs against the reference's;
* ``transient``: the same at a state off the periodic solution (the reference adds the free
  response that reaches it), which checks bgc's A and outputs in every direction.
"""

from __future__ import annotations

import random
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy
import scipy.optimize

import bgc
from bgc.build import load_backend
from bgc.codegen import compile_system, write_files

from .blas import single_threaded
from .graph import OMEGA, Graph
from .reference import Descriptor, descriptor

__all__ = ["BACKENDS", "Finding", "T_STAR", "TOLERANCE", "check_graph", "write_graph"]

BACKENDS = ("python", "c")
#: Both sides are double-precision linear algebra on systems the generator accepts only with
#: condition numbers below 1e6, so rounding accounts for relative errors of order 1e-10 at most;
#: a wrong sign, factor or missing term shows as an error of order one.
TOLERANCE = 1e-9
T_STAR = 0.7


@dataclass(frozen=True)
class Finding:
    """One disagreement: which check, on which backend (None: before code generation), how big."""

    check: str
    backend: str | None
    error: float
    message: str

    def __str__(self) -> str:
        where = f" [{self.backend}]" if self.backend else ""
        return f"{self.check}{where}: relative error {self.error:.3g}: {self.message}"


def write_graph(graph: Graph, directory: Path) -> Path:
    path = Path(directory) / f"{graph.name}.bg"
    path.write_text(graph.to_bg())
    return path


def check_graph(graph: Graph, directory: Path, backends=BACKENDS, tolerance: float = TOLERANCE) -> list[Finding]:
    """Every check of bgc on ``graph`` (its ``.bg`` written under ``directory``) that fails."""
    with single_threaded():
        return _check_graph(graph, directory, backends, tolerance)


def _check_graph(graph: Graph, directory: Path, backends, tolerance: float) -> list[Finding]:
    reference = descriptor(graph)
    path = write_graph(graph, directory)
    try:
        system = bgc.compile_model(str(path))
    except Exception as error:  # any exception on a well-posed graph is a finding
        return [Finding("compile", None, numpy.inf, _describe(error))]
    findings: list[Finding] = []
    if not backends:
        return findings
    generated = Path(directory) / f"{graph.name}_generated"
    try:  # generated once for both backends (bgc.load_compiled would generate per backend)
        write_files(generated, compile_system(system, "all"))
    except Exception as error:
        return [Finding("build", None, numpy.inf, _describe(error))]
    for backend in backends:
        try:
            model = load_backend(generated, backend)
        except Exception as error:
            findings.append(Finding("build", backend, numpy.inf, _describe(error)))
            continue
        # "not <=" so that a NaN from bgc counts as a failure
        findings += [f for f in _Checker(graph, reference, model, backend).run() if not f.error <= tolerance]
    return findings


def _describe(error: Exception) -> str:
    text = str(error).strip().splitlines()
    last = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" (at {Path(last.filename).name}:{last.lineno})" if last else ""
    return f"{type(error).__name__}: {text[0] if text else ''}{where}"


class _Checker:
    """The checks of one compiled model (one backend) against the reference."""

    def __init__(self, graph: Graph, reference: Descriptor, model, backend: str):
        self.graph, self.reference, self.model, self.backend = graph, reference, model, backend
        self.modes = model.initial_modes()
        self.states = list(model.STATE_NAMES)
        self.output_rows = [reference.output_names.index(n) for n in model.OUTPUT_NAMES
                            if n in reference.output_names]

    def run(self) -> list[Finding]:
        problem = self._states() or self._output_names()
        if problem:
            return [problem]
        found: list[Finding] = []
        for name, check in (("poles", self._poles), ("steady", self._steady), ("periodic", self._along_solution)):
            try:
                result = check()
            except Exception as error:  # bgc's code raising on a well-posed graph is a finding
                result = [self.finding(name, numpy.inf, _describe(error))]
            found += result if isinstance(result, list) else [result]
        return found

    def finding(self, check: str, error: float, message: str) -> Finding:
        return Finding(check, self.backend, error, message)

    def parameters(self, constant_only: bool) -> numpy.ndarray:
        p = numpy.array(self.model.default_parameters(), dtype=float)
        for e in self.graph.elements:
            if e.parameter is not None:
                p[self.model.PARAMETER_NAMES.index(e.parameter)] = 0.0 if (
                    constant_only and e.waveform != "const") else e.value
        if OMEGA in self.model.PARAMETER_NAMES:
            p[self.model.PARAMETER_NAMES.index(OMEGA)] = self.graph.omega
        return p

    def matrix(self, t: float, p: numpy.ndarray) -> tuple[numpy.ndarray, numpy.ndarray]:
        """bgc's A and rhs(t, 0): its rhs is A x + rhs(t, 0)."""
        n = len(self.states)
        u = self.model.default_inputs(t, p)  # the sources' waveforms, at t
        free = numpy.asarray(self.model.rhs(t, numpy.zeros(n), u, p, self.modes), dtype=float)
        columns = [numpy.asarray(self.model.rhs(t, unit, u, p, self.modes), dtype=float) - free
                   for unit in numpy.eye(n)]
        return (numpy.array(columns).T if n else numpy.zeros((0, 0))), free

    def _states(self) -> Finding | None:
        known = {n for n in self.reference.names if not n.startswith("b")}
        strange = [s for s in self.states if s not in known]
        if strange:
            return self.finding("states", numpy.inf, f"states {strange} are not energy variables of storage elements")
        poles = len(self.reference.finite_poles())
        if len(self.states) != poles:
            return self.finding("states", numpy.inf, f"{len(self.states)} states {self.states} but the pencil has "
                                f"{poles} finite poles (of {len(self.graph.storages)} storage elements)")
        return None

    def _output_names(self) -> Finding | None:
        ours, theirs = set(self.model.OUTPUT_NAMES), set(self.reference.output_names)
        if ours != theirs:
            return self.finding("outputs", numpy.inf, f"outputs missing: {sorted(theirs - ours)}, "
                                f"unexpected: {sorted(ours - theirs)}")
        return None

    def _poles(self) -> Finding:
        A, _ = self.matrix(0.0, self.parameters(constant_only=True))
        ours, theirs = numpy.linalg.eigvals(A) if len(A) else numpy.zeros(0), self.reference.finite_poles()
        if not len(theirs):
            return self.finding("poles", 0.0, "no poles")
        cost = numpy.abs(ours[:, None] - theirs[None, :])
        rows, columns = scipy.optimize.linear_sum_assignment(cost)
        error = cost[rows, columns].max() / numpy.abs(theirs).max()
        return self.finding("poles", error, f"bgc {numpy.sort_complex(ours)} vs reference {theirs}")

    def _steady(self) -> Finding:
        p = self.parameters(constant_only=True)
        A, free = self.matrix(0.0, p)
        x = numpy.linalg.solve(A, -free) if len(A) else numpy.zeros(0)
        return self._outputs("steady", 0.0, x, p, self.reference.outputs @ self.reference.steady_state())

    def _along_solution(self) -> list[Finding]:
        p = self.parameters(constant_only=False)
        rows = [self.reference.index(s) for s in self.states]
        w, rate = self.reference.periodic(T_STAR)
        found = []
        if self.graph.time_varying:
            found += self._at("periodic", w[rows], p, w, rate)
        rng = random.Random(f"{self.graph.name}-transient")
        scale = max(1.0, float(numpy.abs(w[rows]).max()) if rows else 1.0)
        x = w[rows] + numpy.array([rng.gauss(0.0, scale) for _ in rows])
        w, rate = self.reference.consistent(T_STAR, dict(zip(self.states, x, strict=True)))
        found += self._at("transient", x, p, w, rate)
        return found

    def _at(self, check: str, x, p, w, rate) -> list[Finding]:
        rows = [self.reference.index(s) for s in self.states]
        u = self.model.default_inputs(T_STAR, p)
        derivative = numpy.asarray(self.model.rhs(T_STAR, x, u, p, self.modes), dtype=float)
        error = _relative(derivative, rate[rows], _magnitude(w))
        found = [self.finding(check, error, f"state derivatives at t = {T_STAR}: bgc {derivative} vs "
                              f"reference {rate[rows]} ({', '.join(self.states)})")]
        return found + [self._outputs(check, T_STAR, x, p, self.reference.outputs @ w, _magnitude(w))]

    def _outputs(self, check: str, t: float, x, p, expected, floor: float = 0.0) -> Finding:
        ours = numpy.asarray(self.model.outputs(t, x, self.model.default_inputs(t, p), p, self.modes), dtype=float)
        theirs = expected[self.output_rows]
        error = _relative(ours, theirs, floor)
        worst = int(numpy.argmax(numpy.abs(ours - theirs))) if len(ours) else 0
        wrong = [n for n, a, b in zip(self.model.OUTPUT_NAMES, ours, theirs, strict=True)
                 if abs(a - b) > TOLERANCE * max(numpy.abs(theirs).max(), floor, 1e-300)]
        message = (f"outputs at t = {t}: worst {self.model.OUTPUT_NAMES[worst]} bgc {ours[worst]:.12g} vs reference "
                   f"{theirs[worst]:.12g}; wrong: {', '.join(wrong)}") if len(ours) else "no outputs"
        return self.finding(check, error, message)


def _magnitude(w: numpy.ndarray) -> float:
    """The size of a solution: the largest effort, flow or energy variable in it (sources included)."""
    return float(numpy.abs(w).max()) if len(w) else 0.0


def _relative(ours: numpy.ndarray, theirs: numpy.ndarray, floor: float = 0.0) -> float:
    """max |ours - theirs| / max(max |theirs|, floor) (the absolute error when both are zero).

    ``floor`` is the size of the solution the vectors come from: where the sources' effects cancel
    at the states (a balanced bridge), the reference's derivatives are zero to 1e-21 and bgc's are
    zero to rounding, 1e-17 of the sources' values; against the zero vector alone that would be an
    error of 1e4, against the solution's size it is 1e-17, and a wrong term is still of order one."""
    if not len(theirs):
        return 0.0
    scale = max(numpy.abs(theirs).max(), floor)
    difference = numpy.abs(ours - theirs).max()
    return float(difference / scale) if scale > 0 else float(difference)
